//! Datasets of articulated objects.

pub mod dataset;

pub use dataset::*;
