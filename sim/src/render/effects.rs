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
#[inline(always)]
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
/// function. The bytes are summed two lanes at a time.
#[inline(always)]
fn noise_sum(h: u32) -> i32 {
    let pairs = (h & 0x00ff_00ff) + ((h >> 8) & 0x00ff_00ff);
    ((pairs & 0xffff) + (pairs >> 16)) as i32 - 510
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
///
/// Why it is laid out this way: it runs on every frame the controller sees, and each row's
/// noise is one serial xorshift chain (three draws a pixel) whose latency, more than its
/// arithmetic, bounds the loop. The draws of [`NOISE_LANES`] rows are therefore made in
/// lockstep (the chains overlap in the pipeline) into a buffer, and the blur and rounding then
/// run over whole rows in the narrowest exact integer types, without a branch per pixel.
/// Every value is that of the per-pixel loop (the unit test
/// `the_optimised_loop_matches_the_per_pixel_one_bit_for_bit` checks it).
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
    let gains_fx = draw.gains.map(fixed);
    let k = Kernel {
        centre_fx: fixed(centre),
        edge_fx: fixed(edge),
        noise_fx: fixed(effects.noise_std_dn / IRWIN_HALL_STD),
        gains_narrow: gains_fx.iter().all(|g| (0..16 * ONE).contains(g)),
    };
    let stride = 3 * w;
    // Each channel's gain at each position of a row (the gains repeat every 3 values).
    let row_gains: Vec<i64> = (0..stride).map(|j| gains_fx[j % 3]).collect();
    // The same in 32 bits, read only where every gain fits (`Kernel::narrow`).
    let row_gains_u32: Vec<u32> = row_gains
        .iter()
        .map(|&g| u32::try_from(g).unwrap_or(0))
        .collect();
    let noisy = effects.noise_std_dn > 0.0;
    let (seed, frame) = (effects.seed, draw.frame_index);
    image
        .as_mut()
        .par_chunks_mut(stride * ROWS_PER_TASK)
        .enumerate()
        .for_each(|(t, rows)| {
            let mut noise = vec![0i32; NOISE_LANES * stride];
            for (g, group) in rows.chunks_mut(stride * NOISE_LANES).enumerate() {
                let v0 = t * ROWS_PER_TASK + g * NOISE_LANES;
                let lanes = group.len() / stride;
                if noisy {
                    fill_noise(seed, frame, v0, lanes, &mut noise);
                }
                for (l, row) in group.chunks_exact_mut(stride).enumerate() {
                    let v = v0 + l;
                    let rows = Rows {
                        mid: &src[v * stride..(v + 1) * stride],
                        up: &src[v.saturating_sub(1) * stride..][..stride],
                        down: &src[(v + 1).min(h - 1) * stride..][..stride],
                        noise: &noise[l * stride..(l + 1) * stride],
                        gains: &row_gains,
                        gains_u32: &row_gains_u32,
                    };
                    k.row(&rows, row);
                }
            }
        });
}

/// Rows whose noise streams are drawn in lockstep (one vector lane each).
const NOISE_LANES: usize = 8;
const _: () = assert!(
    ROWS_PER_TASK.is_multiple_of(NOISE_LANES),
    "a task's rows split into whole groups of noise rows"
);

/// Fills `noise` (row-major, [`NOISE_LANES`] rows of one row's values each) with the
/// [`noise_sum`] draws of rows `v0..v0 + lanes`, each from its own stream, in the order the
/// values lie in the row.
fn fill_noise(seed: u64, frame: u64, v0: usize, lanes: usize, noise: &mut [i32]) {
    // Rows past the image's end draw from a placeholder stream that nothing reads.
    let mut streams = [1u64; NOISE_LANES];
    for (l, s) in streams.iter_mut().enumerate().take(lanes) {
        *s = row_stream(seed, frame, v0 + l);
    }
    draw_lanes(&mut streams, noise);
}

/// Values drawn per lane before they are copied out to their rows.
const NOISE_BLOCK: usize = 64;

/// The loop of [`fill_noise`]: every stream advances once per value, all lanes together.
/// Compiled also for AVX-512 (whose 64-bit multiply serves xorshift64*) and AVX2, chosen at
/// run time; the draws land in a small lane-interleaved block (whole-vector stores) that is
/// then copied out row by row.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512dq+avx512vl", "x86_64+avx2"))]
fn draw_lanes(streams: &mut [u64; NOISE_LANES], noise: &mut [i32]) {
    let stride = noise.len() / NOISE_LANES;
    let mut block = [[0i32; NOISE_LANES]; NOISE_BLOCK];
    let mut j0 = 0;
    while j0 < stride {
        let n = NOISE_BLOCK.min(stride - j0);
        for values in block.iter_mut().take(n) {
            for (value, s) in values.iter_mut().zip(streams.iter_mut()) {
                *value = noise_sum(xorshift64star(s));
            }
        }
        for (l, row) in noise.chunks_exact_mut(stride).enumerate() {
            for (out, values) in row[j0..j0 + n].iter_mut().zip(&block) {
                *out = values[l];
            }
        }
        j0 += n;
    }
}

/// A value in the effects' fixed point.
fn fixed(x: f32) -> i64 {
    (f64::from(x) * ONE as f64).round() as i64
}

/// The blur weights and noise scale in fixed point.
struct Kernel {
    centre_fx: i64,
    edge_fx: i64,
    /// Per unit of [`noise_sum`]: `noise_std_dn / 147.8` (its std).
    noise_fx: i64,
    /// Whether every gain lies in [0, 16) (a condition of [`NarrowKernel`]).
    gains_narrow: bool,
}

/// What one output row reads: the unblurred row, the rows above and below (replicated at the
/// border), its noise draws and its per-value gains.
struct Rows<'a> {
    mid: &'a [u8],
    up: &'a [u8],
    down: &'a [u8],
    noise: &'a [i32],
    gains: &'a [i64],
    /// The gains as `u32` (valid where [`Kernel::narrow`] is `Some`).
    gains_u32: &'a [u32],
}

/// [`Kernel`] in the narrowest types that give the same values: blur weights in [0, 1] (a
/// blurred value is then below 1276 * 2^16 < 2^27, a `u32`), gains in [0, 16) (the gained
/// value is then below 2^31) and a noise term below 2^24 in magnitude (an `i32`).
struct NarrowKernel {
    centre_fx: u32,
    edge_fx: u32,
    noise_fx: i32,
}

impl NarrowKernel {
    /// [`Kernel::value`] in 32-bit integers. The gain product `blurred * gain >> 16` (up to
    /// 2^47 before the shift) is split into 16-bit halves, `blurred = bh 2^16 + bl` and
    /// `gain = gh 2^16 + gl`: the terms `blurred gh 2^16` and `bh gl 2^16` shift out exactly,
    /// and `bl gl < 2^32`, so the floor is the same and no 64-bit product is needed (none
    /// exists in the vector units this loop is compiled for).
    #[inline(always)]
    fn value(&self, centre: u32, neighbours: u32, gain: u32, noise: i32) -> u8 {
        let blurred = self.centre_fx * centre + self.edge_fx * neighbours;
        let (bh, bl) = (blurred >> FRAC_BITS, blurred & 0xffff);
        let (gh, gl) = (gain >> FRAC_BITS, gain & 0xffff);
        let gained = (blurred * gh + bh * gl + ((bl * gl) >> FRAC_BITS)) as i32;
        let x = gained + self.noise_fx * noise;
        ((x + HALF as i32) >> FRAC_BITS).clamp(0, 255) as u8
    }
}

/// [`NarrowKernel::value`] over the inner values of row `r` (all but the first and last
/// pixel's, which replicate the border) into `out`, the whole output row. Compiled also for
/// AVX-512 and AVX2 and chosen at run time: the loop has no branch and no 64-bit product, so
/// it vectorises 16 or 8 values wide.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512bw+avx512vl", "x86_64+avx2"))]
fn narrow_values(k: &NarrowKernel, r: &Rows<'_>, out: &mut [u8]) {
    let stride = out.len();
    let inner = 3..stride - 3;
    let out = &mut out[inner.clone()];
    let n = out.len();
    // Equal lengths up front: the loop then has no bounds check to stop vectorisation.
    let (c, l, rt) = (&r.mid[inner.clone()], &r.mid[..n], &r.mid[6..6 + n]);
    let (up, down) = (&r.up[inner.clone()], &r.down[inner.clone()]);
    let (gains, noise) = (&r.gains_u32[inner.clone()], &r.noise[inner]);
    for j in 0..n {
        let neighbours = u32::from(l[j]) + u32::from(rt[j]) + u32::from(up[j]) + u32::from(down[j]);
        out[j] = k.value(u32::from(c[j]), neighbours, gains[j], noise[j]);
    }
}

impl Kernel {
    /// The kernel in 32-bit arithmetic, when that gives the same values ([`NarrowKernel`]).
    fn narrow(&self) -> Option<NarrowKernel> {
        if !self.gains_narrow {
            return None;
        }
        let weight = |w: i64| u32::try_from(w).ok().filter(|&w| i64::from(w) <= ONE);
        Some(NarrowKernel {
            centre_fx: weight(self.centre_fx)?,
            edge_fx: weight(self.edge_fx)?,
            // |noise_sum| <= 510 < 2^9.
            noise_fx: i32::try_from(self.noise_fx)
                .ok()
                .filter(|n| n.unsigned_abs() < 1 << 15)?,
        })
    }

    /// One value: blurred (fixed point, 16 fractional bits: exact integer arithmetic), gained,
    /// noised, rounded to 8 bits.
    #[inline(always)]
    fn value(&self, centre: u8, neighbours: i64, gain: i64, noise: i32) -> u8 {
        let blurred = self.centre_fx * i64::from(centre) + self.edge_fx * neighbours;
        let x = ((blurred * gain) >> FRAC_BITS) + self.noise_fx * i64::from(noise);
        ((x + HALF) >> FRAC_BITS).clamp(0, 255) as u8
    }

    /// The value at `j` with the border replicated (the row's first and last pixels).
    fn value_at(&self, r: &Rows<'_>, j: usize) -> u8 {
        let stride = r.mid.len();
        let left = if j >= 3 { j - 3 } else { j };
        let right = if j + 3 < stride { j + 3 } else { j };
        let neighbours = i64::from(r.mid[left])
            + i64::from(r.mid[right])
            + i64::from(r.up[j])
            + i64::from(r.down[j]);
        self.value(r.mid[j], neighbours, r.gains[j], r.noise[j])
    }

    fn row(&self, r: &Rows<'_>, out: &mut [u8]) {
        let stride = out.len();
        if stride < 9 {
            for (j, o) in out.iter_mut().enumerate() {
                *o = self.value_at(r, j);
            }
            return;
        }
        // The first and last pixel replicate the border; every other value reads its left
        // and right neighbours 3 values away.
        for j in (0..3).chain(stride - 3..stride) {
            out[j] = self.value_at(r, j);
        }
        let inner = 3..stride - 3;
        if let Some(k) = self.narrow() {
            // The same values in narrower arithmetic (see `NarrowKernel`), vectorised.
            narrow_values(&k, r, out);
            return;
        }
        let it = out[inner.clone()]
            .iter_mut()
            .zip(&r.mid[inner.clone()])
            .zip(r.mid[..stride - 6].iter().zip(&r.mid[6..]))
            .zip(r.up[inner.clone()].iter().zip(&r.down[inner.clone()]))
            .zip(r.gains[inner.clone()].iter().zip(&r.noise[inner]));
        for ((((o, &c), (&left, &right)), (&up, &down)), (&gain, &noise)) in it {
            let neighbours = i64::from(left) + i64::from(right) + i64::from(up) + i64::from(down);
            *o = self.value(c, neighbours, gain, noise);
        }
    }
}

/// Rows per parallel task (small enough to balance two cores, large enough to amortise).
const ROWS_PER_TASK: usize = 16;

#[cfg(test)]
mod tests {
    use super::*;

    /// A hash whose [`noise_sum`] is 0 (its four bytes sum to 510).
    const NOISE_FREE_HASH: u32 = 0x7f7f_8080;

    /// The per-pixel loop the optimised [`apply`] must reproduce bit for bit.
    fn reference_apply(effects: &CameraEffects, draw: &FrameDraw, image: &mut RgbImage) {
        if !effects.any() {
            return;
        }
        let (w, h) = (image.width() as usize, image.height() as usize);
        let src = image.as_raw().clone();
        let [centre, edge] = effects.blur_weights();
        let (centre_fx, edge_fx) = (fixed(centre), fixed(edge));
        let gains_fx = draw.gains.map(fixed);
        let noise_dn = effects.noise_std_dn;
        let noise_fx = fixed(noise_dn / IRWIN_HALL_STD);
        let stride = 3 * w;
        for (v, row) in image.as_mut().chunks_exact_mut(stride).enumerate() {
            let mid = &src[v * stride..(v + 1) * stride];
            let up = &src[v.saturating_sub(1) * stride..][..stride];
            let down = &src[(v + 1).min(h - 1) * stride..][..stride];
            let mut stream = row_stream(effects.seed, draw.frame_index, v);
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
                    let blurred = centre_fx * i64::from(mid[j]) + edge_fx * neighbours;
                    let x = ((blurred * gains_fx[c]) >> FRAC_BITS)
                        + noise_fx * i64::from(noise_sum(hash[c]));
                    px[c] = ((x + HALF) >> FRAC_BITS).clamp(0, 255) as u8;
                }
            }
        }
    }

    #[test]
    fn the_optimised_loop_matches_the_per_pixel_one_bit_for_bit() {
        // Odd sizes (a partial group of noise rows, a partial task, 1- and 2-pixel rows),
        // gains above and below 1, with and without noise and blur.
        let sizes = [(640, 480), (37, 21), (1, 5), (2, 1), (3, 19), (5, 4)];
        let mut scratch = Vec::new();
        for (n, &(w, h)) in sizes.iter().enumerate() {
            let img = RgbImage::from_fn(w, h, |u, v| {
                let x = u.wrapping_mul(2_654_435_761) ^ v.wrapping_mul(40_503);
                image::Rgb([x as u8, (x >> 8) as u8, (x >> 16) as u8])
            });
            for effects in [
                CameraEffects::realsense(n as u64 + 1),
                CameraEffects {
                    noise_std_dn: 0.0,
                    ..CameraEffects::realsense(3)
                },
                CameraEffects {
                    blur_sigma_px: 0.0,
                    noise_std_dn: 9.0,
                    exposure_jitter: 0.2,
                    ..CameraEffects::realsense(4)
                },
                // Gains of several units (the 32-bit kernel's split product with a high
                // half), and past 16 in some frames (the 64-bit kernel).
                CameraEffects {
                    exposure_jitter: 1.5,
                    ..CameraEffects::realsense(5)
                },
                CameraEffects {
                    exposure_jitter: 5.0,
                    ..CameraEffects::realsense(6)
                },
            ] {
                for frame in [0, 7, 1_000_003] {
                    let draw = frame_draw(&effects, frame);
                    let (mut fast, mut slow) = (img.clone(), img.clone());
                    apply(&effects, &draw, &mut fast, &mut scratch);
                    reference_apply(&effects, &draw, &mut slow);
                    assert!(fast == slow, "{w} x {h}, frame {frame}, {effects:?}");
                }
            }
        }
    }

    #[test]
    fn noise_has_unit_variance_and_zero_mean_per_std() {
        let n = 200_000u32;
        let (mut s, mut s2) = (0.0f64, 0.0f64);
        let mut stream = row_stream(7, 3, 0);
        for _ in 0..n {
            let x = f64::from(noise_sum(xorshift64star(&mut stream))) / f64::from(IRWIN_HALL_STD);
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
