//! Synthetic worlds for the servo and loop tests on `FakePlant`: a dark-blue floor with light
//! sand on the left (colours of the real images), a desired image with a bay pushed into the
//! sand, and the tool parked at a home pixel on the floor.
#![allow(dead_code)]

use image::{Rgb, RgbImage};
use sandservo_controller::Params;
use sandservo_controller::plant::fake::{FakePlant, FakePlantConfig, TOOL_RGB};
use sandservo_controller::policy::Orientation;
use sandservo_controller::shaping::{RunConfig, TerminationConfig};
use sandservo_scenes::{ActionKind, PushStrategy, Selection, TerminationRule};

/// Floor: H ~99, S ~145, V ~52 (OpenCV HSV), as on the real images.
pub const FLOOR: [u8; 3] = [22, 43, 52];
/// Sand: low saturation, bright.
pub const SAND: [u8; 3] = [200, 190, 178];
/// Home pixel `H`, on the floor far from the sand.
pub const HOME_PX: [f64; 2] = [560.0, 300.0];
/// Sand fills columns `0..SAND_EDGE_U`.
pub const SAND_EDGE_U: u32 = 300;

pub fn fill_rect(img: &mut RgbImage, u0: u32, v0: u32, u1: u32, v1: u32, rgb: [u8; 3]) {
    for v in v0..v1.min(img.height()) {
        for u in u0..u1.min(img.width()) {
            img.put_pixel(u, v, Rgb(rgb));
        }
    }
}

/// Floor with sand in columns `0..edge_u`, no tool.
pub fn sand_left(edge_u: u32) -> RgbImage {
    let mut img = RgbImage::from_pixel(640, 480, Rgb(FLOOR));
    fill_rect(&mut img, 0, 0, edge_u, 480, SAND);
    img
}

/// Draws the tool's 40 x 40 blob centred on `px`, as `FakePlant` does.
pub fn draw_tool(img: &mut RgbImage, px: [f64; 2]) {
    let u0 = (px[0] - 20.0).ceil() as u32;
    let v0 = (px[1] - 20.0).ceil() as u32;
    fill_rect(img, u0, v0, u0 + 40, v0 + 40, TOOL_RGB);
}

/// The desired image: the straight sand edge with a bay `depth_px` deep over rows
/// `v0..v1`, and the tool at `H`.
pub fn desired_bay(depth_px: u32, v0: u32, v1: u32) -> RgbImage {
    let mut img = sand_left(SAND_EDGE_U);
    fill_rect(&mut img, SAND_EDGE_U - depth_px, v0, SAND_EDGE_U, v1, FLOOR);
    draw_tool(&mut img, HOME_PX);
    img
}

/// A fake plant over `background` with the tool at `H` (7 cm up), erasing sand below 1 cm.
pub fn bulldozer(background: RgbImage) -> FakePlant {
    let mut c = FakePlantConfig::new(background, HOME_PX);
    c.erase_below_m = Some(0.01);
    FakePlant::new(c)
}

/// A fake plant over `background` with the tool at `H`, the world unchanged by the tool.
pub fn still_world(background: RgbImage) -> FakePlant {
    FakePlant::new(FakePlantConfig::new(background, HOME_PX))
}

/// Parameters with `H` at [`HOME_PX`] and the paper's mounting.
pub fn params() -> Params {
    let mut p = Params::default();
    p.servo.home_px = HOME_PX;
    p
}

/// A run configuration without a scene.
pub fn config(
    strategy: PushStrategy,
    schedule: Vec<ActionKind>,
    rule: TerminationRule,
    max_iterations: u32,
    seed: u64,
) -> RunConfig {
    RunConfig {
        scene: "synthetic_bay".into(),
        seed,
        strategy,
        select: Selection::Schedule,
        schedule,
        alpha: 1.0,
        orientation: Orientation::None,
        termination: TerminationConfig {
            rule,
            relaxed_max_increase: 0.005,
            target_error: 0.0,
            max_iterations,
            keep_going: false,
        },
        push_model_sha256: None,
    }
}

/// A fresh, empty temporary folder for one test.
pub fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("sandservo_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}
