//! The paper's letters as built-in scenes (`push_c`, `push_e`, `push_sigma`): the desired image
//! of each, made by scripted overlapping pushes on a flat bed with a straight contour (no sand
//! added or removed), matches the real letter's contour within a mean |du| of 15 px, both its
//! images meet the camera's look contract (`tests/look_realism.rs`), and the real C profile
//! below is what `ref_C.png` shows.

mod common;

use common::or_skip;
use sandservo::controller::metrics::sand_profile_px;
use sandservo::realism::{self, LookContract};
use sandservo::scenes::{Scene, real_data};
use sandservo::sim::render::{CameraEffects, RenderConfig};
use sandservo::sim::{SimConfig, scenario};

/// The real letters' profiles (`scenes/letters/real_profiles.toml`: u of the sand's rightmost
/// column at each row).
#[derive(Debug, serde::Deserialize)]
struct RealProfiles {
    rows_px: Vec<u32>,
    push_c: Vec<u32>,
    push_e: Vec<u32>,
    push_sigma: Vec<u32>,
}

fn real_profiles() -> RealProfiles {
    let p: RealProfiles = toml::from_str(include_str!("../scenes/letters/real_profiles.toml"))
        .expect("real_profiles.toml parses");
    for l in [&p.push_c, &p.push_e, &p.push_sigma] {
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
    let du = mean_abs_du(&p, &real.push_c);
    eprintln!("{test}: {p:?}, mean |du| {du:.2} px");
    assert!(du < 1.0, "{test}: ref_C.png's profile is {p:?}");
}

/// Builds the letter `name` (the scene's seed, or `seed`: the packing and the camera noise;
/// the real camera) and checks that its desired image's contour matches `real` within
/// [`MAX_MEAN_DU_PX`], and that its initial and desired images meet the camera's look
/// contract (the letters are the full-size scenes: their pushed contours must be as smooth
/// as the real pushed ones).
fn check_letter(
    test: &str,
    name: &str,
    seed: Option<u64>,
    real: impl Fn(&RealProfiles) -> &Vec<u32>,
) {
    let profiles = real_profiles();
    let real = real(&profiles);
    let mut scene = Scene::builtin(name).expect("letter scene");
    scene.seed = seed.unwrap_or(scene.seed);
    let render = RenderConfig {
        effects: CameraEffects::realsense(scene.seed),
        ..RenderConfig::default()
    };
    let Some(mut prepared) = or_skip(
        name,
        scenario::prepare(&scene, SimConfig::default(), render),
    ) else {
        return;
    };
    let profile = sand_profile_px(&prepared.desired, &profiles.rows_px).expect("profile");
    let du = mean_abs_du(&profile, real);
    let shown: Vec<u32> = profile.iter().map(|p| p.unwrap_or(0)).collect();
    eprintln!("{test}: {name}: desired {shown:?}, real {real:?}, mean |du| {du:.1} px");
    assert!(
        du <= MAX_MEAN_DU_PX,
        "{test}: {name}: mean |du| {du:.1} px > {MAX_MEAN_DU_PX} px"
    );
    let initial = prepared
        .renderer
        .render_colour(&prepared.world.view())
        .expect("renders");
    let contract = LookContract::default();
    for (what, img) in [("initial", &initial), ("desired", &prepared.desired)] {
        let s = realism::look(what, img).expect("statistics");
        eprintln!("{test}: {name} {what}: {s:?}");
        let v = contract.violations(&s);
        assert!(v.is_empty(), "{test}: {name} {what}: {v:?}");
    }
}

#[test]
fn the_c_matches_the_real_c_and_looks_real() {
    check_letter(
        "the_c_matches_the_real_c_and_looks_real",
        "push_c",
        None,
        |p| &p.push_c,
    );
}

#[test]
fn the_c_is_as_smooth_on_the_packing_that_roughened_its_former_lanes() {
    // Seed 3: the C made of horizontal lanes measured roughness 1.161 there (a staircase of
    // lane ends whose shade fell out of the sand mask in patches); pushed along the letter's
    // normal it measures 1.05-1.07.
    check_letter(
        "the_c_is_as_smooth_on_the_packing_that_roughened_its_former_lanes",
        "push_c",
        Some(3),
        |p| &p.push_c,
    );
}

#[test]
fn the_e_matches_the_real_e_and_looks_real() {
    check_letter(
        "the_e_matches_the_real_e_and_looks_real",
        "push_e",
        None,
        |p| &p.push_e,
    );
}

#[test]
fn the_sigma_matches_the_real_sigma_and_looks_real() {
    check_letter(
        "the_sigma_matches_the_real_sigma_and_looks_real",
        "push_sigma",
        None,
        |p| &p.push_sigma,
    );
}
