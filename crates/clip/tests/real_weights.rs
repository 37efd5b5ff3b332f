//! Checks on the released CLIP ViT-B/32 weights, run by hand: set
//! `CLIP_WEIGHTS` to the `model.safetensors` of the Hugging Face repository
//! `openai/clip-vit-base-patch32` and pass `--ignored`.

use std::path::PathBuf;

use image::{Rgb, RgbImage};
use screwsplat_clip::{ClipImage, ClipModel, cosine_similarity};

fn weights() -> PathBuf {
    std::env::var_os("CLIP_WEIGHTS")
        .map(PathBuf::from)
        .expect("set CLIP_WEIGHTS to the model.safetensors of openai/clip-vit-base-patch32")
}

#[test]
#[ignore = "needs the released CLIP weights; set CLIP_WEIGHTS"]
fn released_weights_load_and_tell_colours_apart() {
    let model = ClipModel::load(&weights()).unwrap();
    assert_eq!(model.image_size(), 224);
    assert_eq!(model.embedding_dim(), 512);
    let texts = model
        .encode_texts(&["a plain red image", "a plain blue image"])
        .unwrap();
    let red = RgbImage::from_pixel(320, 240, Rgb([220, 20, 20]));
    let blue = RgbImage::from_pixel(320, 240, Rgb([20, 20, 220]));
    let images = model
        .encode_images(&[ClipImage::from(&red), ClipImage::from(&blue)])
        .unwrap();
    for e in texts.iter().chain(&images) {
        assert_eq!(e.len(), 512);
    }
    assert!(cosine_similarity(&images[0], &texts[0]) > cosine_similarity(&images[0], &texts[1]));
    assert!(cosine_similarity(&images[1], &texts[1]) > cosine_similarity(&images[1], &texts[0]));
}
