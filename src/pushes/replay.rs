//! A real push replayed in the simulator: a bed whose edge follows the case's before-contour,
//! the shipped tool driven along the human's path, the camera image at the last pose, and the
//! sand's edge found by the controller's own vision with the tool in place.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use image::RgbImage;
use serde::{Deserialize, Serialize};

use super::cases::{IMAGE_SIZE_PX, PushCase};
use super::metric::{AHEAD_PX, FOOTPRINT_FACE_PX};
use crate::controller::Params;
use crate::controller::vision::{Roi, Vision, Workspace, boundary};
use crate::scenes::{InitialSand, MaterialSpec, RegionM, Scene, ScriptedAction, Target};
use crate::sim::camera::Camera;
use crate::sim::render::{CameraEffects, RenderConfig, Renderer};
use crate::sim::script::move_to;
use crate::sim::{SandWorld, SimConfig, ToolShape};

/// The scene a replay borrows its sandbox, camera and robot from: the paper's pushing set-up
/// (the letters' camera, calibrated on the real images).
pub const TEMPLATE_SCENE: &str = "push_c";

/// How the tool follows the human's path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
#[derive(clap::ValueEnum)]
pub enum PathMode {
    /// A straight line from `start_px` to `end_px`.
    #[default]
    Straight,
    /// Through the tip's centroid at every frame (points closer than
    /// [`WAYPOINT_SPACING_PX`] to the last one kept are skipped).
    Waypoints,
}

/// Frame centroids closer than this to the previous waypoint are skipped, px (the still
/// contour's frame-to-frame noise is 0.8 px).
pub const WAYPOINT_SPACING_PX: f64 = 6.0;

/// What a replay can be told: the sand, the bed, and how the human's tip maps to the tool.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplaySettings {
    /// The sand (grain size, friction, cohesion).
    pub material: MaterialSpec,
    /// The bed's height, metres (the letters' bed: 24 mm).
    pub bed_height_m: f64,
    /// The tool bottom's height over the floor while pushing, metres (the robot's).
    pub push_height_m: f64,
    /// The tool centre is placed this far ahead (along the push) of where the human's tip
    /// centroid is imaged, px: the human's tool is not the shipped one.
    pub face_offset_px: f64,
    /// Straight, or through the frames' waypoints.
    pub path: PathMode,
    /// The tool's speed along the path, m/s (the robot's saturated speed).
    pub speed_m_per_s: f64,
    /// How far the bed reaches beyond the case's contours and path, px (the bed is local: only
    /// the sand the push can move is simulated). 90 px: on `cases.jsonl` a narrower bed's
    /// edge lands measurably further from the real one (the sand the push compresses has too
    /// little behind it), a wider one's within the seeds' spread (README, Real pushes).
    pub bed_margin_px: f64,
    /// The fresh bed's damped consolidation, simulated seconds. 0.5 s, a third of the
    /// simulator's [`SimConfig::consolidation_s`]: a replay's bed is local (about 1,500
    /// grains), and on `cases.jsonl` the error with the longer times is within the seeds'
    /// spread while the bed is the replay's largest cost (README, Real pushes).
    pub consolidation_s: f64,
    /// Then its undamped settling, simulated seconds. 0.25 s, a quarter of the simulator's
    /// [`SimConfig::settle_time_s`], on the same measurement.
    pub settle_s: f64,
    /// Seed of the bed's packing and the camera's noise.
    pub seed: u64,
}

impl Default for ReplaySettings {
    fn default() -> Self {
        ReplaySettings {
            material: MaterialSpec::default(),
            bed_height_m: 0.024,
            push_height_m: 0.002,
            face_offset_px: 0.0,
            path: PathMode::Straight,
            speed_m_per_s: 0.05,
            bed_margin_px: 90.0,
            consolidation_s: 0.5,
            settle_s: 0.25,
            seed: 1,
        }
    }
}

/// One replayed case.
#[derive(Debug, Clone)]
pub struct Replay {
    /// The case's id.
    pub id: String,
    /// The simulated after-contour, an ordered polyline sampled every <= 5 px.
    pub after_px: Vec<[f64; 2]>,
    /// The camera image at the last pose.
    pub image: RgbImage,
    /// Grains in the bed.
    pub grains: usize,
    /// Wall-clock time of the case, seconds.
    pub seconds: f64,
    /// Of which building and settling the bed, s.
    pub bed_s: f64,
    /// Of which the push, s (the rest: the camera and the vision).
    pub push_s: f64,
}

/// The box the simulated edge is reported in: the case's before- and after-contours' box
/// grown by 20 px; without an after-contour, the before-contour's box with the push's end
/// and the tool's face ahead of it, grown by 20 px. `[u0, v0, u1, v1]`, clipped to the image.
pub fn report_box_px(case: &PushCase) -> [f64; 4] {
    let mut pts: Vec<[f64; 2]> = case.before_px.clone();
    match &case.after_px {
        Some(after) => pts.extend_from_slice(after),
        None => {
            let d = case.direction();
            let reach = AHEAD_PX + FOOTPRINT_FACE_PX;
            pts.push(case.end_px);
            pts.push([case.end_px[0] + reach * d[0], case.end_px[1] + reach * d[1]]);
        }
    }
    grown_box(&pts, 20.0)
}

/// The bed's box in pixels `[u0, v0, u1, v1]`: the before-contour's and the tool path's box
/// grown by the margin. Never the after-contour: what is scored does not shape the bed.
pub fn bed_box_px(case: &PushCase, settings: &ReplaySettings) -> [f64; 4] {
    let mut pts = case.before_px.clone();
    pts.extend_from_slice(&case.tool_path_px);
    pts.push(case.start_px);
    pts.push(case.end_px);
    grown_box(&pts, settings.bed_margin_px)
}

fn grown_box(pts: &[[f64; 2]], by: f64) -> [f64; 4] {
    let [w, h] = IMAGE_SIZE_PX.map(f64::from);
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for p in pts {
        b = [
            b[0].min(p[0]),
            b[1].min(p[1]),
            b[2].max(p[0]),
            b[3].max(p[1]),
        ];
    }
    [
        (b[0] - by).max(0.0),
        (b[1] - by).max(0.0),
        (b[2] + by).min(w - 1.0),
        (b[3] + by).min(h - 1.0),
    ]
}

/// The scene of a case: the template's sandbox, camera and robot, a contour bed from the
/// case's before-contour inside a local region, no target.
pub fn scene_for(case: &PushCase, settings: &ReplaySettings) -> Result<Scene> {
    let mut scene = Scene::builtin(TEMPLATE_SCENE).context("the replay's template scene")?;
    scene.name = format!("replay {}", case.id);
    scene.seed = settings.seed;
    scene.material = settings.material.clone();
    scene.robot.push_height_m = settings.push_height_m;
    scene.robot.speed_xy_m_per_s = settings.speed_m_per_s;
    let camera = Camera::from_spec(&scene.camera).context("the template's camera")?;
    // The push as the scene's one scripted action (start to end; what `replay` drives).
    let path = tool_path_m(case, settings, &camera, &ToolShape::default())?;
    let (a, b) = (path[0], path[path.len() - 1]);
    scene.target = Target::Scripted {
        actions: vec![ScriptedAction::Push {
            from_m: a,
            to_m: b,
            yaw_rad: push_yaw_rad(a, b),
        }],
    };
    let d = case.direction();
    // A pixel on the sand's side: the push runs into the sand.
    let (cu, cv) = mean(&case.before_px);
    let sand_px = [
        (cu + 60.0 * d[0]).clamp(0.0, f64::from(IMAGE_SIZE_PX[0] - 1)),
        (cv + 60.0 * d[1]).clamp(0.0, f64::from(IMAGE_SIZE_PX[1] - 1)),
    ];
    let b = bed_box_px(case, settings);
    let corners = [[b[0], b[1]], [b[2], b[3]]].map(|[u, v]| {
        camera
            .unproject_to_plane(u, v, 0.0)
            .unwrap_or([0.0, 0.0, 0.0])
    });
    let half = scene.sandbox.inner_size_m.map(|s| s / 2.0);
    let clip = |lo: f64, hi: f64, h: f64| [lo.min(hi).max(-h), lo.max(hi).min(h)];
    scene.initial = InitialSand::Contour {
        region: RegionM {
            x_m: clip(corners[0][0], corners[1][0], half[0]),
            y_m: clip(corners[0][1], corners[1][1], half[1]),
        },
        height_m: settings.bed_height_m,
        contour_px: case.before_px.clone(),
        sand_px,
        surface: None,
    };
    scene
        .validate(&PathBuf::from(format!("case {}", case.id)))
        .with_context(|| format!("case {}: its bed", case.id))?;
    Ok(scene)
}

/// The world yaw at which the shipped tool's 20 mm face leads a push from `a` to `b`.
fn push_yaw_rad(a: [f64; 2], b: [f64; 2]) -> f64 {
    (b[1] - a[1]).atan2(b[0] - a[0]) - std::f64::consts::PI
}

fn mean(pts: &[[f64; 2]]) -> (f64, f64) {
    let n = pts.len().max(1) as f64;
    (
        pts.iter().map(|p| p[0]).sum::<f64>() / n,
        pts.iter().map(|p| p[1]).sum::<f64>() / n,
    )
}

/// The tool's path on the floor, world metres: the human tip's centroids (start and end, or
/// every frame's) mapped through the camera onto the plane of the shipped tip's top face, each
/// moved `face_offset_px` along the push.
fn tool_path_m(
    case: &PushCase,
    settings: &ReplaySettings,
    camera: &Camera,
    shape: &ToolShape,
) -> Result<Vec<[f64; 2]>> {
    let d = case.direction();
    let top_z = settings.push_height_m + 2.0 * shape.tip_half_extents_m[2];
    let mut px: Vec<[f64; 2]> = vec![case.start_px];
    if settings.path == PathMode::Waypoints {
        for p in &case.tool_path_px {
            let last = px[px.len() - 1];
            if (p[0] - last[0]).hypot(p[1] - last[1]) >= WAYPOINT_SPACING_PX {
                px.push(*p);
            }
        }
    }
    let last = px[px.len() - 1];
    if (case.end_px[0] - last[0]).hypot(case.end_px[1] - last[1]) > 1e-9 {
        px.push(case.end_px);
    }
    px.iter()
        .map(|p| {
            let (u, v) = (
                p[0] + settings.face_offset_px * d[0],
                p[1] + settings.face_offset_px * d[1],
            );
            camera
                .unproject_to_plane(u, v, top_z)
                .map(|w| [w[0], w[1]])
                .with_context(|| format!("pixel {p:?} is not in front of the camera"))
        })
        .collect()
}

/// A replay worker's own renderer and vision (one per thread).
pub struct Replayer {
    renderer: Renderer,
    vision: Vision,
}

impl Replayer {
    /// A renderer for the template's camera and the controller's default vision.
    pub fn new() -> Result<Replayer> {
        let scene = Scene::builtin(TEMPLATE_SCENE).context("the replay's template scene")?;
        let camera = Camera::from_spec(&scene.camera).context("the template's camera")?;
        let renderer = Renderer::new(
            &camera,
            RenderConfig {
                effects: CameraEffects::realsense(scene.seed),
                ..RenderConfig::default()
            },
        )
        .context("opening the renderer")?;
        let vision = Vision::new(Params::default(), Workspace::whole_image())?;
        Ok(Replayer { renderer, vision })
    }

    /// Replays one case.
    pub fn replay(&mut self, case: &PushCase, settings: &ReplaySettings) -> Result<Replay> {
        let t0 = std::time::Instant::now();
        let scene = scene_for(case, settings)?;
        let camera = Camera::from_spec(&scene.camera)?;
        let mut world = SandWorld::with_config(&scene, settings.sim_config())
            .with_context(|| format!("case {}: building and settling the bed", case.id))?;
        let bed_s = t0.elapsed().as_secs_f64();
        let grains = world.grain_count();
        let shape = world.tool_shape().clone();
        let path = tool_path_m(case, settings, &camera, &shape)?;
        let (a, b) = (path[0], path[path.len() - 1]);
        let yaw = push_yaw_rad(a, b);
        let (vxy, vz) = (scene.robot.speed_xy_m_per_s, scene.robot.speed_z_m_per_s);
        let h = settings.push_height_m;
        let timeout_s = 30.0;
        world.place_tool([a[0], a[1], scene.robot.travel_height_m], yaw)?;
        move_to(&mut world, [a[0], a[1], h], vxy, vz, timeout_s)
            .with_context(|| format!("case {}: lowering the tool", case.id))?;
        for p in &path[1..] {
            move_to(&mut world, [p[0], p[1], h], vxy, vz, timeout_s)
                .with_context(|| format!("case {}: pushing", case.id))?;
        }
        world.stop_tool();
        let push_s = t0.elapsed().as_secs_f64() - bed_s;
        // Each case's camera noise from frame 0 and its sand drawn whole, so that a case's
        // image does not depend on which worker replayed it, or after which case.
        self.renderer.set_frame_index(0);
        self.renderer.invalidate_sand();
        let image = self
            .renderer
            .render_colour(&world.view())
            .context("rendering the last pose")?;
        let after_px = self.edge(case, &image)?;
        Ok(Replay {
            id: case.id.clone(),
            after_px,
            image,
            grains,
            seconds: t0.elapsed().as_secs_f64(),
            bed_s,
            push_s,
        })
    }

    /// The sand's edge in `image` inside the case's report box: the controller's sand mask
    /// (the tool's pixels are not sand, so the edge runs round it), its largest blob's
    /// boundary, runs in border-following order, a point every 3 boundary pixels (<= 4.3 px).
    pub fn edge(&self, case: &PushCase, image: &RgbImage) -> Result<Vec<[f64; 2]>> {
        let frame = self.vision.frame(image)?;
        let b = report_box_px(case);
        let roi = Roi::new(
            b[0].floor() as u32,
            b[1].floor() as u32,
            (b[2].ceil() - b[0].floor()) as u32 + 1,
            (b[3].ceil() - b[1].floor()) as u32 + 1,
        );
        let found = match boundary(frame.sand_mask(), roi, &Workspace::whole_image(), 1) {
            Ok(found) => found,
            // No sand or no edge in the box: the simulated edge is empty there.
            Err(_) => return Ok(Vec::new()),
        };
        let mut out = Vec::new();
        for run in found.runs_px.iter().filter(|r| r.len() >= MIN_RUN_PX) {
            for (i, p) in run.iter().enumerate() {
                if i % 3 == 0 || i + 1 == run.len() {
                    out.push([f64::from(p[0]), f64::from(p[1])]);
                }
            }
        }
        if out.len() > super::cases::MAX_POINTS {
            bail!("case {}: {} edge points", case.id, out.len());
        }
        Ok(out)
    }
}

/// Boundary runs shorter than this are specks, not the edge, px.
const MIN_RUN_PX: usize = 4;

impl ReplaySettings {
    /// Checks every number before any work (the material as the simulator will).
    pub fn validate(&self) -> Result<()> {
        crate::sim::SandMaterial::from_spec(&self.material).context("replay settings: material")?;
        let check = |name: &str, v: f64, lo: f64, hi: f64| -> Result<()> {
            if !(v.is_finite() && v >= lo && v <= hi) {
                bail!("replay settings: `{name}` = {v}: must be in [{lo}, {hi}]");
            }
            Ok(())
        };
        check("bed_height_m", self.bed_height_m, 0.006, 0.06)?;
        check("push_height_m", self.push_height_m, 0.0, 0.03)?;
        check("face_offset_px", self.face_offset_px, -100.0, 100.0)?;
        check("speed_m_per_s", self.speed_m_per_s, 0.005, 0.5)?;
        check("bed_margin_px", self.bed_margin_px, 20.0, 400.0)?;
        check("consolidation_s", self.consolidation_s, 0.0, 5.0)?;
        check("settle_s", self.settle_s, 0.0, 5.0)?;
        self.sim_config()
            .validate()
            .context("replay settings: the simulator")?;
        Ok(())
    }

    /// The simulator's configuration: its defaults with this bed's settling times.
    pub fn sim_config(&self) -> SimConfig {
        SimConfig {
            consolidation_s: self.consolidation_s,
            settle_time_s: self.settle_s,
            ..SimConfig::default()
        }
    }
}
