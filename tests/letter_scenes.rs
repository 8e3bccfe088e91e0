//! The paper's letters as scenes (`scenes/letters/`, candidates not yet built in): the desired
//! image of each, made by scripted overlapping pushes on a flat bed with a straight contour
//! (no sand added or removed), matches the real letter's contour within a mean |du| of 15 px,
//! the real C profile below is what `ref_C.png` shows, and the letters calibrated on the
//! candidate material (`scenes/letters/candidate/`) are the same scenes with other pushes.

use sandservo::controller::metrics::sand_profile_px;
use sandservo::scenes::{Scene, real_data};
use sandservo::sim::render::{CameraEffects, ENV_REQUIRE_ADAPTER, RenderConfig};
use sandservo::sim::{SimConfig, scenario};

/// The real letters' profiles (`scenes/letters/real_profiles.toml`: u of the sand's rightmost
/// column at each row).
#[derive(Debug, serde::Deserialize)]
struct RealProfiles {
    rows_px: Vec<u32>,
    push_c_letter: Vec<u32>,
    push_e_letter: Vec<u32>,
    push_sigma_letter: Vec<u32>,
}

fn real_profiles() -> RealProfiles {
    let p: RealProfiles = toml::from_str(include_str!("../scenes/letters/real_profiles.toml"))
        .expect("real_profiles.toml parses");
    for l in [&p.push_c_letter, &p.push_e_letter, &p.push_sigma_letter] {
        assert_eq!(l.len(), p.rows_px.len(), "one u per row");
    }
    p
}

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
    let real = real_profiles();
    let p = sand_profile_px(&img, &real.rows_px).expect("profile");
    let du = mean_abs_du(&p, &real.push_c_letter);
    eprintln!("{test}: {p:?}, mean |du| {du:.2} px");
    assert!(du < 1.0, "{test}: ref_C.png's profile is {p:?}");
}

#[test]
fn letter_scenes_match_the_real_letters() {
    let test = "letter_scenes_match_the_real_letters";
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/letters");
    let profiles = real_profiles();
    for (name, real) in [
        ("push_c_letter", &profiles.push_c_letter),
        ("push_e_letter", &profiles.push_e_letter),
        ("push_sigma_letter", &profiles.push_sigma_letter),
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
        let profile = sand_profile_px(&prepared.desired, &profiles.rows_px).expect("profile");
        let du = mean_abs_du(&profile, real);
        let shown: Vec<u32> = profile.iter().map(|p| p.unwrap_or(0)).collect();
        eprintln!("{test}: {name}: desired {shown:?}, real {real:?}, mean |du| {du:.1} px");
        assert!(
            du <= MAX_MEAN_DU_PX,
            "{test}: {name}: mean |du| {du:.1} px > {MAX_MEAN_DU_PX} px"
        );
    }
}

#[test]
fn the_candidate_materials_letters_load_and_share_the_letters_set_up() {
    // `scenes/letters/candidate/` holds the letters calibrated on the candidate material
    // (README "The simulator in numbers"): valid scenes whose sand, box, camera, workspace,
    // material and protocol are the calibrated letters' own, only the pushes differing.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/letters");
    for name in ["push_c_letter", "push_e_letter", "push_sigma_letter"] {
        let load = |path: std::path::PathBuf| {
            Scene::load(&path.to_string_lossy()).unwrap_or_else(|e| panic!("{name}: {e}"))
        };
        let letter = load(dir.join(format!("{name}.toml")));
        let candidate = load(dir.join(format!("candidate/{name}.toml")));
        assert_eq!(candidate.name, format!("{name}_candidate"));
        assert_ne!(
            candidate.target, letter.target,
            "{name}: recalibrated pushes"
        );
        let set_up = |s: &Scene| {
            (
                s.seed,
                s.sandbox.clone(),
                s.camera.clone(),
                s.material.clone(),
                s.initial.clone(),
                s.robot.clone(),
                s.workspace_px.clone(),
                s.protocol.clone(),
            )
        };
        assert_eq!(set_up(&candidate), set_up(&letter), "{name}: same set-up");
    }
}
