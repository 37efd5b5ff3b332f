//! CLIP losses for choosing joint values from a text prompt.
//!
//! With `e_I` and `e_T` the (L2-normalised) image and text encoders, `π(θ)`
//! the model rendered at joint values `θ`, `I_c` the current image, `t_c` a
//! text describing the current state and `t_p` the target prompt:
//!
//! - cosine similarity loss: `L_CLIP-sim = 1 - e_I(π(θ)) · e_T(t_p)`;
//! - directional CLIP loss:
//!   `L_CLIP-dir = 1 - (ΔI(θ) · ΔT) / (‖ΔI(θ)‖ ‖ΔT‖)` with
//!   `ΔI(θ) = e_I(π(θ)) - e_I(I_c)` and `ΔT = e_T(t_p) - e_T(t_c)`.
//!
//! The directional loss compares the change of the image with the change
//! the texts describe, which ranks articulated states better than the plain
//! similarity to the prompt.

use crate::error::ClipError;
use crate::model::ClipModel;
use crate::preprocess::ClipImage;

/// `a · b / (‖a‖ ‖b‖)`, accumulated in double precision.
///
/// Zero when either vector is zero, where the angle is undefined; a loss
/// built on it is then 1, neither rewarding nor ruling out that input.
///
/// # Panics
///
/// If the lengths differ.
pub fn cosine_similarity(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "embeddings of different lengths");
    let (mut dot, mut aa, mut bb) = (0.0f64, 0.0f64, 0.0f64);
    for (&x, &y) in a.iter().zip(b) {
        let (x, y) = (f64::from(x), f64::from(y));
        dot += x * y;
        aa += x * x;
        bb += y * y;
    }
    if aa == 0.0 || bb == 0.0 {
        return 0.0;
    }
    (dot / (aa.sqrt() * bb.sqrt())) as f32
}

/// The cosine similarity loss `1 - cos(e_I(image), e_T(text))`.
///
/// For normalised embeddings this is the paper's `1 - e_I(π(θ)) · e_T(t_p)`.
///
/// # Panics
///
/// If the lengths differ.
pub fn cosine_loss(image: &[f32], text: &[f32]) -> f32 {
    1.0 - cosine_similarity(image, text)
}

/// The directional CLIP loss `1 - cos(ΔI, ΔT)` with
/// `ΔI = target_image - current_image` and `ΔT = target_text - current_text`,
/// all four being embeddings.
///
/// # Panics
///
/// If the lengths differ.
pub fn directional_loss(
    target_image: &[f32],
    current_image: &[f32],
    target_text: &[f32],
    current_text: &[f32],
) -> f32 {
    let di = difference(target_image, current_image);
    let dt = difference(target_text, current_text);
    1.0 - cosine_similarity(&di, &dt)
}

/// `a - b`.
fn difference(a: &[f32], b: &[f32]) -> Vec<f32> {
    assert_eq!(a.len(), b.len(), "embeddings of different lengths");
    a.iter().zip(b).map(|(x, y)| x - y).collect()
}

/// The directional CLIP loss for one goal, with the current image's
/// embedding and the text direction computed once, since an optimiser
/// evaluates many renders against the same goal.
#[derive(Debug, Clone, PartialEq)]
pub struct DirectionalClipLoss {
    current_image: Vec<f32>,
    text_direction: Vec<f32>,
}

impl DirectionalClipLoss {
    /// The goal of turning `current_image`, described by `current_text`
    /// (e.g. "a closed laptop"), into what `target_prompt` describes
    /// (e.g. "an open laptop").
    ///
    /// # Errors
    ///
    /// If the image is malformed or a forward pass fails.
    pub fn new(
        model: &ClipModel,
        current_image: &ClipImage<'_>,
        current_text: &str,
        target_prompt: &str,
    ) -> Result<Self, ClipError> {
        let image = model.encode_image(current_image)?;
        let texts = model.encode_texts(&[current_text, target_prompt])?;
        Ok(Self::from_embeddings(image, &texts[0], &texts[1]))
    }

    /// The goal from embeddings: `e_I(I_c)`, `e_T(t_c)` and `e_T(t_p)`.
    ///
    /// # Panics
    ///
    /// If the lengths differ.
    pub fn from_embeddings(
        current_image: Vec<f32>,
        current_text: &[f32],
        target_text: &[f32],
    ) -> Self {
        let text_direction = difference(target_text, current_text);
        assert_eq!(
            current_image.len(),
            text_direction.len(),
            "embeddings of different lengths"
        );
        Self {
            current_image,
            text_direction,
        }
    }

    /// `ΔT = e_T(t_p) - e_T(t_c)`.
    pub fn text_direction(&self) -> &[f32] {
        &self.text_direction
    }

    /// `e_I(I_c)`.
    pub fn current_image(&self) -> &[f32] {
        &self.current_image
    }

    /// The loss of a render whose embedding is `render`.
    ///
    /// # Panics
    ///
    /// If the length differs from the goal's embeddings.
    pub fn loss_of_embedding(&self, render: &[f32]) -> f32 {
        let di = difference(render, &self.current_image);
        1.0 - cosine_similarity(&di, &self.text_direction)
    }

    /// The loss of `render`.
    ///
    /// # Errors
    ///
    /// If the image is malformed or the forward pass fails.
    pub fn loss(&self, model: &ClipModel, render: &ClipImage<'_>) -> Result<f32, ClipError> {
        Ok(self.loss_of_embedding(&model.encode_image(render)?))
    }

    /// The losses of `renders`, encoded in batches.
    ///
    /// # Errors
    ///
    /// If an image is malformed or a forward pass fails.
    pub fn losses(
        &self,
        model: &ClipModel,
        renders: &[ClipImage<'_>],
    ) -> Result<Vec<f32>, ClipError> {
        Ok(model
            .encode_images(renders)?
            .iter()
            .map(|e| self.loss_of_embedding(e))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosine_of_hand_vectors() {
        assert!((cosine_similarity(&[1.0, 0.0], &[1.0, 1.0]) - 0.5f32.sqrt()).abs() < 1e-7);
        assert_eq!(cosine_similarity(&[1.0, 2.0], &[-2.0, 1.0]), 0.0);
        assert_eq!(cosine_similarity(&[0.0, 0.0], &[1.0, 1.0]), 0.0);
        assert!((cosine_loss(&[0.0, 3.0], &[0.0, -1.0]) - 2.0).abs() < 1e-7);
    }

    #[test]
    fn directional_loss_follows_the_text_direction() {
        let current_image = [1.0, 0.0, 0.0];
        let current_text = [0.0, 1.0, 0.0];
        let target_text = [0.0, 1.0, 1.0];
        // The image moves along +z exactly as the texts do: loss 0.
        let along = [1.0, 0.0, 0.5];
        assert!(directional_loss(&along, &current_image, &target_text, &current_text).abs() < 1e-7);
        // Opposite move: loss 2; orthogonal move: loss 1.
        let against = [1.0, 0.0, -0.5];
        assert!(
            (directional_loss(&against, &current_image, &target_text, &current_text) - 2.0).abs()
                < 1e-7
        );
        let sideways = [1.0, 0.5, 0.0];
        assert!(
            (directional_loss(&sideways, &current_image, &target_text, &current_text) - 1.0).abs()
                < 1e-7
        );
        let goal = DirectionalClipLoss::from_embeddings(
            current_image.to_vec(),
            &current_text,
            &target_text,
        );
        assert_eq!(goal.text_direction(), &[0.0, 0.0, 1.0]);
        for image in [along, against, sideways] {
            assert_eq!(
                goal.loss_of_embedding(&image),
                directional_loss(&image, &current_image, &target_text, &current_text)
            );
        }
        // No change of image: the direction is undefined and the loss neutral.
        assert_eq!(goal.loss_of_embedding(&current_image), 1.0);
    }
}
