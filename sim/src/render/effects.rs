//! The camera's own effects on the 8-bit frame, on the CPU: per-frame exposure and
//! white-balance gains, the optics' blur and sensor noise, all drawn from `(seed, frame)`.
//!
//! Why the CPU: on lavapipe one more full-screen GPU pass costs more than this loop whatever
//! it computes, and on the CPU the noise is bit-identical on every adapter.

use super::config::CameraEffects;
use image::RgbImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// The per-frame draw of the effects that do not vary over the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FrameDraw {
    /// Exposure times white-balance gain per channel.
    pub gains: [f32; 3],
    /// Frame index (the noise's draw).
    pub frame_index: u64,
}

/// Draws frame `frame_index`'s gains from `(effects.seed, frame_index)`.
pub(crate) fn frame_draw(effects: &CameraEffects, frame_index: u64) -> FrameDraw {
    let mut gains = [1.0f32; 3];
    if effects.exposure_jitter > 0.0 || effects.white_balance_jitter > 0.0 {
        let mut rng = ChaCha8Rng::seed_from_u64(
            effects.seed ^ frame_index.wrapping_mul(0x9e37_79b9_7f4a_7c15),
        );
        let mut normal = || {
            // Sum of 4 uniforms: a bounded, close-to-normal draw with unit variance.
            let s: f32 = (0..4).map(|_| rng.random::<f32>()).sum();
            (s - 2.0) * 3f32.sqrt()
        };
        let exposure = 1.0 + effects.exposure_jitter * normal();
        for c in &mut gains {
            *c = (exposure * (1.0 + effects.white_balance_jitter * normal())).max(0.0);
        }
    }
    FrameDraw { gains, frame_index }
}

/// SplitMix64's finaliser: a well-mixed 64-bit hash (seeds each row's noise stream).
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// One step of xorshift64* (Vigna 2016): the next state and 32 good bits. Each row of a
/// frame draws its noise from its own stream, seeded by `(seed, frame, row)`: one shift-xor
/// and one multiply per channel instead of a hash per pixel.
fn xorshift64star(state: &mut u64) -> u32 {
    let mut x = *state;
    x ^= x >> 12;
    x ^= x << 25;
    x ^= x >> 27;
    *state = x;
    (x.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 32) as u32
}

/// The noise stream of row `v` of frame `frame` (never the all-zero state).
fn row_stream(seed: u64, frame: u64, v: usize) -> u64 {
    splitmix64(seed ^ splitmix64(frame ^ splitmix64(v as u64))) | 1
}

/// A zero-mean, close-to-Gaussian draw from one 32-bit hash: the sum of its four bytes less
/// their mean (Irwin-Hall, n = 4: mean 510, std [`IRWIN_HALL_STD`]); no transcendental
/// function.
fn noise_sum(h: u32) -> i64 {
    i64::from((h & 255) + ((h >> 8) & 255) + ((h >> 16) & 255) + (h >> 24)) - 510
}

/// Std of [`noise_sum`]: `sqrt(4 (256^2 - 1) / 12)`.
const IRWIN_HALL_STD: f32 = 147.80;
/// Fractional bits of the fixed-point arithmetic.
const FRAC_BITS: u32 = 16;
const ONE: i64 = 1 << FRAC_BITS;
const HALF: i64 = 1 << (FRAC_BITS - 1);

/// Applies `effects` to `image` in place: gains, then the blur (the pixel and its 4
/// neighbours, the border replicated), then the noise, then rounding to 8 bits. `scratch`
/// keeps the unblurred frame between calls.
pub(crate) fn apply(
    effects: &CameraEffects,
    draw: &FrameDraw,
    image: &mut RgbImage,
    scratch: &mut Vec<u8>,
) {
    if !effects.any() {
        return;
    }
    let (w, h) = (image.width() as usize, image.height() as usize);
    if w == 0 || h == 0 {
        return;
    }
    scratch.clear();
    scratch.extend_from_slice(image.as_raw());
    let src: &[u8] = scratch;
    let [centre, edge] = effects.blur_weights();
    let fixed = |x: f32| (f64::from(x) * ONE as f64).round() as i64;
    let (centre_fx, edge_fx) = (fixed(centre), fixed(edge));
    let gains_fx = draw.gains.map(fixed);
    let noise_dn = effects.noise_std_dn;
    // Per unit of `noise_sum`: `noise_dn / 147.8` (its std), in fixed point.
    let noise_fx = fixed(noise_dn / IRWIN_HALL_STD);
    let (seed, frame) = (effects.seed, draw.frame_index);
    let stride = 3 * w;
    image
        .as_mut()
        .par_chunks_mut(stride * ROWS_PER_TASK)
        .enumerate()
        .for_each(|(t, rows)| {
            for (k, row) in rows.chunks_exact_mut(stride).enumerate() {
                let v = t * ROWS_PER_TASK + k;
                let mid = &src[v * stride..(v + 1) * stride];
                let up = &src[v.saturating_sub(1) * stride..][..stride];
                let down = &src[(v + 1).min(h - 1) * stride..][..stride];
                let mut stream = row_stream(seed, frame, v);
                for (u, px) in row.chunks_exact_mut(3).enumerate() {
                    let i = 3 * u;
                    let left = if u > 0 { i - 3 } else { i };
                    let right = if u + 1 < w { i + 3 } else { i };
                    let hash = if noise_dn > 0.0 {
                        [0; 3].map(|_| xorshift64star(&mut stream))
                    } else {
                        [NOISE_FREE_HASH; 3]
                    };
                    for c in 0..3 {
                        let j = i + c;
                        let neighbours = i64::from(mid[left + c])
                            + i64::from(mid[right + c])
                            + i64::from(up[j])
                            + i64::from(down[j]);
                        // Fixed point, 16 fractional bits: exact integer arithmetic.
                        let blurred = centre_fx * i64::from(mid[j]) + edge_fx * neighbours;
                        let x =
                            ((blurred * gains_fx[c]) >> FRAC_BITS) + noise_fx * noise_sum(hash[c]);
                        px[c] = ((x + HALF) >> FRAC_BITS).clamp(0, 255) as u8;
                    }
                }
            }
        });
}

/// A hash whose [`noise_sum`] is 0 (its four bytes sum to 510).
const NOISE_FREE_HASH: u32 = 0x7f7f_8080;

/// Rows per parallel task (small enough to balance two cores, large enough to amortise).
const ROWS_PER_TASK: usize = 16;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_has_unit_variance_and_zero_mean_per_std() {
        let n = 200_000u32;
        let (mut s, mut s2) = (0.0f64, 0.0f64);
        let mut stream = row_stream(7, 3, 0);
        for _ in 0..n {
            let x = noise_sum(xorshift64star(&mut stream)) as f64 / f64::from(IRWIN_HALL_STD);
            s += x;
            s2 += x * x;
        }
        let mean = s / f64::from(n);
        let var = s2 / f64::from(n) - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
        // Neighbouring rows and frames draw other streams.
        assert_ne!(row_stream(7, 3, 1), row_stream(7, 3, 2));
        assert_ne!(row_stream(7, 3, 1), row_stream(7, 4, 1));
    }

    #[test]
    fn no_effect_leaves_the_frame_alone_and_a_flat_frame_stays_flat_without_noise() {
        let mut img =
            RgbImage::from_fn(8, 6, |u, v| image::Rgb([(u * 30) as u8, (v * 40) as u8, 9]));
        let before = img.clone();
        let mut scratch = Vec::new();
        let none = CameraEffects::none();
        apply(&none, &frame_draw(&none, 3), &mut img, &mut scratch);
        assert_eq!(img, before);
        let blur = CameraEffects {
            noise_std_dn: 0.0,
            ..CameraEffects::realsense(1)
        };
        let mut flat = RgbImage::from_pixel(8, 6, image::Rgb([100, 50, 25]));
        apply(&blur, &frame_draw(&blur, 3), &mut flat, &mut scratch);
        assert!(flat.pixels().all(|p| p.0 == [100, 50, 25]));
    }
}
