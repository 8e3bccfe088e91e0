//! The mutual-information image error is 0 for identical images under every normalisation,
//! grows as noise or a pushed region grows, barely moves under a global brightness change (the
//! robustness to light for which the paper chose MI), and is never NaN, even on constant images.

// `e(I, I) = 0` exactly, and exact 0 / 1 on constant images, are the contract here.
#![allow(clippy::float_cmp)]

mod common;

use common::*;
use image::{GrayImage, Luma, RgbImage};
use sandservo_controller::metrics::{image_error, image_error_rgb, mutual_information};
use sandservo_controller::params::{ErrorParams, Normalization};
use sandservo_scenes::real_data;

const ALL: [Normalization; 4] = [
    Normalization::Desired,
    Normalization::Arithmetic,
    Normalization::Geometric,
    Normalization::Joint,
];

fn params(normalization: Normalization) -> ErrorParams {
    ErrorParams {
        normalization,
        ..ErrorParams::default()
    }
}

/// A real image if the data is there, else a textured synthetic bed with its tool.
fn base_image() -> RgbImage {
    real_image("ref.png").unwrap_or_else(|| {
        let mut img = sand_left(330);
        add_noise(&mut img, 20, 3);
        img
    })
}

/// Another shape: a real image of a different desired shape, or a synthetic bed.
fn other_shape() -> RgbImage {
    real_image("refD2.png").unwrap_or_else(|| {
        let mut img = sand_left(200);
        add_noise(&mut img, 20, 4);
        img
    })
}

fn real_image(name: &str) -> Option<RgbImage> {
    let p = real_data::dir()?.join("images").join(name);
    image::open(p).ok().map(|i| i.to_rgb8())
}

fn grey(img: &RgbImage) -> GrayImage {
    image::DynamicImage::ImageRgb8(img.clone()).to_luma8()
}

#[test]
fn identical_images_have_zero_error_for_every_normalisation() {
    let img = base_image();
    let constant = RgbImage::from_pixel(64, 48, image::Rgb([90, 90, 90]));
    for n in ALL {
        for bins in [256, 64, 2] {
            let p = ErrorParams {
                bins,
                normalization: n,
            };
            assert_eq!(
                image_error_rgb(&img, &img, &p).expect("same size"),
                0.0,
                "{n:?}"
            );
            assert_eq!(
                image_error_rgb(&constant, &constant, &p).expect("same size"),
                0.0,
                "{n:?} on a constant image"
            );
        }
    }
    // MI(I*, I*) = H(I*): the normalisation is what makes it 1.
    let g = grey(&img);
    let mi = mutual_information(&g, &g, 256).expect("same size");
    assert!(mi.mi_nats > 1.0);
    assert_eq!(mi.mi_nats, mi.desired_entropy_nats);
}

#[test]
fn error_grows_with_noise() {
    let base = base_image();
    for n in ALL {
        let mut last = 0.0;
        for (k, amplitude) in [2, 5, 10, 20, 40, 80].into_iter().enumerate() {
            let mut noisy = base.clone();
            add_noise(&mut noisy, amplitude, 100 + k as u64);
            let e = image_error_rgb(&noisy, &base, &params(n)).expect("same size");
            assert!(
                e > last,
                "{n:?}: e = {e} at noise {amplitude}, not above {last}"
            );
            assert!(e <= 1.0);
            last = e;
        }
    }
}

/// `base` with the block `u0..u1 x v0..v1` turned into floor, as if the sand had been pushed away.
fn pushed(base: &RgbImage, u0: u32, v0: u32, u1: u32, v1: u32) -> RgbImage {
    let mut img = base.clone();
    fill_rect(&mut img, u0, v0, u1, v1, FLOOR);
    let mut rng = rng(11);
    for v in v0..v1 {
        for u in u0..u1 {
            let p = img.get_pixel_mut(u, v);
            let n: i32 = rand::Rng::random_range(&mut rng, -4..=4);
            for c in &mut p.0 {
                *c = (i32::from(*c) + n).clamp(0, 255) as u8;
            }
        }
    }
    img
}

#[test]
fn error_grows_as_a_pushed_region_grows() {
    let base = base_image();
    for n in ALL {
        let mut last = 0.0;
        for depth in [10, 20, 40, 80, 160] {
            // A notch pushed into the sand from its contour (around u = 330 on ref.png).
            let img = pushed(&base, 330 - depth, 300, 340, 420);
            let e = image_error_rgb(&img, &base, &params(n)).expect("same size");
            assert!(
                e > last,
                "{n:?}: e = {e} at depth {depth}, not above {last}"
            );
            last = e;
        }
    }
}

#[test]
fn global_brightness_change_barely_moves_the_error() {
    let base = base_image();
    let relight = |gain: f64, offset: f64| {
        let mut img = base.clone();
        for p in img.pixels_mut() {
            for c in &mut p.0 {
                *c = (f64::from(*c) * gain + offset).round().clamp(0.0, 255.0) as u8;
            }
        }
        img
    };
    let other = other_shape();
    for n in ALL {
        let e_shape = image_error_rgb(&other, &base, &params(n)).expect("same size");
        for (gain, offset, offset_only) in [
            (1.0, 15.0, true),
            (1.0, -15.0, true),
            (1.15, 0.0, false),
            (0.9, 10.0, false),
        ] {
            let e = image_error_rgb(&relight(gain, offset), &base, &params(n)).expect("same");
            eprintln!("{n:?}: x{gain} {offset:+}: e = {e:.4} (another shape: {e_shape:.4})");
            // Offsets only clip a few pixels; gains also requantise the sand's texture, which
            // costs MI some information (~0.1 on the real images with 256 bins, against ~0.7
            // between two real shapes).
            let bound = if offset_only { 0.05 } else { 0.3 * e_shape };
            assert!(
                e < bound,
                "{n:?}: brightness x{gain} {offset:+} moves e to {e} (another shape: {e_shape})"
            );
        }
    }
    // An injective relighting (offset without clipping, or a gain >= 1) keeps MI exactly.
    let g = grey(&base);
    let max = g.pixels().map(|p| p.0[0]).max().unwrap_or(0);
    let shifted = GrayImage::from_fn(g.width(), g.height(), |u, v| {
        Luma([g.get_pixel(u, v).0[0] + (255 - max).min(20)])
    });
    for n in ALL {
        assert!(image_error(&shifted, &g, &params(n)).expect("same size") < 1e-12);
    }
}

#[test]
fn constant_images_never_give_nan() {
    let flat = GrayImage::from_pixel(40, 30, Luma([128]));
    let other_flat = GrayImage::from_pixel(40, 30, Luma([7]));
    let textured = GrayImage::from_fn(40, 30, |u, v| Luma([((u * 7 + v * 13) % 256) as u8]));
    for n in ALL {
        let p = params(n);
        let e_ff = image_error(&flat, &other_flat, &p).expect("same size");
        let e_ft = image_error(&flat, &textured, &p).expect("same size");
        let e_tf = image_error(&textured, &flat, &p).expect("same size");
        for e in [e_ff, e_ft, e_tf] {
            assert!(e.is_finite() && (0.0..=1.0).contains(&e), "{n:?}: {e}");
        }
        // Two constant images predict each other exactly.
        assert_eq!(e_ff, 0.0);
        // A constant image says nothing about a textured one.
        assert_eq!(e_ft, 1.0);
        assert_eq!(e_tf, 1.0);
    }
}
