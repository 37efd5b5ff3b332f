//! CLIP's image preprocessing: shorter side to the model's input size with
//! bicubic resampling, centre crop, scaling to [0, 1], per-channel
//! normalisation, channel-first layout.
//!
//! The steps follow the Hugging Face `CLIPImageProcessor` used with
//! `openai/clip-vit-base-patch32`, whose resize is Pillow's. Pillow's
//! bicubic resampling is reproduced here rather than borrowed from the
//! `image` crate because the two differ: Pillow runs the horizontal pass
//! first and rounds 8-bit images to 8 bits with fixed-point weights after
//! each pass, which shifts pixel values by a few levels.

use image::RgbImage;

use crate::error::ClipError;

/// CLIP's per-channel mean (RGB), subtracted after scaling to [0, 1].
// The digits are CLIP's published ones, kept so they can be compared with
// the reference; `f32` rounds them as the reference's float32 arrays do.
#[allow(clippy::excessive_precision)]
pub const CLIP_MEAN: [f32; 3] = [0.481_454_66, 0.457_827_5, 0.408_210_73];

/// CLIP's per-channel standard deviation (RGB), divided by after the mean.
#[allow(clippy::excessive_precision)]
pub const CLIP_STD: [f32; 3] = [0.268_629_54, 0.261_302_58, 0.275_777_11];

/// An RGB image to embed.
#[derive(Debug, Clone, Copy)]
pub enum ClipImage<'a> {
    /// An 8-bit image; preprocessed exactly as CLIP's own pipeline does.
    Rgb8(&'a RgbImage),
    /// Linear-memory RGB values in [0, 1], indexed `[y][x][c]`, such as a render.
    ///
    /// Resampled in floating point with neither 8-bit rounding nor clipping
    /// between the passes (as Pillow treats float images), then clamped to
    /// [0, 1], the range an 8-bit image would have been clipped to. To match the 8-bit pipeline bit for bit,
    /// quantise to an [`RgbImage`] and pass [`ClipImage::Rgb8`].
    RgbF32 {
        /// `height * width * 3` values, row after row.
        data: &'a [f32],
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
    },
}

impl<'a> ClipImage<'a> {
    /// A float RGB buffer `[y][x][c]` with values in [0, 1].
    pub fn from_f32(data: &'a [f32], width: usize, height: usize) -> Self {
        Self::RgbF32 {
            data,
            width,
            height,
        }
    }

    /// Width and height in pixels.
    pub fn dimensions(&self) -> (usize, usize) {
        match self {
            Self::Rgb8(img) => (img.width() as usize, img.height() as usize),
            Self::RgbF32 { width, height, .. } => (*width, *height),
        }
    }
}

impl<'a> From<&'a RgbImage> for ClipImage<'a> {
    fn from(img: &'a RgbImage) -> Self {
        Self::Rgb8(img)
    }
}

/// A preprocessed image: normalised values of a `size x size` crop in
/// channel-first layout `[c][y][x]`, the vision encoder's input.
#[derive(Debug, Clone, PartialEq)]
pub struct PixelValues {
    size: usize,
    data: Vec<f32>,
}

impl PixelValues {
    /// Wraps values already in CLIP's normalised `[c][y][x]` layout.
    ///
    /// # Errors
    ///
    /// If `data` does not hold `3 * size * size` values.
    pub fn from_chw(data: Vec<f32>, size: usize) -> Result<Self, ClipError> {
        if size == 0 || data.len() != 3 * size * size {
            return Err(ClipError::Image(format!(
                "{} values cannot form a 3x{size}x{size} input",
                data.len()
            )));
        }
        Ok(Self { size, data })
    }

    /// Side length of the square crop.
    pub fn size(&self) -> usize {
        self.size
    }

    /// The values, `[c][y][x]`.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The value of channel `c` at pixel (`x`, `y`) of the crop.
    pub fn get(&self, c: usize, x: usize, y: usize) -> f32 {
        self.data[(c * self.size + y) * self.size + x]
    }

    /// The values, `[c][y][x]`, by value.
    pub fn into_vec(self) -> Vec<f32> {
        self.data
    }
}

/// Width and height after scaling the shorter side to `size`, computed as
/// the reference does (`int(size * long / short)`), so that odd aspect ratios
/// give the same long side.
pub fn resized_dimensions(width: usize, height: usize, size: usize) -> (usize, usize) {
    let (short, long) = if width <= height {
        (width, height)
    } else {
        (height, width)
    };
    if short == size {
        return (width, height);
    }
    let new_long = ((size * long) as f64 / short as f64) as usize;
    if width <= height {
        (size, new_long)
    } else {
        (new_long, size)
    }
}

/// CLIP's preprocessing of `image` for a vision encoder with `size x size` input.
///
/// Resize so the shorter side is `size` (bicubic), crop the centre
/// `size x size` (offsets rounded down), scale 8-bit values by 1/255,
/// subtract [`CLIP_MEAN`] and divide by [`CLIP_STD`].
///
/// # Errors
///
/// If the image is empty, its buffer length disagrees with its size, or `size` is zero.
pub fn preprocess(image: &ClipImage<'_>, size: usize) -> Result<PixelValues, ClipError> {
    if size == 0 {
        return Err(ClipError::Image("the crop size must be positive".into()));
    }
    let (width, height) = image.dimensions();
    if width == 0 || height == 0 {
        return Err(ClipError::Image(format!(
            "a {width}x{height} image has no pixels"
        )));
    }
    let (new_w, new_h) = resized_dimensions(width, height, size);
    // The shorter side becomes `size` and the longer one at least that, so the crop fits.
    let left = (new_w - size) / 2;
    let top = (new_h - size) / 2;
    let plane = size * size;
    let mut out = vec![0.0f32; 3 * plane];
    let mut store = |x: usize, y: usize, rgb: [f32; 3]| {
        for c in 0..3 {
            out[c * plane + y * size + x] = (rgb[c] - CLIP_MEAN[c]) / CLIP_STD[c];
        }
    };
    match image {
        ClipImage::Rgb8(img) => {
            let src = Plane {
                width,
                height,
                data: img.as_raw().clone(),
            };
            let resized = resample(src, new_w, new_h, Pass8);
            // The reference scales in double precision, then stores single.
            let scale = 1.0f64 / 255.0;
            for y in 0..size {
                for x in 0..size {
                    let i = ((top + y) * new_w + left + x) * 3;
                    let px = &resized.data[i..i + 3];
                    store(x, y, [0, 1, 2].map(|c| (f64::from(px[c]) * scale) as f32));
                }
            }
        }
        ClipImage::RgbF32 { data, .. } => {
            if data.len() != width * height * 3 {
                return Err(ClipError::Image(format!(
                    "a {width}x{height} RGB image needs {} values, got {}",
                    width * height * 3,
                    data.len()
                )));
            }
            let src = Plane {
                width,
                height,
                data: data.to_vec(),
            };
            let resized = resample(src, new_w, new_h, PassF32);
            for y in 0..size {
                for x in 0..size {
                    let i = ((top + y) * new_w + left + x) * 3;
                    let px = &resized.data[i..i + 3];
                    store(x, y, [0, 1, 2].map(|c| px[c].clamp(0.0, 1.0)));
                }
            }
        }
    }
    Ok(PixelValues { size, data: out })
}

/// An interleaved RGB image of any sample type.
struct Plane<T> {
    width: usize,
    height: usize,
    data: Vec<T>,
}

/// Pillow's bicubic kernel (a = -0.5) on support [-2, 2].
fn bicubic(x: f64) -> f64 {
    const A: f64 = -0.5;
    let x = x.abs();
    if x < 1.0 {
        ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0
    } else if x < 2.0 {
        (((x - 5.0) * x + 8.0) * x - 4.0) * A
    } else {
        0.0
    }
}

/// Per output sample: the first input index and the normalised weights
/// of the inputs from there on.
struct Taps {
    first: Vec<usize>,
    weights: Vec<Vec<f64>>,
}

/// Pillow's `precompute_coeffs` for a full-image box: the kernel is widened
/// by the scale factor when shrinking (antialiasing), window bounds are
/// rounded the same way, and the weights are normalised to sum to one.
fn taps(in_size: usize, out_size: usize) -> Taps {
    let scale = in_size as f64 / out_size as f64;
    let filterscale = scale.max(1.0);
    let support = 2.0 * filterscale;
    let inv = 1.0 / filterscale;
    let mut first = Vec::with_capacity(out_size);
    let mut weights = Vec::with_capacity(out_size);
    for xx in 0..out_size {
        let center = (xx as f64 + 0.5) * scale;
        // `as` truncates toward zero like the reference's C cast.
        let xmin = ((center - support + 0.5) as i64).max(0);
        let xmax = ((center + support + 0.5) as i64).min(in_size as i64);
        let mut w: Vec<f64> = (xmin..xmax)
            .map(|x| bicubic((x as f64 - center + 0.5) * inv))
            .collect();
        let total: f64 = w.iter().sum();
        if total != 0.0 {
            for v in &mut w {
                *v /= total;
            }
        }
        first.push(xmin as usize);
        weights.push(w);
    }
    Taps { first, weights }
}

/// How one resampling pass combines samples of a given type.
trait Pass: Copy {
    /// The sample type.
    type Sample: Copy + Default;
    /// The weights in the form the pass multiplies by.
    type Weight;
    /// Converts normalised weights.
    fn weights(w: &[f64]) -> Vec<Self::Weight>;
    /// The weighted sum of `samples` (one channel, in order).
    fn combine(w: &[Self::Weight], samples: impl Iterator<Item = Self::Sample>) -> Self::Sample;
}

/// Pillow's 8-bit pass: 22-bit fixed-point weights, rounding, clipping to 0..=255.
#[derive(Clone, Copy)]
struct Pass8;

const PRECISION_BITS: u32 = 32 - 8 - 2;

impl Pass for Pass8 {
    type Sample = u8;
    type Weight = i64;

    fn weights(w: &[f64]) -> Vec<i64> {
        let one = f64::from(1u32 << PRECISION_BITS);
        w.iter()
            .map(|&k| {
                if k < 0.0 {
                    (-0.5 + k * one) as i64
                } else {
                    (0.5 + k * one) as i64
                }
            })
            .collect()
    }

    fn combine(w: &[i64], samples: impl Iterator<Item = u8>) -> u8 {
        let mut ss: i64 = 1 << (PRECISION_BITS - 1);
        for (k, s) in w.iter().zip(samples) {
            ss += i64::from(s) * k;
        }
        if ss >= (1i64 << PRECISION_BITS) << 8 {
            255
        } else if ss <= 0 {
            0
        } else {
            (ss >> PRECISION_BITS) as u8
        }
    }
}

/// Pillow's float pass: double-precision sums stored as single precision.
#[derive(Clone, Copy)]
struct PassF32;

impl Pass for PassF32 {
    type Sample = f32;
    type Weight = f64;

    fn weights(w: &[f64]) -> Vec<f64> {
        w.to_vec()
    }

    fn combine(w: &[f64], samples: impl Iterator<Item = f32>) -> f32 {
        let mut ss = 0.0f64;
        for (k, s) in w.iter().zip(samples) {
            ss += f64::from(s) * k;
        }
        ss as f32
    }
}

/// Pillow's two-pass resize: horizontal first, then vertical, each pass
/// skipped when its dimension does not change.
fn resample<P: Pass>(
    src: Plane<P::Sample>,
    new_w: usize,
    new_h: usize,
    _pass: P,
) -> Plane<P::Sample> {
    let mut img = src;
    if new_w != img.width {
        let t = taps(img.width, new_w);
        let w: Vec<Vec<P::Weight>> = t.weights.iter().map(|w| P::weights(w)).collect();
        let mut data = vec![P::Sample::default(); new_w * img.height * 3];
        for y in 0..img.height {
            let row = &img.data[y * img.width * 3..(y + 1) * img.width * 3];
            for xx in 0..new_w {
                let x0 = t.first[xx];
                for c in 0..3 {
                    let samples = (x0..x0 + w[xx].len()).map(|x| row[x * 3 + c]);
                    data[(y * new_w + xx) * 3 + c] = P::combine(&w[xx], samples);
                }
            }
        }
        img = Plane {
            width: new_w,
            height: img.height,
            data,
        };
    }
    if new_h != img.height {
        let t = taps(img.height, new_h);
        let w: Vec<Vec<P::Weight>> = t.weights.iter().map(|w| P::weights(w)).collect();
        let width = img.width;
        let mut data = vec![P::Sample::default(); width * new_h * 3];
        for yy in 0..new_h {
            let y0 = t.first[yy];
            for x in 0..width {
                for c in 0..3 {
                    let samples = (y0..y0 + w[yy].len()).map(|y| img.data[(y * width + x) * 3 + c]);
                    data[(yy * width + x) * 3 + c] = P::combine(&w[yy], samples);
                }
            }
        }
        img = Plane {
            width,
            height: new_h,
            data,
        };
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_matches_hand_values() {
        assert_eq!(bicubic(0.0), 1.0);
        assert_eq!(bicubic(0.25), 0.8671875);
        assert_eq!(bicubic(0.75), 0.2265625);
        assert_eq!(bicubic(1.25), -0.0703125);
        assert_eq!(bicubic(1.0), 0.0);
        assert_eq!(bicubic(2.0), 0.0);
    }

    #[test]
    fn halving_four_samples_uses_the_widened_kernel() {
        let t = taps(4, 2);
        assert_eq!(t.first, vec![0, 0]);
        let sum = 0.8671875 * 2.0 + 0.2265625 - 0.0703125;
        let expect0 = [0.8671875, 0.8671875, 0.2265625, -0.0703125].map(|w| w / sum);
        assert_eq!(t.weights[0], expect0.to_vec());
        let mut expect1 = expect0;
        expect1.reverse();
        assert_eq!(t.weights[1], expect1.to_vec());
    }

    #[test]
    fn same_size_is_identity() {
        let t = taps(5, 5);
        for (i, w) in t.weights.iter().enumerate() {
            for (j, &v) in w.iter().enumerate() {
                let expect = if t.first[i] + j == i { 1.0 } else { 0.0 };
                assert_eq!(v, expect);
            }
        }
    }

    #[test]
    fn resized_dimensions_truncate_like_the_reference() {
        assert_eq!(resized_dimensions(640, 480, 224), (298, 224));
        assert_eq!(resized_dimensions(480, 640, 224), (224, 298));
        assert_eq!(resized_dimensions(224, 300, 224), (224, 300));
        assert_eq!(resized_dimensions(100, 100, 224), (224, 224));
        // 224 * 3 / 2 = 336 exactly.
        assert_eq!(resized_dimensions(300, 200, 224), (336, 224));
    }
}
