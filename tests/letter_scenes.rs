//! The paper's letters as scenes (`scenes/letters/`, candidates not yet built in): the desired
//! image of each, made by scripted overlapping pushes on a flat bed with a straight contour
//! (no sand added or removed), matches the real letter's contour within a mean |du| of 15 px,
//! and the real C profile below is what `ref_C.png` shows.

use sandservo::controller::metrics::sand_profile_px;
use sandservo::scenes::{Scene, real_data};
use sandservo::sim::render::{CameraEffects, ENV_REQUIRE_ADAPTER, RenderConfig};
use sandservo::sim::{SimConfig, scenario};

/// Rows of the profiles: v = 0, 20, ..., 460.
fn rows() -> Vec<u32> {
    (0..24).map(|k| 20 * k).collect()
}

/// The real letters' profiles (u of the sand's rightmost column at each row): the C measured
/// on `ref_C.png`, the E and the Σ on real images of the paper's setup not shipped here
/// (issue 11).
const REAL_C: [u32; 24] = [
    392, 391, 377, 369, 340, 337, 317, 306, 288, 277, 270, 273, 273, 274, 278, 291, 303, 313, 321,
    326, 337, 372, 370, 396,
];
const REAL_E: [u32; 24] = [
    419, 418, 416, 415, 406, 261, 249, 248, 253, 262, 408, 408, 407, 406, 405, 279, 259, 258, 255,
    273, 415, 414, 417, 417,
];
const REAL_SIGMA: [u32; 24] = [
    384, 370, 349, 317, 283, 245, 239, 272, 299, 325, 350, 374, 388, 393, 389, 370, 345, 319, 294,
    273, 262, 300, 337, 357,
];

/// Target for the mean |du| between the desired and the real profile, px.
const MAX_MEAN_DU_PX: f64 = 15.0;

fn mean_abs_du(profile: &[Option<u32>], real: &[u32]) -> f64 {
    let d: Vec<f64> = profile
        .iter()
        .zip(real)
        .map(|(p, r)| (f64::from(p.unwrap_or(0)) - f64::from(*r)).abs())
        .collect();
    d.iter().sum::<f64>() / d.len() as f64
}

#[test]
fn the_real_c_profile_is_what_ref_c_shows() {
    let test = "the_real_c_profile_is_what_ref_c_shows";
    let Some(dir) = real_data::dir_or_skip(test) else {
        return;
    };
    let img = image::open(dir.join("images/ref_C.png"))
        .expect("ref_C.png")
        .to_rgb8();
    let p = sand_profile_px(&img, &rows()).expect("profile");
    let du = mean_abs_du(&p, &REAL_C);
    eprintln!("{test}: {p:?}, mean |du| {du:.2} px");
    assert!(du < 1.0, "{test}: ref_C.png's profile is {p:?}");
}

#[test]
fn letter_scenes_match_the_real_letters() {
    let test = "letter_scenes_match_the_real_letters";
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/letters");
    for (name, real) in [
        ("push_c_letter", &REAL_C),
        ("push_e_letter", &REAL_E),
        ("push_sigma_letter", &REAL_SIGMA),
    ] {
        let path = dir.join(format!("{name}.toml"));
        let scene = Scene::load(&path.to_string_lossy()).expect("letter scene");
        let render = RenderConfig {
            effects: CameraEffects::realsense(scene.seed),
            ..RenderConfig::default()
        };
        let prepared = match scenario::prepare(&scene, SimConfig::default(), render) {
            Ok(p) => p,
            Err(e) => {
                let required = std::env::var(ENV_REQUIRE_ADAPTER).is_ok_and(|v| v == "1");
                if format!("{e}").contains("no wgpu adapter") && !required {
                    eprintln!("{test}: skipped: {e}");
                    return;
                }
                panic!("{test}: {name}: {e}");
            }
        };
        let profile = sand_profile_px(&prepared.desired, &rows()).expect("profile");
        let du = mean_abs_du(&profile, real);
        let shown: Vec<u32> = profile.iter().map(|p| p.unwrap_or(0)).collect();
        eprintln!("{test}: {name}: desired {shown:?}, real {real:?}, mean |du| {du:.1} px");
        assert!(
            du <= MAX_MEAN_DU_PX,
            "{test}: {name}: mean |du| {du:.1} px > {MAX_MEAN_DU_PX} px"
        );
    }
}
