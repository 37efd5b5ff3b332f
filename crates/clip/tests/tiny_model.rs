//! End-to-end checks on a tiny CLIP with the real architecture and
//! tokenizer, whose weights are seeded random values written to a
//! safetensors file and loaded back.
//!
//! The text vocabulary keeps CLIP's 49408 entries because the real tokenizer
//! emits ids up to 49407; only the widths are small.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use image::{Rgb, RgbImage};
use screwsplat_clip::testing::tiny_config;
use screwsplat_clip::{
    ClipConfig, ClipError, ClipImage, ClipModel, DirectionalClipLoss, cosine_loss,
    directional_loss, expected_tensors,
};

/// SplitMix64, so the weights are the same on every run and platform.
struct SplitMix(u64);

impl SplitMix {
    fn next_f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Writes seeded weights for every tensor the tiny model reads, except
/// those in `drop`, with `reshape` overriding shapes, and returns the file.
fn write_weights(dir: &Path, drop: &[&str], reshape: &[(&str, Vec<usize>)]) -> PathBuf {
    let mut rng = SplitMix(0x5eed);
    let mut tensors = HashMap::new();
    for spec in expected_tensors(&tiny_config()).unwrap() {
        if drop.contains(&spec.name.as_str()) {
            continue;
        }
        let shape = reshape
            .iter()
            .find(|(n, _)| *n == spec.name)
            .map_or(spec.shape.clone(), |(_, s)| s.clone());
        let n: usize = shape.iter().product();
        let values: Vec<f32> = (0..n).map(|_| (rng.next_f32() - 0.5) * 0.4).collect();
        let t = Tensor::from_vec(values, shape, &Device::Cpu).unwrap();
        tensors.insert(spec.name, t);
    }
    let path = dir.join("model.safetensors");
    candle_core::safetensors::save(&tensors, &path).unwrap();
    path
}

fn tiny_model(dir: &Path) -> ClipModel {
    ClipModel::load_with_config(&write_weights(dir, &[], &[]), tiny_config()).unwrap()
}

/// A smooth test pattern with a per-image seed.
fn pattern(width: u32, height: u32, seed: u32) -> RgbImage {
    RgbImage::from_fn(width, height, |x, y| {
        Rgb([
            ((x * 7 + seed * 31) % 256) as u8,
            ((y * 5 + seed * 17) % 256) as u8,
            ((x * y + seed * 13) % 256) as u8,
        ])
    })
}

fn norm(v: &[f32]) -> f32 {
    v.iter().map(|x| x * x).sum::<f32>().sqrt()
}

fn max_diff(a: &[Vec<f32>], b: &[Vec<f32>]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f32::max)
}

#[test]
fn the_base_model_lists_every_tensor_of_the_hugging_face_layout() {
    let specs = expected_tensors(&ClipConfig::vit_base_patch32()).unwrap();
    // Per encoder layer: q, k, v, out projections, two layer norms and two
    // MLP layers, each with weight and bias: 16 tensors. Text: 2 embeddings,
    // 12 layers, final norm. Vision: class, patch and position embeddings,
    // pre and post norms, 12 layers. Then both projections and logit_scale.
    assert_eq!(specs.len(), (2 + 12 * 16 + 2) + (3 + 2 + 12 * 16 + 2) + 3);
    let shape = |name: &str| {
        specs
            .iter()
            .find(|s| s.name == name)
            .unwrap_or_else(|| panic!("{name} not listed"))
            .shape
            .clone()
    };
    assert_eq!(
        shape("text_model.embeddings.token_embedding.weight"),
        [49408, 512]
    );
    assert_eq!(
        shape("text_model.embeddings.position_embedding.weight"),
        [77, 512]
    );
    assert_eq!(
        shape("vision_model.embeddings.patch_embedding.weight"),
        [768, 3, 32, 32]
    );
    assert_eq!(
        shape("vision_model.embeddings.position_embedding.weight"),
        [50, 768]
    );
    assert_eq!(shape("vision_model.embeddings.class_embedding"), [768]);
    assert_eq!(shape("vision_model.pre_layrnorm.weight"), [768]);
    assert_eq!(
        shape("vision_model.encoder.layers.11.mlp.fc1.weight"),
        [3072, 768]
    );
    assert_eq!(
        shape("text_model.encoder.layers.11.self_attn.q_proj.bias"),
        [512]
    );
    assert_eq!(shape("text_model.final_layer_norm.bias"), [512]);
    assert_eq!(shape("visual_projection.weight"), [512, 768]);
    assert_eq!(shape("text_projection.weight"), [512, 512]);
    assert_eq!(shape("logit_scale"), Vec::<usize>::new());
}

#[test]
fn loads_and_embeds_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_weights(dir.path(), &[], &[]);
    let a = ClipModel::load_with_config(&path, tiny_config()).unwrap();
    // A folder holding model.safetensors loads the same file.
    let b = ClipModel::load_with_config(dir.path(), tiny_config()).unwrap();
    assert_eq!(a.image_size(), 32);
    assert_eq!(a.embedding_dim(), 16);
    assert_eq!(a.tokenizer().context_length(), 16);

    let texts = ["an open laptop", "a closed laptop"];
    let ta = a.encode_texts(&texts).unwrap();
    assert_eq!(ta, b.encode_texts(&texts).unwrap());
    assert_eq!(ta, a.encode_texts(&texts).unwrap());
    for e in &ta {
        assert_eq!(e.len(), 16);
        assert!((norm(e) - 1.0).abs() < 1e-5);
    }
    assert!(
        max_diff(&ta[..1], &ta[1..]) > 1e-3,
        "different texts embed apart"
    );

    let imgs = [pattern(40, 30, 1), pattern(32, 32, 2)];
    let inputs: Vec<ClipImage<'_>> = imgs.iter().map(ClipImage::from).collect();
    let ia = a.encode_images(&inputs).unwrap();
    assert_eq!(ia, b.encode_images(&inputs).unwrap());
    assert_eq!(ia, a.encode_images(&inputs).unwrap());
    for e in &ia {
        assert_eq!(e.len(), 16);
        assert!((norm(e) - 1.0).abs() < 1e-5);
    }
    assert!(
        max_diff(&ia[..1], &ia[1..]) > 1e-3,
        "different images embed apart"
    );
}

#[test]
fn batches_equal_single_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let model = tiny_model(dir.path());

    // The last text is longer than the 16-id context and gets truncated.
    let texts = [
        "an open laptop",
        "a closed laptop",
        "a drawer",
        "a very long description of a cabinet with many doors and drawers and handles",
    ];
    let batch = model.encode_texts(&texts).unwrap();
    let single: Vec<Vec<f32>> = texts
        .iter()
        .map(|t| model.encode_text(t).unwrap())
        .collect();
    assert!(max_diff(&batch, &single) < 1e-5);

    let u8_imgs = [pattern(64, 48, 3), pattern(20, 50, 4), pattern(32, 32, 5)];
    let float: Vec<f32> = pattern(33, 35, 6)
        .as_raw()
        .iter()
        .map(|&v| f32::from(v) / 255.0)
        .collect();
    let mut inputs: Vec<ClipImage<'_>> = u8_imgs.iter().map(ClipImage::from).collect();
    inputs.push(ClipImage::from_f32(&float, 33, 35));
    let batch = model.encode_images(&inputs).unwrap();
    let single: Vec<Vec<f32>> = inputs
        .iter()
        .map(|i| model.encode_image(i).unwrap())
        .collect();
    assert!(max_diff(&batch, &single) < 1e-5);

    // More inputs than one forward pass takes: still one embedding each, in order.
    let many: Vec<ClipImage<'_>> = (0..20).map(|i| inputs[i % inputs.len()]).collect();
    let many_out = model.encode_images(&many).unwrap();
    assert_eq!(many_out.len(), 20);
    for (i, e) in many_out.iter().enumerate() {
        assert!(max_diff(std::slice::from_ref(e), &single[i % 4..i % 4 + 1]) < 1e-5);
    }
    assert!(model.encode_images(&[]).unwrap().is_empty());
    assert!(model.encode_texts(&[]).unwrap().is_empty());
}

#[test]
fn a_missing_tensor_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    // The class embedding and logit_scale are the tensors the model would
    // otherwise replace silently (random and default values).
    let dropped = [
        "vision_model.embeddings.class_embedding",
        "logit_scale",
        "text_model.encoder.layers.1.mlp.fc2.bias",
    ];
    let path = write_weights(dir.path(), &dropped, &[]);
    let err = ClipModel::load_with_config(&path, tiny_config()).unwrap_err();
    let message = err.to_string();
    match err {
        ClipError::MissingTensors { missing, .. } => {
            let mut expect: Vec<String> = dropped.iter().map(|s| s.to_string()).collect();
            expect.sort();
            assert_eq!(missing, expect);
        }
        other => panic!("expected MissingTensors, got {other:?}"),
    }
    for name in dropped {
        assert!(message.contains(name), "{message}");
    }

    let path = write_weights(
        dir.path(),
        &["vision_model.embeddings.class_embedding"],
        &[],
    );
    let message = ClipModel::load_with_config(&path, tiny_config())
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("vision_model.embeddings.class_embedding"),
        "{message}"
    );
}

#[test]
fn extra_tensors_are_ignored() {
    // Older exports of the Hugging Face model also store integer position ids.
    let dir = tempfile::tempdir().unwrap();
    let path = write_weights(dir.path(), &[], &[]);
    let reference = ClipModel::load_with_config(&path, tiny_config())
        .unwrap()
        .encode_text("a drawer")
        .unwrap();
    let mut tensors = candle_core::safetensors::load(&path, &Device::Cpu).unwrap();
    let ids = Tensor::arange(0i64, 16, &Device::Cpu)
        .unwrap()
        .unsqueeze(0)
        .unwrap();
    tensors.insert("text_model.embeddings.position_ids".into(), ids);
    candle_core::safetensors::save(&tensors, &path).unwrap();
    let model = ClipModel::load_with_config(&path, tiny_config()).unwrap();
    assert_eq!(model.encode_text("a drawer").unwrap(), reference);
}

#[test]
fn a_misshapen_tensor_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_weights(
        dir.path(),
        &[],
        &[("visual_projection.weight", vec![8, 32])],
    );
    let err = ClipModel::load_with_config(&path, tiny_config()).unwrap_err();
    assert!(
        err.to_string().contains("visual_projection.weight"),
        "{err}"
    );
    match err {
        ClipError::ShapeMismatch { mismatches, .. } => {
            assert_eq!(mismatches.len(), 1);
            assert_eq!(mismatches[0].expected, [16, 32]);
            assert_eq!(mismatches[0].found, [8, 32]);
        }
        other => panic!("expected ShapeMismatch, got {other:?}"),
    }
}

#[test]
fn absent_or_invalid_files_are_explained() {
    let dir = tempfile::tempdir().unwrap();
    let absent = dir.path().join("nowhere.safetensors");
    let err = ClipModel::load(&absent).unwrap_err();
    assert!(matches!(err, ClipError::WeightsNotFound { .. }));
    let message = err.to_string();
    assert!(
        message.contains("openai/clip-vit-base-patch32"),
        "{message}"
    );
    assert!(message.contains("model.safetensors"), "{message}");
    assert!(message.contains("nowhere.safetensors"), "{message}");

    // An empty folder: the file looked for is named.
    let err = ClipModel::load(dir.path()).unwrap_err();
    match &err {
        ClipError::WeightsNotFound { path } => assert!(path.ends_with("model.safetensors")),
        other => panic!("expected WeightsNotFound, got {other:?}"),
    }

    let junk = dir.path().join("junk.safetensors");
    std::fs::write(&junk, b"not a safetensors file").unwrap();
    let err = ClipModel::load_with_config(&junk, tiny_config()).unwrap_err();
    assert!(matches!(err, ClipError::InvalidWeights { .. }), "{err:?}");
}

#[test]
fn configurations_the_tokenizer_cannot_feed_are_rejected() {
    let mut config = tiny_config();
    config.text_config.vocab_size = 1000;
    assert!(matches!(
        expected_tensors(&config),
        Err(ClipError::Config(_))
    ));
    let mut config = tiny_config();
    config.vision_config.patch_size = 5;
    assert!(matches!(
        expected_tensors(&config),
        Err(ClipError::Config(_))
    ));
    let mut config = tiny_config();
    config.text_config.num_attention_heads = 3;
    assert!(matches!(
        expected_tensors(&config),
        Err(ClipError::Config(_))
    ));
}

#[test]
fn losses_combine_the_embeddings_as_the_paper_writes() {
    let dir = tempfile::tempdir().unwrap();
    let model = tiny_model(dir.path());
    let current = pattern(48, 32, 7);
    let renders = [pattern(48, 32, 8), pattern(48, 32, 9)];
    let goal = DirectionalClipLoss::new(
        &model,
        &ClipImage::from(&current),
        "a closed laptop",
        "an open laptop",
    )
    .unwrap();

    let e_current = model.encode_image(&ClipImage::from(&current)).unwrap();
    let e_texts = model
        .encode_texts(&["a closed laptop", "an open laptop"])
        .unwrap();
    let inputs: Vec<ClipImage<'_>> = renders.iter().map(ClipImage::from).collect();
    let losses = goal.losses(&model, &inputs).unwrap();
    for (render, loss) in inputs.iter().zip(&losses) {
        let e = model.encode_image(render).unwrap();
        let expect = directional_loss(&e, &e_current, &e_texts[1], &e_texts[0]);
        assert!((loss - expect).abs() < 1e-5, "{loss} vs {expect}");
        assert!((goal.loss(&model, render).unwrap() - expect).abs() < 1e-5);
        assert!((0.0..=2.0).contains(loss));
        let sim = cosine_loss(&e, &e_texts[1]);
        let dot: f32 = e.iter().zip(&e_texts[1]).map(|(a, b)| a * b).sum();
        assert!((sim - (1.0 - dot)).abs() < 1e-5);
    }
}
