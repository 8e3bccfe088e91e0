//! How close the simulated camera is to the real one: the look of rendered and real images
//! ([`look_statistics`]), and the image error `e_k` on the scale of the real pairs.
//!
//! `e_k` should respond to the shape of the sand, not to which grains moved or to how one
//! packing differs from another. [`ErrorScale`] measures that on a scene: the error between
//! two frames of the same state (sensor noise only: the floor under `e_k`), between the
//! initial and the desired state (what the loop has to close), and between the desired
//! state built from two seeds (the same shape, another packing: how much of `e_k` is
//! packing texture rather than shape), and between the desired state and the same script
//! replayed on the same packing with every action shifted by less than a pixel (the same
//! shape, other grain motions: the lowest error a loop that shapes perfectly could reach).
//! The real pairs in `shared/real/images` give the scale these must live on.

use std::path::Path;

use anyhow::{Context, Result, bail};
use image::RgbImage;
use sandservo_controller::metrics::{LookStatistics, image_error_rgb, look_statistics};
use sandservo_controller::params::ErrorParams;
use sandservo_scenes::{Scene, ScriptedAction, Target};
use sandservo_sim::SimConfig;
use sandservo_sim::render::{CameraEffects, RenderConfig};
use sandservo_sim::scenario::{self, TRUTH_MIN_HEIGHT_M};

/// Rendered images of one scene, as the camera sees them (tool at home, real sensor).
#[derive(Debug, Clone)]
pub struct SceneRenders {
    /// Scene name.
    pub scene: String,
    /// The seed of the first rendering (sand packing and camera noise).
    pub seed: u64,
    /// The settled initial state, first frame.
    pub initial: RgbImage,
    /// The same state, the next frame (other sensor noise).
    pub initial_again: RgbImage,
    /// The desired state `I*`.
    pub desired: RgbImage,
    /// The desired state built from the other seed (another packing of the same shape).
    pub desired_other_seed: RgbImage,
    /// The other seed.
    pub other_seed: u64,
    /// The desired state made again on the same packing by the script shifted by
    /// [`REPLAY_SHIFT_M`], photographed with the other seed's sensor noise (`None` when the
    /// target is an image, not a script).
    pub desired_replayed: Option<RgbImage>,
    /// Ground-truth sand-mask IoU between the desired state and its replay.
    pub desired_replayed_iou: Option<f64>,
}

/// How far the replay shifts every scripted action along `+y`, metres: half a pixel at the sand
/// top on the full-size scenes (0.61 mm/px), far below anything the camera or the controller
/// can place, so the replay makes the same shape by other grain motions.
pub const REPLAY_SHIFT_M: f64 = 0.0003;

/// `scene` with every scripted action of its target moved by `dy_m` along `y`.
fn shifted(scene: &Scene, dy_m: f64) -> Option<Scene> {
    let Target::Scripted { actions } = &scene.target else {
        return None;
    };
    let actions = actions
        .iter()
        .map(|a| match *a {
            ScriptedAction::Push {
                from_m,
                to_m,
                yaw_rad,
            } => ScriptedAction::Push {
                from_m: [from_m[0], from_m[1] + dy_m],
                to_m: [to_m[0], to_m[1] + dy_m],
                yaw_rad,
            },
            ScriptedAction::Tap { at_m, bottom_z_m } => ScriptedAction::Tap {
                at_m: [at_m[0], at_m[1] + dy_m],
                bottom_z_m,
            },
        })
        .collect();
    let mut out = scene.clone();
    out.target = Target::Scripted { actions };
    Some(out)
}

/// The image errors of [`SceneRenders`] (`e = 1 - NMI`, the controller's default error).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ErrorScale {
    /// The same state in two frames: sensor noise only.
    pub noise_only: f64,
    /// The initial against the desired state (same seed).
    pub initial_vs_desired: f64,
    /// The desired state from two seeds.
    pub desired_two_seeds: f64,
    /// The desired state against its replay ([`SceneRenders::desired_replayed`]).
    pub desired_replayed: Option<f64>,
}

/// Renders `scene` with the real camera: its initial state twice and its desired state, with
/// the sand built from `seed`, the desired state again from `other_seed`, and (scripted
/// targets) the desired state replayed on the `seed` packing with the script shifted by
/// [`REPLAY_SHIFT_M`].
pub fn render_scene(scene: &Scene, seed: u64, other_seed: u64) -> Result<SceneRenders> {
    // The three builds are independent (each a settled bed and a scripted `I*`, ~1 min on a
    // full-size letter): one thread each.
    let replay_scene = shifted(scene, REPLAY_SHIFT_M);
    let (first, second, replay) = std::thread::scope(|s| {
        let second = s.spawn(|| prepare_scene(scene, other_seed));
        // Its own sensor noise: with the same draw as `I*` the two images would share their
        // noise and look nearer than any two photographs can be.
        let replay = s.spawn(|| {
            replay_scene
                .as_ref()
                .map(|r| prepare_scene_with_noise(r, seed, other_seed))
                .transpose()
        });
        let first = prepare_scene(scene, seed);
        let join = |what: &str| anyhow::anyhow!("the {what} build panicked");
        (
            first,
            second.join().map_err(|_| join("second seed's")),
            replay.join().map_err(|_| join("replay's")),
        )
    });
    let (mut first, second, replay) = (first?, second??, replay??);
    let view = first.world.view();
    let initial = first.renderer.render_colour(&view)?;
    let initial_again = first.renderer.render_colour(&view)?;
    let desired = first.desired.clone();
    drop(view);
    let (desired_replayed, desired_replayed_iou) = match replay {
        Some(replay) => {
            let iou = match (&first.desired_heightmap, &replay.desired_heightmap) {
                (Some(a), Some(b)) => a.occupancy_iou(b, TRUTH_MIN_HEIGHT_M),
                _ => None,
            };
            (Some(replay.desired), iou)
        }
        None => (None, None),
    };
    Ok(SceneRenders {
        scene: scene.name.clone(),
        seed,
        initial,
        initial_again,
        desired,
        desired_other_seed: second.desired,
        other_seed,
        desired_replayed,
        desired_replayed_iou,
    })
}

/// `scene` prepared from `seed` (packing and camera noise) with the real camera.
fn prepare_scene(scene: &Scene, seed: u64) -> Result<scenario::Scenario> {
    prepare_scene_with_noise(scene, seed, seed)
}

/// `scene` prepared with the sand packed from `seed` and the camera noise drawn from
/// `noise_seed`.
fn prepare_scene_with_noise(
    scene: &Scene,
    seed: u64,
    noise_seed: u64,
) -> Result<scenario::Scenario> {
    let mut scene = scene.clone();
    scene.seed = seed;
    let render = RenderConfig {
        effects: CameraEffects::realsense(noise_seed),
        ..RenderConfig::default()
    };
    scenario::prepare(&scene, SimConfig::default(), render)
        .with_context(|| format!("preparing scene `{}` with seed {seed}", scene.name))
}

impl SceneRenders {
    /// The image errors between its renders.
    pub fn error_scale(&self) -> Result<ErrorScale> {
        let p = ErrorParams::default();
        Ok(ErrorScale {
            noise_only: image_error_rgb(&self.initial_again, &self.initial, &p)?,
            initial_vs_desired: image_error_rgb(&self.initial, &self.desired, &p)?,
            desired_two_seeds: image_error_rgb(&self.desired_other_seed, &self.desired, &p)?,
            desired_replayed: self
                .desired_replayed
                .as_ref()
                .map(|r| image_error_rgb(r, &self.desired, &p))
                .transpose()?,
        })
    }
}

/// One real image of `shared/real/images`, by file name.
#[derive(Debug, Clone)]
pub struct RealImage {
    /// File name (`ref.png`, ...).
    pub name: String,
    /// The image.
    pub rgb: RgbImage,
}

/// The real images (`*.png`) of `dir/images`, sorted by name.
pub fn real_images(dir: &Path) -> Result<Vec<RealImage>> {
    let images = dir.join("images");
    let mut names: Vec<String> = std::fs::read_dir(&images)
        .with_context(|| format!("reading {}", images.display()))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png"))
        .collect();
    names.sort();
    if names.is_empty() {
        bail!("no PNG image in {}", images.display());
    }
    names
        .into_iter()
        .map(|name| {
            let path = images.join(&name);
            let rgb = image::open(&path)
                .with_context(|| format!("reading {}", path.display()))?
                .to_rgb8();
            Ok(RealImage { name, rgb })
        })
        .collect()
}

/// The image error between every pair of real images (`a` as current, `b` as desired, names
/// in order), sorted by names.
pub fn real_pair_errors(real: &[RealImage]) -> Result<Vec<(String, String, f64)>> {
    let p = ErrorParams::default();
    let mut out = Vec::new();
    for (i, a) in real.iter().enumerate() {
        for b in &real[i + 1..] {
            if a.rgb.dimensions() != b.rgb.dimensions() {
                continue;
            }
            out.push((
                a.name.clone(),
                b.name.clone(),
                image_error_rgb(&a.rgb, &b.rgb, &p)?,
            ));
        }
    }
    Ok(out)
}

/// The real images' range of each statistic the rendered ones are held to (issue 10's
/// contract: measured on the five real images of `shared/real/images`, with a little slack
/// on the high-pass std). Settled and pushed sand only: the tapped `ref_tap2.png`'s contour
/// (1.34) is not held to the roughness bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LookContract {
    /// Lowest autocorrelation of V at lag 8 px.
    pub min_autocorrelation_lag8: f64,
    /// Lowest autocorrelation of V at lag 16 px.
    pub min_autocorrelation_lag16: f64,
    /// High-pass std range, DN.
    pub highpass_std_dn: [f64; 2],
    /// V std range, DN.
    pub v_std_dn: [f64; 2],
    /// Highest contour roughness.
    pub max_contour_roughness: f64,
    /// Floor noise range, DN.
    pub floor_noise_dn: [f64; 2],
}

impl Default for LookContract {
    fn default() -> Self {
        LookContract {
            min_autocorrelation_lag8: 0.44,
            min_autocorrelation_lag16: 0.31,
            highpass_std_dn: [5.0, 7.8],
            v_std_dn: [12.0, 17.0],
            max_contour_roughness: 1.12,
            floor_noise_dn: [0.5, 1.2],
        }
    }
}

impl LookContract {
    /// The statistics of `s` outside the contract, as sentences (empty: it holds).
    pub fn violations(&self, s: &LookStatistics) -> Vec<String> {
        let mut out = Vec::new();
        let mut check = |ok: bool, what: String| {
            if !ok {
                out.push(what);
            }
        };
        let within = |x: f64, r: [f64; 2]| x >= r[0] && x <= r[1];
        check(
            s.autocorrelation[2] >= self.min_autocorrelation_lag8,
            format!(
                "lag-8 autocorrelation {:.3} < {}",
                s.autocorrelation[2], self.min_autocorrelation_lag8
            ),
        );
        check(
            s.autocorrelation[3] >= self.min_autocorrelation_lag16,
            format!(
                "lag-16 autocorrelation {:.3} < {}",
                s.autocorrelation[3], self.min_autocorrelation_lag16
            ),
        );
        check(
            within(s.highpass_std_dn, self.highpass_std_dn),
            format!(
                "high-pass std {:.2} DN outside {:?}",
                s.highpass_std_dn, self.highpass_std_dn
            ),
        );
        check(
            within(s.v_std_dn, self.v_std_dn),
            format!("V std {:.2} DN outside {:?}", s.v_std_dn, self.v_std_dn),
        );
        check(
            s.contour_roughness <= self.max_contour_roughness,
            format!(
                "contour roughness {:.3} > {}",
                s.contour_roughness, self.max_contour_roughness
            ),
        );
        check(
            within(s.floor_noise_dn, self.floor_noise_dn),
            format!(
                "floor noise {:.2} DN outside {:?}",
                s.floor_noise_dn, self.floor_noise_dn
            ),
        );
        out
    }
}

/// The look statistics of `img`, named.
pub fn look(name: &str, img: &RgbImage) -> Result<LookStatistics> {
    look_statistics(img).with_context(|| format!("look statistics of {name}"))
}

/// `left` and `right` side by side with a 4 px grey gap (same height required).
pub fn side_by_side(left: &RgbImage, right: &RgbImage) -> Result<RgbImage> {
    if left.height() != right.height() {
        bail!(
            "side by side needs equal heights, got {} and {} px",
            left.height(),
            right.height()
        );
    }
    let gap = 4;
    let mut out = RgbImage::from_pixel(
        left.width() + gap + right.width(),
        left.height(),
        image::Rgb([128, 128, 128]),
    );
    image::imageops::replace(&mut out, left, 0, 0);
    image::imageops::replace(&mut out, right, i64::from(left.width() + gap), 0);
    Ok(out)
}

/// One step of [`replay_path`]: the state after the first `actions` scripted actions.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ReplayStep {
    /// Scripted actions applied so far (0: the initial state).
    pub actions: usize,
    /// `e` of the state's image against `I*`.
    pub error: f64,
    /// Ground-truth sand-mask IoU with the desired state.
    pub iou: f64,
    /// Ground-truth heightmap RMS error to the desired state, mm.
    pub height_rms_mm: f64,
    /// The same at the shape scale (both box-averaged over
    /// [`TRUTH_SHAPE_WINDOW_M`](scenario::TRUTH_SHAPE_WINDOW_M)), mm.
    pub shape_rms_mm: f64,
}

/// The path of an ideal shaper: the scene's own script, shifted by [`REPLAY_SHIFT_M`], replayed
/// action by action on the `seed` packing, photographed (real camera, tool at home) and
/// compared with `I*` (and the desired heights) after each action. It gives `e` as a function of how near the shape is
/// when the sand is moved the way `I*`'s sand was; a loop's `(IoU_k, e_k)` can be read
/// against it. Errors for an image target.
pub fn replay_path(scene: &Scene, seed: u64) -> Result<Vec<ReplayStep>> {
    let Some(replay) = shifted(scene, REPLAY_SHIFT_M) else {
        bail!(
            "scene `{}`: the target is an image, not a script to replay",
            scene.name
        );
    };
    let Target::Scripted { actions } = &replay.target else {
        bail!("scene `{}`: no script", scene.name);
    };
    let mut prepared = prepare_scene(scene, seed)?;
    let desired_truth = prepared
        .desired_heightmap
        .clone()
        .context("a scripted target has a ground-truth desired state")?;
    let desired_shape = desired_truth.box_mean(scenario::TRUTH_SHAPE_WINDOW_M);
    let params = sandservo_sim::script::ScriptParams::from_robot(&scene.robot);
    let home = sandservo_sim::world::home_position_m(scene)?;
    let p = ErrorParams::default();
    let mut steps = Vec::with_capacity(actions.len() + 1);
    for k in 0..=actions.len() {
        if k > 0 {
            sandservo_sim::script::run_action(&mut prepared.world, &actions[k - 1], &params)
                .with_context(|| format!("scripted action {k}"))?;
        }
        prepared.world.place_tool(home, 0.0)?;
        let img = prepared.renderer.render_colour(&prepared.world.view())?;
        let heights = prepared.world.heightmap(scenario::TRUTH_CELL_M);
        steps.push(ReplayStep {
            actions: k,
            error: image_error_rgb(&img, &prepared.desired, &p)?,
            iou: heights
                .occupancy_iou(&desired_truth, TRUTH_MIN_HEIGHT_M)
                .unwrap_or(0.0),
            height_rms_mm: heights
                .rms_difference_m(&desired_truth)
                .map_or(f64::NAN, |m| m * 1e3),
            shape_rms_mm: heights
                .box_mean(scenario::TRUTH_SHAPE_WINDOW_M)
                .rms_difference_m(&desired_shape)
                .map_or(f64::NAN, |m| m * 1e3),
        });
    }
    Ok(steps)
}
