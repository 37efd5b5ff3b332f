//! A tiny CLIP with the real architecture and tokenizer, for tests and
//! examples that must run without the real weights.

use crate::{
    Activation, ClipConfig, ClipError, ClipTextConfig, ClipVisionConfig, VOCAB_SIZE,
    expected_tensors,
};
use candle_core::{Device, Tensor};
use std::collections::HashMap;
use std::path::Path;

/// A tiny configuration: 32-pixel images, patch 8, 2 layers of width 32,
/// 2 heads, 16-dimensional embeddings, 16 text positions. The vocabulary
/// keeps CLIP's 49408 entries because the real tokenizer emits ids up to
/// 49407.
pub fn tiny_config() -> ClipConfig {
    ClipConfig {
        text_config: ClipTextConfig {
            vocab_size: VOCAB_SIZE,
            embed_dim: 32,
            activation: Activation::QuickGelu,
            intermediate_size: 64,
            max_position_embeddings: 16,
            pad_with: None,
            num_hidden_layers: 2,
            num_attention_heads: 2,
            projection_dim: 16,
        },
        vision_config: ClipVisionConfig {
            embed_dim: 32,
            activation: Activation::QuickGelu,
            intermediate_size: 64,
            num_hidden_layers: 2,
            num_attention_heads: 2,
            projection_dim: 16,
            num_channels: 3,
            image_size: 32,
            patch_size: 8,
        },
        logit_scale_init_value: 2.6592,
        image_size: 32,
    }
}

/// Writes seeded uniform weights in `[-0.2, 0.2]` for every tensor
/// `config` needs to `path` (safetensors). The same seed gives the same
/// file on every platform (SplitMix64).
pub fn write_random_weights(path: &Path, config: &ClipConfig, seed: u64) -> Result<(), ClipError> {
    let mut state = seed;
    let mut next = || {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut tensors = HashMap::new();
    for spec in expected_tensors(config)? {
        let n: usize = spec.shape.iter().product();
        let values: Vec<f32> = (0..n).map(|_| (next() - 0.5) * 0.4).collect();
        let t = Tensor::from_vec(values, spec.shape, &Device::Cpu)?;
        tensors.insert(spec.name, t);
    }
    candle_core::safetensors::save(&tensors, path)?;
    Ok(())
}
