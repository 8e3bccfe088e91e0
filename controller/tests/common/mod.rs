//! Synthetic top-down images with known answers, coloured like the real ones (dark-blue floor,
//! light sand, saturated blue tool tip), shared by the integration tests.
#![allow(dead_code)]

use image::{Rgb, RgbImage};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Floor: H ~99, S ~145, V ~52 in OpenCV HSV, as on the real images.
pub const FLOOR: [u8; 3] = [22, 43, 52];
/// Sand: low saturation, bright.
pub const SAND: [u8; 3] = [200, 190, 178];
/// Tool tip: H ~100, S 255, V ~190.
pub const TOOL: [u8; 3] = [0, 127, 190];

pub const W: u32 = 640;
pub const H: u32 = 480;

/// A 640 x 480 floor.
pub fn floor() -> RgbImage {
    RgbImage::from_pixel(W, H, Rgb(FLOOR))
}

/// Fills columns `u0..u1` and rows `v0..v1` with `colour`.
pub fn fill_rect(img: &mut RgbImage, u0: u32, v0: u32, u1: u32, v1: u32, colour: [u8; 3]) {
    for v in v0..v1.min(img.height()) {
        for u in u0..u1.min(img.width()) {
            img.put_pixel(u, v, Rgb(colour));
        }
    }
}

/// Fills the pixels within `r` of `(cu, cv)`.
pub fn fill_disk(img: &mut RgbImage, cu: f64, cv: f64, r: f64, colour: [u8; 3]) {
    for v in 0..img.height() {
        for u in 0..img.width() {
            if (f64::from(u) - cu).powi(2) + (f64::from(v) - cv).powi(2) <= r * r {
                img.put_pixel(u, v, Rgb(colour));
            }
        }
    }
}

/// The tool tip parked at home (about where it is on the real images), 50 x 40 px.
pub fn draw_tool(img: &mut RgbImage, du: u32) {
    fill_rect(img, 470 + du, 260, 520 + du, 300, TOOL);
}

/// Sand filling columns `0..edge_u` on the floor, with the tool at home.
pub fn sand_left(edge_u: u32) -> RgbImage {
    let mut img = floor();
    fill_rect(&mut img, 0, 0, edge_u, H, SAND);
    draw_tool(&mut img, 0);
    img
}

/// Adds seeded texture (uniform noise of +-`amplitude` grey levels, same on all channels) to
/// every pixel.
pub fn add_noise(img: &mut RgbImage, amplitude: i32, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for p in img.pixels_mut() {
        let n = rng.random_range(-amplitude..=amplitude);
        for c in &mut p.0 {
            *c = (i32::from(*c) + n).clamp(0, 255) as u8;
        }
    }
}

/// A seeded generator.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}
