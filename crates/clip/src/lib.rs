//! CLIP for text-guided joint goals.
//!
//! A fitted articulated model renders the object at any joint values; a
//! prompt such as "an open laptop" then picks target joint values by
//! minimising a CLIP loss over renders (the paper's Section 4.2 uses the
//! directional CLIP loss with `openai/clip-vit-base-patch32`). This crate
//! provides the pieces that do not depend on the optimiser:
//!
//! - [`ClipModel`]: CLIP ViT-B/32 on the CPU, loaded from a local
//!   `model.safetensors` (Hugging Face `transformers` layout). Every tensor
//!   the model needs is checked to be in the file before it is built, so an
//!   incomplete file is an error naming what is absent, never a model with
//!   random weights;
//! - [`ClipTokenizer`]: CLIP's byte-pair tokenizer with the vocabulary built in;
//! - [`preprocess`]: CLIP's image preprocessing (bicubic resize of the
//!   shorter side, centre crop, normalisation);
//! - [`loss`]: the cosine similarity and directional CLIP losses.
//!
//! No weights are downloaded: the user fetches `model.safetensors` from the
//! Hugging Face repository `openai/clip-vit-base-patch32` and passes its path.

#![warn(missing_docs)]

mod error;
pub mod loss;
mod model;
mod preprocess;
pub mod testing;
mod tokenize;

pub use candle_transformers::models::clip::ClipConfig;
pub use candle_transformers::models::clip::text_model::{Activation, ClipTextConfig};
pub use candle_transformers::models::clip::vision_model::ClipVisionConfig;
pub use error::{ClipError, ShapeMismatch, WEIGHTS_HINT};
pub use loss::{DirectionalClipLoss, cosine_loss, cosine_similarity, directional_loss};
pub use model::{ClipModel, TensorSpec, WEIGHTS_FILE, expected_tensors};
pub use preprocess::{CLIP_MEAN, CLIP_STD, ClipImage, PixelValues, preprocess, resized_dimensions};
pub use tokenize::{CONTEXT_LENGTH, ClipTokenizer, END_OF_TEXT, PAD, START_OF_TEXT, VOCAB_SIZE};
