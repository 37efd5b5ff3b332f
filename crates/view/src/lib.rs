//! `screwsplat view`: a fitted run in the browser.
//!
//! [`Server`] answers plain HTTP/1.1 on a local address. Its page (one
//! self-contained HTML file, no script or style from elsewhere, so it works
//! offline) holds one slider per recovered joint within the joint's limits,
//! a choice of training configuration, orbit by dragging and zoom by the
//! wheel, a parts-colouring toggle and the joint table. Every frame comes
//! from our own renderer ([`Viewer::frame`]), posed as `render --angles`
//! poses it.
//!
//! Routes: `GET /` (the page), `GET /api/run` (the run as JSON: joints,
//! limits, configurations, the default camera), `GET /frame.png?...` (one
//! frame, see [`FrameRequest::from_query`]). Anything else is 404, a
//! method other than GET or HEAD 405, a malformed request 400 with a
//! message saying what is wrong.

#![warn(missing_docs)]

mod frame;
mod http;
mod server;

pub use frame::{
    FrameRequest, MAX_DISTANCE, MAX_HEIGHT, MAX_WIDTH, MIN_SIZE, Orbit, RenderedFrame, Viewer,
};
pub use server::Server;

/// What can go wrong while viewing.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// The run cannot be loaded or posed.
    #[error(transparent)]
    Run(#[from] screwsplat_run::RunError),
    /// A frame request that cannot be served: the message says which
    /// parameter and why.
    #[error("{0}")]
    Request(String),
    /// A socket could not be bound or used.
    #[error("{action}: {source}")]
    Io {
        /// What was being done.
        action: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A frame could not be encoded.
    #[error("cannot encode the frame as PNG: {0}")]
    Encode(String),
}

/// Result of this crate.
pub type Result<T> = std::result::Result<T, ViewError>;
