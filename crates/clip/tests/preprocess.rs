//! CLIP preprocessing against hand-computed cases.

use image::{Rgb, RgbImage};
use screwsplat_clip::{CLIP_MEAN, CLIP_STD, ClipImage, preprocess};

/// `(v - mean) / std` per channel, in the reference's single precision.
fn normalised(rgb: [f32; 3]) -> [f32; 3] {
    [0, 1, 2].map(|c| (rgb[c] - CLIP_MEAN[c]) / CLIP_STD[c])
}

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn constant_colours_give_known_values() {
    // Values computed by hand in double precision: (v / 255 - mean) / std.
    let cases: [([u8; 3], [f32; 3]); 3] = [
        ([255, 255, 255], [1.930_336_3, 2.074_883_8, 2.145_897]),
        ([0, 0, 0], [-1.792_262_5, -1.752_097_1, -1.480_219_8]),
        ([255, 128, 0], [1.930_336_3, 0.168_897_24, -1.480_219_8]),
    ];
    for (rgb, expect) in cases {
        // Non-square and needing a resize, which must keep a constant constant.
        let img = RgbImage::from_pixel(300, 200, Rgb(rgb));
        let p = preprocess(&ClipImage::from(&img), 224).unwrap();
        assert_eq!(p.size(), 224);
        assert_eq!(p.data().len(), 3 * 224 * 224);
        for (c, &want) in expect.iter().enumerate() {
            for &(x, y) in &[(0, 0), (223, 223), (111, 57)] {
                assert!(close(p.get(c, x, y), want, 1e-5), "{rgb:?} c{c}");
            }
            let plane = &p.data()[c * 224 * 224..(c + 1) * 224 * 224];
            assert!(plane.iter().all(|&v| v == plane[0]));
        }
        let float: Vec<f32> = img.as_raw().iter().map(|&v| f32::from(v) / 255.0).collect();
        let q = preprocess(&ClipImage::from_f32(&float, 300, 200), 224).unwrap();
        assert!(
            q.data()
                .iter()
                .zip(p.data())
                .all(|(a, b)| close(*a, *b, 1e-5))
        );
    }
}

#[test]
fn crop_takes_the_centre_without_resizing_a_224_short_side() {
    // Left half red, right half blue; the crop spans columns 112..336.
    let img = RgbImage::from_fn(448, 224, |x, _| {
        if x < 224 {
            Rgb([255, 0, 0])
        } else {
            Rgb([0, 0, 255])
        }
    });
    let p = preprocess(&ClipImage::from(&img), 224).unwrap();
    let red = normalised([1.0, 0.0, 0.0]);
    let blue = normalised([0.0, 0.0, 1.0]);
    for y in [0, 100, 223] {
        for x in 0..224 {
            let expect = if x < 112 { red } else { blue };
            for (c, &want) in expect.iter().enumerate() {
                assert_eq!(p.get(c, x, y), want, "x{x} y{y} c{c}");
            }
        }
    }
}

#[test]
fn crop_offsets_round_down() {
    // Width 227: the reference's offset is (227 - 224) // 2 = 1.
    let img = RgbImage::from_fn(227, 224, |x, y| Rgb([x as u8, y as u8, 7]));
    let p = preprocess(&ClipImage::from(&img), 224).unwrap();
    for x in [0usize, 5, 223] {
        let want = normalised([(x + 1) as f32 / 255.0, 3.0 / 255.0, 7.0 / 255.0]);
        assert!(close(p.get(0, x, 3), want[0], 1e-6));
        assert!(close(p.get(1, x, 3), want[1], 1e-6));
        assert!(close(p.get(2, x, 3), want[2], 1e-6));
    }
}

#[test]
fn channels_come_first() {
    let img = RgbImage::from_pixel(2, 2, Rgb([255, 0, 128]));
    let p = preprocess(&ClipImage::from(&img), 2).unwrap();
    let v = normalised([1.0, 0.0, 128.0 / 255.0]);
    let d = p.data();
    assert_eq!(d.len(), 12);
    assert!(d[0..4].iter().all(|&x| close(x, v[0], 1e-6)));
    assert!(d[4..8].iter().all(|&x| close(x, v[1], 1e-6)));
    assert!(d[8..12].iter().all(|&x| close(x, v[2], 1e-6)));
}

#[test]
fn bicubic_halving_matches_hand_weights() {
    // A 4x2 image to a 1-pixel crop: the short side 2 -> 1, the long side
    // 4 -> 2 and the crop keeps output column 0. Shrinking by 2 widens the
    // kernel to support 4, so output column 0 (centre 1) weighs inputs 0..3
    // by k(0.25), k(0.25), k(0.75), k(1.25) = 0.8671875, 0.8671875,
    // 0.2265625, -0.0703125 over their sum 1.890625; both rows weigh the same.
    let cols = [0.0f32, 0.2, 0.6, 1.0];
    let hand = (0.2 * 0.867_187_5 + 0.6 * 0.226_562_5 - 0.070_312_5) / 1.890_625;
    assert!(close(hand, 0.126_446_28, 1e-7));

    let float: Vec<f32> = (0..2)
        .flat_map(|_| cols.iter().flat_map(|&v| [v, v, v]))
        .collect();
    let p = preprocess(&ClipImage::from_f32(&float, 4, 2), 1).unwrap();
    let want = normalised([hand; 3]);
    for (c, &w) in want.iter().enumerate() {
        assert!(close(p.get(c, 0, 0), w, 1e-6), "c{c}");
    }

    // The 8-bit path rounds each pass: 255 * hand = 32.24 gives level 32.
    let img = RgbImage::from_fn(4, 2, |x, _| {
        let v = [0u8, 51, 153, 255][x as usize];
        Rgb([v, v, v])
    });
    let p = preprocess(&ClipImage::from(&img), 1).unwrap();
    let want = normalised([32.0 / 255.0; 3]);
    for (c, &w) in want.iter().enumerate() {
        assert!(close(p.get(c, 0, 0), w, 1e-6), "c{c}");
    }
}

#[test]
fn downscaled_halves_stay_pure_away_from_the_edge() {
    // 448x448, left red and right blue, halved to 224: output column x sees
    // inputs within 4 of 2x + 1, so x <= 109 is all red and x >= 114 all blue.
    let img = RgbImage::from_fn(448, 448, |x, _| {
        if x < 224 {
            Rgb([255, 0, 0])
        } else {
            Rgb([0, 0, 255])
        }
    });
    let p = preprocess(&ClipImage::from(&img), 224).unwrap();
    let red = normalised([1.0, 0.0, 0.0]);
    let blue = normalised([0.0, 0.0, 1.0]);
    for y in [0, 111, 223] {
        for x in 0..224 {
            if x <= 109 {
                assert!((0..3).all(|c| close(p.get(c, x, y), red[c], 1e-6)), "x{x}");
            } else if x >= 114 {
                assert!((0..3).all(|c| close(p.get(c, x, y), blue[c], 1e-6)), "x{x}");
            }
        }
        // Red fades out across the edge.
        let r: Vec<f32> = (109..115).map(|x| p.get(0, x, y)).collect();
        assert!(r.windows(2).all(|w| w[0] >= w[1]), "{r:?}");
        assert!(r[0] > r[5]);
    }
}

#[test]
fn float_and_8_bit_paths_agree_to_rounding() {
    // Smooth, so that no bicubic overshoot is clipped between the 8-bit
    // passes (the float path keeps it until the end, which differs more).
    let img = RgbImage::from_fn(50, 37, |x, y| {
        Rgb([(x * 4) as u8, (x * y / 8) as u8, (255 - y * 6) as u8])
    });
    let float: Vec<f32> = img.as_raw().iter().map(|&v| f32::from(v) / 255.0).collect();
    let a = preprocess(&ClipImage::from(&img), 24).unwrap();
    let b = preprocess(&ClipImage::from_f32(&float, 50, 37), 24).unwrap();
    let plane = 24 * 24;
    for (i, (x, y)) in a.data().iter().zip(b.data()).enumerate() {
        // Back in [0, 1] units: two 8-bit roundings, widened by the kernel's lobes.
        let diff = (x - y).abs() * CLIP_STD[i / plane];
        assert!(diff <= 1.5 / 255.0, "{i}: {diff}");
    }
}

#[test]
fn malformed_inputs_are_errors() {
    let short = vec![0.0f32; 10];
    assert!(preprocess(&ClipImage::from_f32(&short, 2, 2), 4).is_err());
    assert!(preprocess(&ClipImage::from_f32(&[], 0, 3), 4).is_err());
    let img = RgbImage::new(3, 3);
    assert!(preprocess(&ClipImage::from(&img), 0).is_err());
}
