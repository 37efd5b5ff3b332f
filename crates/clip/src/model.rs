//! Loading CLIP weights and computing embeddings.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use candle_core::safetensors::BufferedSafetensors;
use candle_core::{DType, Device, Shape, Tensor};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder};
use candle_transformers::models::clip::{self, ClipConfig};

use crate::error::{ClipError, ShapeMismatch};
use crate::preprocess::{ClipImage, PixelValues, preprocess};
use crate::tokenize::{ClipTokenizer, VOCAB_SIZE};

/// Name of the weight file in the `openai/clip-vit-base-patch32` repository;
/// [`ClipModel::load`] looks for it when given a folder.
pub const WEIGHTS_FILE: &str = "model.safetensors";

/// Inputs encoded per forward pass, bounding memory on long lists.
const BATCH: usize = 16;

/// A tensor the model reads from its weight file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorSpec {
    /// Name in the Hugging Face `transformers` layout, e.g. `text_projection.weight`.
    pub name: String,
    /// Shape the configuration implies.
    pub shape: Vec<usize>,
}

/// Every tensor a CLIP model with `config` reads, sorted by name.
///
/// Found by building the model once over a backend that records each
/// request and claims to hold every tensor, so optional tensors (which the
/// model would otherwise replace with random or default values when absent)
/// are listed too. Nothing is allocated for the weights themselves.
///
/// # Errors
///
/// If the configuration is invalid.
pub fn expected_tensors(config: &ClipConfig) -> Result<Vec<TensorSpec>, ClipError> {
    validate(config)?;
    let seen = Arc::new(Mutex::new(BTreeMap::new()));
    let recorder = Recorder {
        seen: Arc::clone(&seen),
    };
    let vb = VarBuilder::from_backend(Box::new(recorder), DType::F32, Device::Cpu);
    clip::ClipModel::new(vb, config)?;
    let seen = seen
        .lock()
        .map_err(|_| ClipError::Config("tensor listing was interrupted by a panic".into()))?;
    Ok(seen
        .iter()
        .map(|(name, shape)| TensorSpec {
            name: name.clone(),
            shape: shape.clone(),
        })
        .collect())
}

/// Records requested names and shapes, answering with zero-stride views of
/// one zero so that listing the base model costs no weight memory.
struct Recorder {
    seen: Arc<Mutex<BTreeMap<String, Vec<usize>>>>,
}

impl SimpleBackend for Recorder {
    fn get(
        &self,
        s: Shape,
        name: &str,
        _: Init,
        dtype: DType,
        dev: &Device,
    ) -> candle_core::Result<Tensor> {
        self.seen
            .lock()
            .map_err(|_| candle_core::Error::Msg("tensor listing poisoned".into()))?
            .insert(name.to_string(), s.dims().to_vec());
        Tensor::zeros((), dtype, dev)?.broadcast_as(s)
    }

    fn get_unchecked(&self, name: &str, _: DType, _: &Device) -> candle_core::Result<Tensor> {
        candle_core::bail!("the shape of {name} is unknown, so it cannot be listed")
    }

    fn contains_tensor(&self, _: &str) -> bool {
        true
    }
}

/// The weight file, claiming to hold every tensor so that the model asks
/// for optional ones by name and fails on an absent one instead of
/// substituting values.
struct Strict(BufferedSafetensors);

impl SimpleBackend for Strict {
    fn get(
        &self,
        s: Shape,
        name: &str,
        h: Init,
        dtype: DType,
        dev: &Device,
    ) -> candle_core::Result<Tensor> {
        SimpleBackend::get(&self.0, s, name, h, dtype, dev)
    }

    fn get_unchecked(&self, name: &str, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        self.0.load(name, dev)?.to_dtype(dtype)
    }

    fn contains_tensor(&self, _: &str) -> bool {
        true
    }
}

/// Rejects configurations the encoders or the tokenizer cannot run with.
fn validate(config: &ClipConfig) -> Result<(), ClipError> {
    let t = &config.text_config;
    let v = &config.vision_config;
    let fail = |msg: String| Err(ClipError::Config(msg));
    if t.vocab_size < VOCAB_SIZE {
        return fail(format!(
            "the text vocabulary has {} entries but CLIP's tokenizer emits ids up to {}",
            t.vocab_size,
            VOCAB_SIZE - 1
        ));
    }
    if t.max_position_embeddings < 2 {
        return fail("the text context must hold the start and end tokens".into());
    }
    for (what, dim, heads) in [
        ("text", t.embed_dim, t.num_attention_heads),
        ("vision", v.embed_dim, v.num_attention_heads),
    ] {
        if heads == 0 || dim == 0 || dim % heads != 0 {
            return fail(format!(
                "the {what} width {dim} does not split into {heads} attention heads"
            ));
        }
    }
    if v.patch_size == 0 || v.image_size == 0 || !v.image_size.is_multiple_of(v.patch_size) {
        return fail(format!(
            "the image size {} is not a multiple of the patch size {}",
            v.image_size, v.patch_size
        ));
    }
    if v.num_channels != 3 {
        return fail(format!(
            "the vision encoder takes {} channels, not RGB",
            v.num_channels
        ));
    }
    Ok(())
}

/// A CLIP model (text and vision encoders with their projections) on the CPU.
pub struct ClipModel {
    model: clip::ClipModel,
    config: ClipConfig,
    tokenizer: ClipTokenizer,
    device: Device,
}

impl ClipModel {
    /// Loads CLIP ViT-B/32 from `path`: the `model.safetensors` of the Hugging
    /// Face repository `openai/clip-vit-base-patch32`, or a folder holding it.
    ///
    /// # Errors
    ///
    /// If the file is absent (the message says where to get it), unreadable,
    /// lacks any tensor the model needs, or holds one of another shape.
    pub fn load(path: &Path) -> Result<Self, ClipError> {
        Self::load_with_config(path, ClipConfig::vit_base_patch32())
    }

    /// Loads weights in the Hugging Face `transformers` CLIP layout for an
    /// architecture described by `config`.
    ///
    /// Every tensor [`expected_tensors`] lists must be in the file with that
    /// shape; extra tensors are ignored. Weights are converted to `f32`.
    ///
    /// # Errors
    ///
    /// As [`ClipModel::load`], and for a configuration the tokenizer or the
    /// encoders cannot run with.
    pub fn load_with_config(path: &Path, config: ClipConfig) -> Result<Self, ClipError> {
        let expected = expected_tensors(&config)?;
        let path = resolve(path)?;
        let bytes = std::fs::read(&path).map_err(|source| ClipError::Io {
            path: path.clone(),
            source,
        })?;
        let weights =
            BufferedSafetensors::new(bytes).map_err(|source| ClipError::InvalidWeights {
                path: path.clone(),
                source,
            })?;
        let present: BTreeMap<String, Vec<usize>> = weights
            .tensors()
            .into_iter()
            .map(|(name, view)| (name, view.shape().to_vec()))
            .collect();
        check_tensors(&path, &expected, &present)?;
        let device = Device::Cpu;
        let vb = VarBuilder::from_backend(Box::new(Strict(weights)), DType::F32, device.clone());
        let model = clip::ClipModel::new(vb, &config)?;
        let tokenizer = ClipTokenizer::new(config.text_config.max_position_embeddings);
        Ok(Self {
            model,
            config,
            tokenizer,
            device,
        })
    }

    /// The architecture.
    pub fn config(&self) -> &ClipConfig {
        &self.config
    }

    /// The tokenizer, producing as many ids as the text encoder has positions.
    pub fn tokenizer(&self) -> &ClipTokenizer {
        &self.tokenizer
    }

    /// Side length of the square images the vision encoder takes (224 for ViT-B/32).
    pub fn image_size(&self) -> usize {
        self.config.vision_config.image_size
    }

    /// Length of the shared image-text embeddings (512 for ViT-B/32).
    pub fn embedding_dim(&self) -> usize {
        self.config.vision_config.projection_dim
    }

    /// CLIP's preprocessing of `image` for this model's input size.
    ///
    /// # Errors
    ///
    /// If the image is empty or its buffer length disagrees with its size.
    pub fn preprocess(&self, image: &ClipImage<'_>) -> Result<PixelValues, ClipError> {
        preprocess(image, self.image_size())
    }

    /// L2-normalised image embeddings, one per image, in order.
    ///
    /// # Errors
    ///
    /// If an image is malformed or the forward pass fails.
    pub fn encode_images(&self, images: &[ClipImage<'_>]) -> Result<Vec<Vec<f32>>, ClipError> {
        let pixels = images
            .iter()
            .map(|img| self.preprocess(img))
            .collect::<Result<Vec<_>, _>>()?;
        self.encode_pixels(&pixels)
    }

    /// The L2-normalised embedding of one image.
    ///
    /// # Errors
    ///
    /// As [`ClipModel::encode_images`].
    pub fn encode_image(&self, image: &ClipImage<'_>) -> Result<Vec<f32>, ClipError> {
        Ok(self.encode_images(std::slice::from_ref(image))?.remove(0))
    }

    /// L2-normalised embeddings of already preprocessed images.
    ///
    /// # Errors
    ///
    /// If an input's size is not [`ClipModel::image_size`] or the forward pass fails.
    pub fn encode_pixels(&self, pixels: &[PixelValues]) -> Result<Vec<Vec<f32>>, ClipError> {
        let size = self.image_size();
        if let Some(p) = pixels.iter().find(|p| p.size() != size) {
            return Err(ClipError::Image(format!(
                "the vision encoder takes {size}x{size} inputs, got {0}x{0}",
                p.size()
            )));
        }
        let mut out = Vec::with_capacity(pixels.len());
        for chunk in pixels.chunks(BATCH) {
            let flat: Vec<f32> = chunk
                .iter()
                .flat_map(|p| p.data().iter().copied())
                .collect();
            let input = Tensor::from_vec(flat, (chunk.len(), 3, size, size), &self.device)?;
            let features = self.model.get_image_features(&input)?;
            out.extend(features.to_vec2::<f32>()?.into_iter().map(l2_normalised));
        }
        Ok(out)
    }

    /// L2-normalised text embeddings, one per text, in order.
    ///
    /// # Errors
    ///
    /// If the forward pass fails.
    pub fn encode_texts(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, ClipError> {
        let context = self.tokenizer.context_length();
        let mut out = Vec::with_capacity(texts.len());
        for chunk in texts.chunks(BATCH) {
            let ids: Vec<u32> = chunk
                .iter()
                .flat_map(|t| self.tokenizer.encode(t))
                .collect();
            let input = Tensor::from_vec(ids, (chunk.len(), context), &self.device)?;
            let features = self.model.get_text_features(&input)?;
            out.extend(features.to_vec2::<f32>()?.into_iter().map(l2_normalised));
        }
        Ok(out)
    }

    /// The L2-normalised embedding of one text.
    ///
    /// # Errors
    ///
    /// If the forward pass fails.
    pub fn encode_text(&self, text: &str) -> Result<Vec<f32>, ClipError> {
        Ok(self.encode_texts(&[text])?.remove(0))
    }
}

impl std::fmt::Debug for ClipModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClipModel")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

/// The weight file `path` names: the file itself, or [`WEIGHTS_FILE`] in a folder.
fn resolve(path: &Path) -> Result<PathBuf, ClipError> {
    let file = if path.is_dir() {
        path.join(WEIGHTS_FILE)
    } else {
        path.to_path_buf()
    };
    if !file.is_file() {
        return Err(ClipError::WeightsNotFound { path: file });
    }
    Ok(file)
}

/// Fails with every absent or misshapen tensor at once, so one error names
/// all that is wrong with the file.
fn check_tensors(
    path: &Path,
    expected: &[TensorSpec],
    present: &BTreeMap<String, Vec<usize>>,
) -> Result<(), ClipError> {
    let mut missing = BTreeSet::new();
    let mut mismatches = Vec::new();
    for spec in expected {
        match present.get(&spec.name) {
            None => {
                missing.insert(spec.name.clone());
            }
            Some(found) if *found != spec.shape => mismatches.push(ShapeMismatch {
                name: spec.name.clone(),
                expected: spec.shape.clone(),
                found: found.clone(),
            }),
            Some(_) => {}
        }
    }
    if !missing.is_empty() {
        return Err(ClipError::MissingTensors {
            path: path.to_path_buf(),
            missing: missing.into_iter().collect(),
        });
    }
    if !mismatches.is_empty() {
        return Err(ClipError::ShapeMismatch {
            path: path.to_path_buf(),
            mismatches,
        });
    }
    Ok(())
}

/// `v / |v|`, accumulated in double precision; a zero vector stays zero.
fn l2_normalised(mut v: Vec<f32>) -> Vec<f32> {
    let norm = v
        .iter()
        .map(|&x| f64::from(x) * f64::from(x))
        .sum::<f64>()
        .sqrt();
    if norm > 0.0 {
        for x in &mut v {
            *x = (f64::from(*x) / norm) as f32;
        }
    }
    v
}
