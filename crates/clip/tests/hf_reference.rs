//! Agreement with the Hugging Face `transformers` CLIP on a tiny model.
//!
//! `tests/fixtures/hf_tiny_clip` holds a `transformers` `CLIPModel` with a
//! tiny configuration and seeded random weights, as `save_pretrained` wrote
//! it (`model.safetensors` in float16, `config.json`), and `reference.json`
//! with fixed inputs and what the reference made of them: 8-bit images and
//! their `pixel_values` from `CLIPImageProcessor`, texts and their token ids
//! from OpenCLIP's tokenizer, and the features `get_image_features` and
//! `get_text_features` returned (raw and L2-normalised). `make_fixture.py`
//! beside them made them; nothing in the fixture comes from this crate.
//!
//! The configuration is read from the reference's own `config.json`, so a
//! field this crate maps wrongly shows up as a load failure or a mismatch.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use candle_core::Device;
use image::RgbImage;
use screwsplat_clip::{
    Activation, ClipConfig, ClipImage, ClipModel, ClipTextConfig, ClipVisionConfig, PixelValues,
    expected_tensors,
};
use serde::Deserialize;

/// Largest absolute difference allowed per embedding component.
const EMBEDDING_TOLERANCE: f32 = 1e-4;

/// Largest absolute difference allowed per normalised pixel value. The
/// resampling is Pillow's in integer arithmetic on both sides, so only the
/// float rounding of the rescale and normalisation could differ (measured:
/// the values are identical).
const PIXEL_TOLERANCE: f32 = 1e-6;

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/hf_tiny_clip")
}

/// The fields of `transformers`' `CLIPConfig` that decide the architecture.
#[derive(Deserialize)]
struct HfConfig {
    projection_dim: usize,
    logit_scale_init_value: f32,
    text_config: HfTextConfig,
    vision_config: HfVisionConfig,
}

#[derive(Deserialize)]
struct HfTextConfig {
    vocab_size: usize,
    hidden_size: usize,
    intermediate_size: usize,
    max_position_embeddings: usize,
    num_hidden_layers: usize,
    num_attention_heads: usize,
    hidden_act: String,
    layer_norm_eps: f64,
    eos_token_id: u32,
}

#[derive(Deserialize)]
struct HfVisionConfig {
    hidden_size: usize,
    intermediate_size: usize,
    num_hidden_layers: usize,
    num_attention_heads: usize,
    num_channels: usize,
    image_size: usize,
    patch_size: usize,
    hidden_act: String,
    layer_norm_eps: f64,
}

/// The reference's inputs and outputs (`reference.json`).
#[derive(Deserialize)]
struct Reference {
    images: Vec<Image>,
    /// One `3 x size x size` array per image, `[c][y][x]`.
    pixel_values: Vec<Vec<f32>>,
    image_embeds: Vec<Vec<f32>>,
    image_embeds_normalised: Vec<Vec<f32>>,
    texts: Vec<String>,
    input_ids: Vec<Vec<u32>>,
    text_embeds: Vec<Vec<f32>>,
    text_embeds_normalised: Vec<Vec<f32>>,
    normalised: BTreeMap<String, bool>,
}

#[derive(Deserialize)]
struct Image {
    width: u32,
    height: u32,
    /// `height * width * 3` bytes, row after row.
    rgb: Vec<u8>,
}

impl Image {
    fn to_rgb(&self) -> RgbImage {
        RgbImage::from_raw(self.width, self.height, self.rgb.clone())
            .expect("the fixture image's buffer matches its size")
    }
}

fn read_json<T: for<'de> Deserialize<'de>>(name: &str) -> T {
    let path = fixture_dir().join(name);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("cannot parse {}: {e}", path.display()))
}

fn reference() -> Reference {
    read_json("reference.json")
}

/// Our configuration for the reference's `config.json`, refusing what the
/// candle encoders cannot express (they use QuickGELU and a layer-norm
/// epsilon of 1e-5 throughout).
fn config() -> ClipConfig {
    let hf: HfConfig = read_json("config.json");
    let (t, v) = (&hf.text_config, &hf.vision_config);
    for (what, act, eps) in [
        ("text", &t.hidden_act, t.layer_norm_eps),
        ("vision", &v.hidden_act, v.layer_norm_eps),
    ] {
        assert_eq!(act, "quick_gelu", "{what} activation");
        assert_eq!(eps, 1e-5, "{what} layer-norm epsilon");
    }
    // The text encoder pools the highest id, which is `<end_of_text>` only
    // if that is the last id of the vocabulary.
    assert_eq!(t.eos_token_id as usize, t.vocab_size - 1);
    ClipConfig {
        text_config: ClipTextConfig {
            vocab_size: t.vocab_size,
            embed_dim: t.hidden_size,
            activation: Activation::QuickGelu,
            intermediate_size: t.intermediate_size,
            max_position_embeddings: t.max_position_embeddings,
            pad_with: None,
            num_hidden_layers: t.num_hidden_layers,
            num_attention_heads: t.num_attention_heads,
            projection_dim: hf.projection_dim,
        },
        vision_config: ClipVisionConfig {
            embed_dim: v.hidden_size,
            activation: Activation::QuickGelu,
            intermediate_size: v.intermediate_size,
            num_hidden_layers: v.num_hidden_layers,
            num_attention_heads: v.num_attention_heads,
            projection_dim: hf.projection_dim,
            num_channels: v.num_channels,
            image_size: v.image_size,
            patch_size: v.patch_size,
        },
        logit_scale_init_value: hf.logit_scale_init_value,
        image_size: v.image_size,
    }
}

fn model() -> ClipModel {
    ClipModel::load_with_config(&fixture_dir().join("model.safetensors"), config()).unwrap()
}

/// The largest per-component absolute difference, after checking the shapes agree.
fn max_abs_diff(ours: &[Vec<f32>], theirs: &[Vec<f32>]) -> f32 {
    assert_eq!(ours.len(), theirs.len(), "number of vectors");
    ours.iter()
        .zip(theirs)
        .flat_map(|(a, b)| {
            assert_eq!(a.len(), b.len(), "vector length");
            a.iter().zip(b).map(|(x, y)| (x - y).abs())
        })
        .fold(0.0, f32::max)
}

fn pixel_values(reference: &Reference, size: usize) -> Vec<PixelValues> {
    reference
        .pixel_values
        .iter()
        .map(|p| PixelValues::from_chw(p.clone(), size).unwrap())
        .collect()
}

#[test]
fn the_fixture_is_what_the_tests_assume() {
    let r = reference();
    assert!(!r.normalised["image_embeds"]);
    assert!(!r.normalised["text_embeds"]);
    assert!(r.normalised["image_embeds_normalised"]);
    assert!(r.normalised["text_embeds_normalised"]);
    // The normalised features are the raw ones over their norms.
    for (raw, unit) in [
        (&r.image_embeds, &r.image_embeds_normalised),
        (&r.text_embeds, &r.text_embeds_normalised),
    ] {
        let divided: Vec<Vec<f32>> = raw
            .iter()
            .map(|v| {
                let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
                assert!(n > 0.1, "a feature vector is nearly zero");
                v.iter().map(|x| x / n).collect()
            })
            .collect();
        assert!(max_abs_diff(&divided, unit) < 1e-6);
    }
    assert_eq!(r.images.len(), r.pixel_values.len());
    assert_eq!(r.images.len(), r.image_embeds.len());
    assert_eq!(r.texts.len(), r.input_ids.len());
    assert_eq!(r.texts.len(), r.text_embeds.len());
    assert!(r.images.len() >= 2 && r.texts.len() >= 2);
}

#[test]
fn the_reference_file_holds_exactly_the_tensors_the_model_reads() {
    let path = fixture_dir().join("model.safetensors");
    let file = candle_core::safetensors::load(&path, &Device::Cpu).unwrap();
    let present: BTreeMap<String, Vec<usize>> = file
        .iter()
        .map(|(name, t)| (name.clone(), t.dims().to_vec()))
        .collect();
    let expected: BTreeMap<String, Vec<usize>> = expected_tensors(&config())
        .unwrap()
        .into_iter()
        .map(|s| (s.name, s.shape))
        .collect();
    assert_eq!(present, expected);
}

#[test]
fn token_ids_match_open_clip() {
    let r = reference();
    let model = model();
    for (text, want) in r.texts.iter().zip(&r.input_ids) {
        assert_eq!(&model.tokenizer().encode(text), want, "{text:?}");
    }
}

#[test]
fn text_embeddings_match_transformers() {
    let r = reference();
    let model = model();
    let texts: Vec<&str> = r.texts.iter().map(String::as_str).collect();
    let ours = model.encode_texts(&texts).unwrap();
    let diff = max_abs_diff(&ours, &r.text_embeds_normalised);
    eprintln!("text embeddings: max |ours - transformers| = {diff:e}");
    assert!(
        diff <= EMBEDDING_TOLERANCE,
        "text embeddings differ by {diff}"
    );
}

#[test]
fn image_embeddings_of_the_same_pixels_match_transformers() {
    let r = reference();
    let model = model();
    let ours = model
        .encode_pixels(&pixel_values(&r, model.image_size()))
        .unwrap();
    let diff = max_abs_diff(&ours, &r.image_embeds_normalised);
    eprintln!("image embeddings (reference pixels): max |ours - transformers| = {diff:e}");
    assert!(
        diff <= EMBEDDING_TOLERANCE,
        "image embeddings differ by {diff}"
    );
}

#[test]
fn preprocessing_matches_clip_image_processor() {
    let r = reference();
    let model = model();
    let theirs = pixel_values(&r, model.image_size());
    let ours: Vec<PixelValues> = r
        .images
        .iter()
        .map(|img| model.preprocess(&ClipImage::Rgb8(&img.to_rgb())).unwrap())
        .collect();
    let diff = max_abs_diff(
        &ours
            .into_iter()
            .map(PixelValues::into_vec)
            .collect::<Vec<_>>(),
        &theirs
            .into_iter()
            .map(PixelValues::into_vec)
            .collect::<Vec<_>>(),
    );
    eprintln!("pixel values: max |ours - CLIPImageProcessor| = {diff:e}");
    assert!(diff <= PIXEL_TOLERANCE, "pixel values differ by {diff}");
}

#[test]
fn images_embed_end_to_end_as_transformers_does() {
    let r = reference();
    let model = model();
    let images: Vec<RgbImage> = r.images.iter().map(Image::to_rgb).collect();
    let inputs: Vec<ClipImage<'_>> = images.iter().map(ClipImage::Rgb8).collect();
    let ours = model.encode_images(&inputs).unwrap();
    let diff = max_abs_diff(&ours, &r.image_embeds_normalised);
    eprintln!("image embeddings (8-bit images): max |ours - transformers| = {diff:e}");
    assert!(
        diff <= EMBEDDING_TOLERANCE,
        "image embeddings differ by {diff}"
    );
}
