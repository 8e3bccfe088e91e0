//! Shared by the render tests: OpenCV-compatible HSV in plain Rust, the colour masks a
//! real-image test uses, and summary statistics.

#![allow(dead_code)] // each test binary uses its own subset

use image::RgbImage;

/// OpenCV's 8-bit HSV: `H` in `0..180` (degrees / 2), `S` and `V` in `0..=255`.
pub fn hsv(rgb: [u8; 3]) -> [u8; 3] {
    // Which channel is the maximum is decided on the integers, as OpenCV does.
    let [r, g, b] = rgb;
    let v = r.max(g).max(b);
    let min = r.min(g).min(b);
    let delta = f64::from(v - min);
    let s = if v > 0 {
        255.0 * delta / f64::from(v)
    } else {
        0.0
    };
    let (rf, gf, bf) = (f64::from(r), f64::from(g), f64::from(b));
    let h_deg = if v == min {
        0.0
    } else if v == r {
        60.0 * (gf - bf) / delta
    } else if v == g {
        120.0 + 60.0 * (bf - rf) / delta
    } else {
        240.0 + 60.0 * (rf - gf) / delta
    };
    let h_deg = if h_deg < 0.0 { h_deg + 360.0 } else { h_deg };
    [
        ((h_deg / 2.0).round() as u32 % 180) as u8,
        s.round() as u8,
        v,
    ]
}

/// Which class a pixel belongs to, by the thresholds a real-image test uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Class {
    /// Pale, unsaturated, bright: kinetic sand.
    Sand,
    /// Dark, clearly blue: the sandbox floor.
    Floor,
    /// Bright, saturated blue: the tool tip.
    Tip,
    /// Anything else (handle, shadows, walls, table).
    Other,
}

/// Sand: `S <= 70` and `V >= 100`.
pub const SAND_MAX_S: u8 = 70;
/// Sand: `V >= 100`.
pub const SAND_MIN_V: u8 = 100;

/// The class of one HSV pixel.
pub fn classify(hsv: [u8; 3]) -> Class {
    let [h, s, v] = hsv;
    if s <= SAND_MAX_S && v >= SAND_MIN_V {
        Class::Sand
    } else if (88..=115).contains(&h) && s >= 150 && v >= 120 {
        Class::Tip
    } else if (88..=115).contains(&h) && s >= 70 && (15..120).contains(&v) {
        Class::Floor
    } else {
        Class::Other
    }
}

/// Median of a sample (the lower middle for even lengths); `NaN` when empty.
pub fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    values[(values.len() - 1) / 2]
}

/// Standard deviation of a sample; `NaN` when empty.
pub fn std_dev(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt()
}

/// HSV statistics of the pixels of one class.
#[derive(Debug, Clone, Copy)]
pub struct ClassStats {
    /// How many pixels.
    pub count: usize,
    /// Fraction of the image.
    pub fraction: f64,
    /// Median H, S, V.
    pub median_hsv: [f64; 3],
    /// Standard deviation of V.
    pub v_std: f64,
    /// Centroid `(u, v)` of the class's pixels.
    pub centroid_px: [f64; 2],
}

/// Statistics of every pixel of `class` in `img` (optionally only where `keep(u, v)`).
pub fn class_stats(img: &RgbImage, class: Class, keep: impl Fn(u32, u32) -> bool) -> ClassStats {
    let (mut h, mut s, mut v) = (Vec::new(), Vec::new(), Vec::new());
    let (mut su, mut sv) = (0.0, 0.0);
    for (x, y, p) in img.enumerate_pixels() {
        if !keep(x, y) {
            continue;
        }
        let c = hsv(p.0);
        if classify(c) == class {
            h.push(f64::from(c[0]));
            s.push(f64::from(c[1]));
            v.push(f64::from(c[2]));
            su += f64::from(x);
            sv += f64::from(y);
        }
    }
    let n = v.len();
    let v_std = std_dev(&v);
    ClassStats {
        count: n,
        fraction: n as f64 / f64::from(img.width() * img.height()),
        median_hsv: [median(&mut h), median(&mut s), median(&mut v)],
        v_std,
        centroid_px: [su / n as f64, sv / n as f64],
    }
}

/// The calibration ranges of issue 4 (OpenCV HSV), which both real and rendered images meet.
pub fn check_ranges(name: &str, sand: &ClassStats, floor: &ClassStats, tip: Option<&ClassStats>) {
    let mut failures = Vec::new();
    let mut want = |ok: bool, what: String| {
        if !ok {
            failures.push(what);
        }
    };
    want(
        sand.median_hsv[1] <= 30.0,
        format!("sand S median {} > 30", sand.median_hsv[1]),
    );
    want(
        (150.0..=200.0).contains(&sand.median_hsv[2]),
        format!("sand V median {} outside 150..=200", sand.median_hsv[2]),
    );
    want(
        (8.0..=25.0).contains(&sand.v_std),
        format!("sand V std {:.1} outside 8..=25", sand.v_std),
    );
    want(
        (95.0..=105.0).contains(&floor.median_hsv[0]),
        format!("floor H median {} outside 95..=105", floor.median_hsv[0]),
    );
    want(
        (110.0..=180.0).contains(&floor.median_hsv[1]),
        format!("floor S median {} outside 110..=180", floor.median_hsv[1]),
    );
    want(
        (35.0..=70.0).contains(&floor.median_hsv[2]),
        format!("floor V median {} outside 35..=70", floor.median_hsv[2]),
    );
    if let Some(tip) = tip {
        want(
            (95.0..=110.0).contains(&tip.median_hsv[0]),
            format!("tip H median {} outside 95..=110", tip.median_hsv[0]),
        );
        want(
            tip.median_hsv[1] >= 200.0,
            format!("tip S median {} < 200", tip.median_hsv[1]),
        );
        want(
            tip.median_hsv[2] >= 150.0,
            format!("tip V median {} < 150", tip.median_hsv[2]),
        );
    }
    assert!(failures.is_empty(), "{name}: {}", failures.join("; "));
}

/// One line describing an image's class statistics.
pub fn describe(name: &str, sand: &ClassStats, floor: &ClassStats, tip: &ClassStats) -> String {
    format!(
        "{name}: sand {:.3} HSV {:?} Vstd {:.1} | floor {:.3} HSV {:?} | tip {} px HSV {:?} at ({:.1}, {:.1})",
        sand.fraction,
        sand.median_hsv,
        sand.v_std,
        floor.fraction,
        floor.median_hsv,
        tip.count,
        tip.median_hsv,
        tip.centroid_px[0],
        tip.centroid_px[1]
    )
}

/// The saturated-blue blob of the tool tip, all faces (lit or not): `H` in `90..=115`,
/// `S >= 220` (the floor's S is at most 180), `V >= 40`. Returns (pixel count, centroid).
pub fn blue_blob(img: &RgbImage) -> (usize, [f64; 2], Vec<bool>) {
    let mut mask = vec![false; (img.width() * img.height()) as usize];
    let (mut n, mut su, mut sv) = (0usize, 0.0, 0.0);
    for (x, y, p) in img.enumerate_pixels() {
        let [h, s, v] = hsv(p.0);
        if (90..=115).contains(&h) && s >= 220 && v >= 40 {
            mask[(y * img.width() + x) as usize] = true;
            n += 1;
            su += f64::from(x);
            sv += f64::from(y);
        }
    }
    (n, [su / n as f64, sv / n as f64], mask)
}

/// Builds the camera of `spec`, or panics naming the field.
pub fn camera(spec: &sandservo_scenes::CameraSpec) -> sandservo_sim::camera::Camera {
    sandservo_sim::camera::Camera::from_spec(spec).unwrap_or_else(|e| panic!("{e}"))
}

/// The default camera at 160 x 120 px (principal point at the centre): small scenes for the
/// golden and determinism tests.
pub fn small_camera() -> sandservo_sim::camera::Camera {
    camera(&sandservo_scenes::CameraSpec {
        width_px: 160,
        height_px: 120,
        cx_px: 80.0,
        cy_px: 60.0,
        ..sandservo_scenes::CameraSpec::default()
    })
}

/// A bed like the real images' (sand on the left ~60 % of the image, the dark floor and the
/// tool at home on the right): 2.5 mm grains over a 14 mm base, a mound, a groove and a
/// wavy, sloped edge.
pub fn realistic_bed(seed: u64) -> sandservo_sim::render::fixtures::GrainSet {
    use sandservo_sim::render::fixtures::GrainSet;
    GrainSet::new(0.0025).hex_fill([-0.21, 0.06], [-0.16, 0.16], 0.3, seed, |x, y| {
        let edge = 0.035 + 0.012 * (y * 25.0).sin();
        let falloff = ((edge - x) / 0.02).clamp(0.0, 1.0);
        let d2 = (x + 0.12).powi(2) + (y - 0.06).powi(2);
        let mound = 0.02 * (-d2 / (2.0 * 0.03f32.powi(2))).exp();
        let groove = 0.008 * (-((x + 0.05) / 0.01).powi(2)).exp() * f32::from(y < 0.08);
        (0.014 + mound - groove) * falloff
    })
}

/// Whether two depth images hold bit-identical values.
pub fn same_depth(
    a: &sandservo_sim::render::DepthImage,
    b: &sandservo_sim::render::DepthImage,
) -> bool {
    a.dimensions() == b.dimensions()
        && a.as_raw()
            .iter()
            .zip(b.as_raw())
            .all(|(x, y)| x.to_bits() == y.to_bits())
}
