//! Speed of the controller's vision (issue 5), on one core (OpenCV limited to the calling
//! thread): one iteration's work on a 640 x 480 image pair, the real `ref.png` -> `ref_C.png`
//! when the real data is there, else a drawn pair of the same size.
//! - `vision/iteration`: everything computed from `I_k` once `I*`'s frame is known: segmentation,
//!   tool detection, `Ĩ_k`, ROI, clipped ROI, both contours, matching and near contour, tap
//!   target and the MI error. Target: <= 10 ms.
//! - `vision/frame`: segmentation, tool detection and `Ĩ` of one image.
//! - `vision/image_error`: `e_k` alone (joint histogram of the grey images, 256 bins).
//!
//! Run: `cargo bench --bench vision`.

use criterion::{Criterion, criterion_group, criterion_main};
use image::{Rgb, RgbImage};
use sandservo::controller::vision::Vision;
use sandservo::controller::{Params, seeded_rng};
use std::hint::black_box;

fn real_pair() -> Option<(RgbImage, RgbImage)> {
    let dir = sandservo::scenes::real_data::dir()?.join("images");
    let current = image::open(dir.join("ref.png")).ok()?.to_rgb8();
    let desired = image::open(dir.join("ref_C.png")).ok()?.to_rgb8();
    Some((current, desired))
}

/// Sand on the left with a straight edge, the tool at home; the desired image has a notch.
fn synthetic_pair() -> (RgbImage, RgbImage) {
    let (floor, sand, tool) = (Rgb([22, 43, 52]), Rgb([200, 190, 178]), Rgb([0, 127, 190]));
    let draw = |notch: bool| {
        RgbImage::from_fn(640, 480, |u, v| {
            let texture = ((u * 7 + v * 13) % 17) as u8;
            if (470..520).contains(&u) && (260..300).contains(&v) {
                tool
            } else if u < 330 && !(notch && u >= 260 && (150..300).contains(&v)) {
                Rgb(sand.0.map(|c| c - texture))
            } else {
                floor
            }
        })
    };
    (draw(false), draw(true))
}

fn bench_vision(c: &mut Criterion) {
    sandservo::controller::set_opencv_threads(1).expect("OpenCV threads");
    let (current, desired, which) = match real_pair() {
        Some((a, b)) => (a, b, "real ref.png -> ref_C.png"),
        None => {
            let (a, b) = synthetic_pair();
            (a, b, "synthetic pair (real data not found)")
        }
    };
    eprintln!(
        "vision bench on the {which} ({} x {})",
        current.width(),
        current.height()
    );
    let vision = Vision::new(Params::default(), Default::default()).expect("defaults");
    let goal = vision.frame(&desired).expect("desired frame");

    let mut g = c.benchmark_group("vision");
    g.bench_function("iteration", |b| {
        let mut rng = seeded_rng(0);
        b.iter(|| {
            let now = vision.frame(black_box(&current)).expect("frame");
            let push = vision.push_features(&now, &goal, &mut rng);
            let tap = vision.tap_target(&now, &goal, &mut rng).expect("tap");
            let e = vision.image_error(&now, &goal).expect("error");
            black_box((now.tool().centroid_px(), push.ok(), tap, e))
        })
    });
    g.bench_function("frame", |b| {
        b.iter(|| vision.frame(black_box(&current)).expect("frame"))
    });
    let now = vision.frame(&current).expect("frame");
    g.bench_function("image_error", |b| {
        b.iter(|| vision.image_error(black_box(&now), &goal).expect("error"))
    });
    g.finish();
}

criterion_group!(benches, bench_vision);
criterion_main!(benches);
