//! Experiments as data.
//!
//! A [`Scene`] is everything an experiment needs that is not code: the sandbox, the camera
//! pose and intrinsics, the sand material, the initial sand, the desired shape (a scripted
//! sequence of actions applied to the same initial state, or an image file), the robot's
//! workspace polygon in pixels, the home pixel, and the protocol (action schedule, strategy,
//! termination, iteration budget).
//!
//! Scenes are TOML files. The built-in ones are embedded with `include_str!` so the binary works
//! from any directory; [`builtin`] lists them and [`Scene::from_path`] loads a user file. Every
//! number is validated at this boundary, and an error names the file and the field.
//!
//! World frame: metres, `z` up, the sandbox floor's top face at `z = 0` and centred on the
//! origin. Image frame: pixels, `u` to the right, `v` down.
//!
//! This crate knows nothing of physics or rendering.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub mod real_data;
mod validate;

pub use validate::SceneError;

/// A whole experiment, as read from a scene file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Short identifier (`push_small`); also the default output folder name.
    pub name: String,
    /// One sentence for `sandservo scenes`.
    #[serde(default)]
    pub description: String,
    /// Seed of everything random in the experiment (initial sand, ROI choice, tie-breaks).
    #[serde(default)]
    pub seed: u64,
    /// The rigid box holding the sand.
    pub sandbox: Sandbox,
    /// The top-down camera.
    #[serde(default)]
    pub camera: CameraSpec,
    /// Grain-level material parameters of the kinetic sand.
    #[serde(default)]
    pub material: MaterialSpec,
    /// How the sand lies before the first image.
    pub initial: InitialSand,
    /// The desired shape `I*`.
    pub target: Target,
    /// The robot: how its base frame sits in the world, home pixel, speeds.
    #[serde(default)]
    pub robot: RobotSpec,
    /// Polygon (pixels) the robot can reach; features and actions are restricted to it.
    /// The hatched area of the paper's Fig. 7. Empty = the whole image.
    #[serde(default)]
    pub workspace_px: Vec<[f64; 2]>,
    /// Action schedule, strategy, termination and iteration budget.
    #[serde(default)]
    pub protocol: Protocol,
}

/// The sandbox: a floor and four walls, all rigid (cardboard in the paper).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sandbox {
    /// Inner floor size along world `x` and `y`, metres.
    pub inner_size_m: [f64; 2],
    /// Wall height above the floor, metres.
    #[serde(default = "default_wall_height_m")]
    pub wall_height_m: f64,
    /// Wall thickness, metres.
    #[serde(default = "default_wall_thickness_m")]
    pub wall_thickness_m: f64,
}

fn default_wall_height_m() -> f64 {
    0.06
}
fn default_wall_thickness_m() -> f64 {
    0.01
}

/// Pinhole camera looking straight down (optical axis along world `-z`).
///
/// Defaults are those of an Intel RealSense at 640 x 480 (the paper's SR300), mounted so that
/// the default 0.42 x 0.32 m sandbox fills the image as in the real images.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSpec {
    /// Image width, pixels (paper: 640).
    pub width_px: u32,
    /// Image height, pixels (paper: 480).
    pub height_px: u32,
    /// Focal length along `u`, pixels (RealSense colour stream: ~615).
    pub fx_px: f64,
    /// Focal length along `v`, pixels.
    pub fy_px: f64,
    /// Principal point `u`, pixels (image centre).
    pub cx_px: f64,
    /// Principal point `v`, pixels (image centre).
    pub cy_px: f64,
    /// Optical centre above the floor, metres.
    pub height_m: f64,
    /// Optical centre's world `x, y`, metres.
    pub center_m: [f64; 2],
    /// Rotation of the image about the optical axis, radians (0: `u` along world `+x`,
    /// `v` along world `-y`).
    pub yaw_rad: f64,
}

impl Default for CameraSpec {
    fn default() -> Self {
        Self {
            width_px: 640,
            height_px: 480,
            fx_px: 615.0,
            fy_px: 615.0,
            cx_px: 320.0,
            cy_px: 240.0,
            height_m: 0.42,
            center_m: [0.0, 0.0],
            yaw_rad: 0.0,
        }
    }
}

/// Grain-level parameters of the kinetic sand (98% sand + 2% silicone: grains stick to each
/// other and to nothing else). Defaults are the simulator's calibrated values; see
/// `sandservo_sim::material` for what each does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaterialSpec {
    /// Grain radius, metres (a coarse-grained "grain" of a few mm stands for many sand grains).
    pub grain_radius_m: f64,
    /// Grain density, kg/m^3 (quartz ~2650; lower values stand for the packing's voids).
    pub grain_density_kg_per_m3: f64,
    /// Coulomb friction coefficient between grains and with the box/tool. 0.3: with rotations
    /// locked, coarse spheres resist rolling more than real grains, so a lower sliding friction
    /// than quartz (~0.5) gives dry sand's slump (measured: a 4 cm cut wall without cohesion
    /// slumps ~13 mm at 0.3, ~4 mm at 0.35 and barely at 0.5).
    pub friction: f64,
    /// Granular Bond number `Bo = F_c / (m g)`: cohesion force over grain weight. 16: the
    /// coarse grains stand for many real ones, and kinetic sand pushed by a tool moves as a
    /// cohesive block, so a push leaves a clean notch instead of sand slumping back into it
    /// and flowing round the tool; at 8 the strip between two adjacent pushes gave way into
    /// the first channel (19.5 % of their footprints covered, target 10 %; `sand_physics`).
    pub bond_number: f64,
    /// Gap (as a fraction of the radius) at which a liquid bridge breaks. 0.6: kinetic sand's
    /// silicone bridges stretch far; with 0.1 a freshly pushed (dilated) face collapsed back
    /// ~2 cm into the tool's footprint, with 0.6 a 4 cm push moves the contour ~3.2 cm.
    pub cohesion_gap_ratio: f64,
    /// Whether cohesion is on at all (off only for ablations and tests).
    pub cohesion: bool,
}

impl Default for MaterialSpec {
    fn default() -> Self {
        Self {
            grain_radius_m: 0.003,
            grain_density_kg_per_m3: 1600.0,
            friction: 0.3,
            bond_number: 16.0,
            cohesion_gap_ratio: 0.6,
            cohesion: true,
        }
    }
}

/// An axis-aligned rectangle on the floor, world metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionM {
    /// `[x_min, x_max]`, metres.
    pub x_m: [f64; 2],
    /// `[y_min, y_max]`, metres.
    pub y_m: [f64; 2],
}

/// One pile of sand: a smooth mound.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pile {
    /// Centre on the floor, world metres.
    pub center_m: [f64; 2],
    /// Radius of the footprint, metres.
    pub radius_m: f64,
    /// Height at the centre, metres.
    pub height_m: f64,
}

/// The state of the sand's surface: what a tap changes besides the height (the paper, Sect. 4:
/// a tap "adjusts the height and compactness of the kinetic sand").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SandSurface {
    /// Settled or smoothed sand, like the real flat beds (the look the camera is calibrated
    /// on).
    Settled,
    /// Loose, uncompacted sand: crumbly, as poured or broken-up sand looks (`ref_tap2.png`
    /// around its pressed square); the tool's face presses it.
    Loose,
}

/// How the sand lies before the first image (grains settle before it is taken).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum InitialSand {
    /// A flat bed of constant height with straight edges: the paper's pushing start
    /// (Fig. 9, red frames), where the bed fills one side of the box.
    FlatBed {
        /// Where the bed lies.
        region: RegionM,
        /// Bed height, metres.
        height_m: f64,
        /// How its surface starts (absent: settled).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        surface: Option<SandSurface>,
    },
    /// Mounds of sand on an optional flat base layer: one pile in the upper part (tapping
    /// experiment 1), two piles on the sides (tapping experiment 3), a wide low pile (PT1),
    /// a thin high pile (PT3).
    Piles {
        /// Region the base layer and the piles are clipped to.
        region: RegionM,
        /// Height of the flat layer under the piles, metres (0: none).
        #[serde(default)]
        base_height_m: f64,
        /// The mounds.
        piles: Vec<Pile>,
        /// How its surface starts (absent: settled; sand heaped by hand may be loose).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        surface: Option<SandSurface>,
    },
    /// Loose, rough sand everywhere in the region (tapping experiment 2, PT2): a base height
    /// with seeded bumps.
    Loose {
        /// Where the sand lies.
        region: RegionM,
        /// Mean height, metres.
        mean_height_m: f64,
        /// Amplitude of the bumps, metres.
        roughness_m: f64,
        /// How its surface starts (absent: loose).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        surface: Option<SandSurface>,
    },
    /// A flat bed whose outline follows a contour given in image pixels (a real push's
    /// before-contour, issue 38): the contour is mapped through the scene's camera onto the
    /// bed's top plane and continued straight beyond its two ends (along its end segments),
    /// and the sand lies on the side of it that holds `sand_px`, inside `region`.
    Contour {
        /// The floor region the sand is clipped to.
        region: RegionM,
        /// Bed height, metres.
        height_m: f64,
        /// The outline, ordered along the edge, image pixels (at least 2 points).
        contour_px: Vec<[f64; 2]>,
        /// A pixel on the sand's side of the outline.
        sand_px: [f64; 2],
        /// How its surface starts (absent: settled).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        surface: Option<SandSurface>,
    },
    /// A flat bed whose outline is a photograph's sand mask (the controller's own
    /// segmentation of a real top-down image, such as `ref.png`), mapped through the scene's
    /// camera onto the bed's top plane. The application resolves it to an
    /// [`InitialSand::Outline`] before the simulator builds it (the simulator has no vision).
    Image {
        /// The floor region the sand is clipped to.
        region: RegionM,
        /// Bed height, metres.
        height_m: f64,
        /// The photograph (PNG, the camera's size), relative to the scene file.
        path: PathBuf,
        /// How its surface starts (absent: settled).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        surface: Option<SandSurface>,
    },
    /// A flat bed inside closed polygons given in image pixels (even-odd: a polygon inside
    /// another is a hole), mapped through the scene's camera onto the bed's top plane: what
    /// an [`InitialSand::Image`] bed resolves to.
    Outline {
        /// The floor region the sand is clipped to.
        region: RegionM,
        /// Bed height, metres.
        height_m: f64,
        /// Closed polygons, image pixels (each at least 3 points).
        polygons_px: Vec<Vec<[f64; 2]>>,
        /// How its surface starts (absent: settled).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        surface: Option<SandSurface>,
    },
}

impl InitialSand {
    /// The floor region the sand occupies.
    pub fn region(&self) -> RegionM {
        match self {
            InitialSand::FlatBed { region, .. }
            | InitialSand::Piles { region, .. }
            | InitialSand::Loose { region, .. }
            | InitialSand::Contour { region, .. }
            | InitialSand::Image { region, .. }
            | InitialSand::Outline { region, .. } => *region,
        }
    }

    /// How the sand's surface starts: the scene's `surface` where it names one, else loose for
    /// the [`InitialSand::Loose`] kind and settled for the others.
    pub fn surface(&self) -> SandSurface {
        match self {
            InitialSand::FlatBed { surface, .. }
            | InitialSand::Piles { surface, .. }
            | InitialSand::Contour { surface, .. }
            | InitialSand::Image { surface, .. }
            | InitialSand::Outline { surface, .. } => surface.unwrap_or(SandSurface::Settled),
            InitialSand::Loose { surface, .. } => surface.unwrap_or(SandSurface::Loose),
        }
    }

    /// Whether the sand starts loose ([`InitialSand::surface`]).
    pub fn is_loose(&self) -> bool {
        self.surface() == SandSurface::Loose
    }

    /// The nominal top of the sand, metres: the bed's height, the highest pile (or the base
    /// layer), or loose sand's mean height plus its roughness (its bumps have amplitudes below
    /// one; where a few overlap the sand can rise somewhat higher).
    pub fn top_height_m(&self) -> f64 {
        match self {
            InitialSand::FlatBed { height_m, .. }
            | InitialSand::Contour { height_m, .. }
            | InitialSand::Image { height_m, .. }
            | InitialSand::Outline { height_m, .. } => *height_m,
            InitialSand::Piles {
                base_height_m,
                piles,
                ..
            } => piles
                .iter()
                .map(|p| p.height_m)
                .fold(*base_height_m, f64::max),
            InitialSand::Loose {
                mean_height_m,
                roughness_m,
                ..
            } => mean_height_m + roughness_m.abs(),
        }
    }
}

/// One open-loop action of a scripted target sequence, in world metres (applied with ground
/// truth in the simulator to make a desired image that is feasible by construction).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ScriptedAction {
    /// Push the tool along the floor from `from_m` to `to_m` (tool bottom at the robot's
    /// `push_height_m` above the floor), then lift it.
    Push {
        /// Start point on the floor, world metres.
        from_m: [f64; 2],
        /// End point on the floor, world metres.
        to_m: [f64; 2],
        /// Tool yaw in the world during the push, radians: the tool turns to it at travel
        /// height above `from_m`, at the robot's `yaw_rate_rad_per_s`. At 0 the tip's 20 mm
        /// side lies along world `y` (its 24 mm side along `x`), so a push along `x` has a
        /// face 20 mm wide; at `yaw = atan2(dy, dx) - pi` the same face leads a push along
        /// `(dx, dy)`.
        #[serde(default)]
        yaw_rad: f64,
    },
    /// Tap straight down at `at_m` to `bottom_z_m`, then lift.
    Tap {
        /// Point on the floor, world metres.
        at_m: [f64; 2],
        /// Lowest height of the tool bottom, metres above the floor. Absent: the robot's
        /// `tap_height_m`, the controller's fixed `z*`, so that the desired state is made with
        /// the tap the controller will make (feasible by construction, Hypothesis 2).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        bottom_z_m: Option<f64>,
    },
}

/// The desired shape `I*`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Target {
    /// Apply these actions to the same initial state and photograph the result.
    Scripted {
        /// The actions, in order.
        actions: Vec<ScriptedAction>,
    },
    /// A desired image file (PNG, 640 x 480 RGB), relative to the scene file.
    Image {
        /// Path to the image.
        path: PathBuf,
    },
}

/// The robot: mounting, home pixel, speeds (the paper's Kinova Mico).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSpec {
    /// Yaw of the robot base frame in the world, radians. The paper's IBVS law
    /// `v_x = -(u* - u)`, `v_y = v* - v` (eq. 17) holds for `pi`: robot `x` along image `-u`,
    /// robot `y` along image `+v`.
    pub base_yaw_rad: f64,
    /// Home pixel `H` (paper Fig. 8): far from the sand, where every image `I_k` is taken.
    pub home_px: [f64; 2],
    /// Height of the tool bottom above the floor at home and while travelling, metres.
    pub travel_height_m: f64,
    /// Height of the tool bottom above the floor while pushing, metres.
    pub push_height_m: f64,
    /// Height of the tool bottom at the bottom of a tap, metres (fixed `z*`, paper Sect. 7.2).
    pub tap_height_m: f64,
    /// Saturated translational speed `v̄_xy`, m/s (eq. 17).
    pub speed_xy_m_per_s: f64,
    /// Saturated vertical speed `v̄_z`, m/s (eq. 18).
    pub speed_z_m_per_s: f64,
    /// Saturated yaw rate `ω̄_z`, rad/s (Discussion, tool orientation).
    pub yaw_rate_rad_per_s: f64,
}

impl RobotSpec {
    /// The arm's saturation of the tool's horizontal and vertical speed, m/s: the Kinova
    /// Mico's Cartesian limit (~0.2 m/s), and the simulated tool's (`sim::ToolLimits`).
    pub const MAX_SPEED_M_PER_S: f64 = 0.2;
    /// The arm's saturation of the tool's yaw rate, rad/s (the simulated tool's too).
    pub const MAX_YAW_RATE_RAD_PER_S: f64 = 1.5;
}

impl Default for RobotSpec {
    fn default() -> Self {
        Self {
            base_yaw_rad: std::f64::consts::PI,
            home_px: [493.0, 280.0],
            travel_height_m: 0.07,
            push_height_m: 0.002,
            tap_height_m: 0.008,
            speed_xy_m_per_s: 0.05,
            speed_z_m_per_s: 0.1,
            yaw_rate_rad_per_s: 1.0,
        }
    }
}

/// How the action type is chosen at each iteration (the paper's Hypothesis 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Selection {
    /// Follow [`Protocol::schedule`].
    #[default]
    Schedule,
    /// The Discussion's rule: push when `||x^P_k - x^P*|| > alpha ||I~_k - I~*||`, else tap.
    Auto,
    /// A human at the keyboard, as in the paper's experiments.
    Interactive,
}

/// Which push strategy (paper Sect. 5.4.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum PushStrategy {
    /// The matched pair of contour samples farthest apart (eq. 14).
    #[default]
    Max,
    /// The contours' centroids (eq. 15).
    Average,
    /// The network trained on the human triplets (eq. 16).
    Learned,
}

/// An action type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionKind {
    /// Move the outer contour.
    Push,
    /// Level the surface.
    Tap,
}

/// When an experiment stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum TerminationRule {
    /// Stop when `e_{k+1} > e_k` (paper Sect. 8.1).
    #[default]
    Strict,
    /// Stop when `e_{k+1} - e_k > 0.005` (paper Sect. 8.3).
    Relaxed,
    /// Only the error target and the iteration budget stop the run.
    Budget,
}

/// The experiment protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Protocol {
    /// Push strategy.
    pub strategy: PushStrategy,
    /// How the action type is chosen.
    pub select: Selection,
    /// Action types for iterations 1, 2, ...; the last one repeats.
    pub schedule: Vec<ActionKind>,
    /// Weight `alpha` of the automatic selection rule.
    pub alpha: f64,
    /// Termination rule on the image error.
    pub termination: TerminationRule,
    /// Stop once `e_k <= target_error` (`ē` of the problem statement).
    pub target_error: f64,
    /// Iteration budget `K`.
    pub max_iterations: u32,
}

impl Default for Protocol {
    fn default() -> Self {
        Self {
            strategy: PushStrategy::Max,
            select: Selection::Schedule,
            schedule: vec![ActionKind::Push],
            alpha: 1.0,
            termination: TerminationRule::Strict,
            target_error: 0.0,
            max_iterations: 10,
        }
    }
}

impl Protocol {
    /// The scheduled action type for iteration `k` (1-based); the last entry repeats.
    pub fn scheduled(&self, k: u32) -> ActionKind {
        let i = (k.max(1) as usize - 1).min(self.schedule.len().saturating_sub(1));
        self.schedule.get(i).copied().unwrap_or(ActionKind::Push)
    }
}

/// A built-in scene: its name and TOML source, embedded in the binary.
#[derive(Debug, Clone, Copy)]
pub struct BuiltinScene {
    /// Scene name, as given to the CLI.
    pub name: &'static str,
    /// The TOML text.
    pub toml: &'static str,
}

const BUILTINS: &[BuiltinScene] = &[
    BuiltinScene {
        name: "push_small",
        toml: include_str!("../scenes/push_small.toml"),
    },
    BuiltinScene {
        name: "push_c",
        toml: include_str!("../scenes/push_c.toml"),
    },
    BuiltinScene {
        name: "push_e",
        toml: include_str!("../scenes/push_e.toml"),
    },
    BuiltinScene {
        name: "push_sigma",
        toml: include_str!("../scenes/push_sigma.toml"),
    },
    BuiltinScene {
        name: "tap_small",
        toml: include_str!("../scenes/tap_small.toml"),
    },
    BuiltinScene {
        name: "pt_small",
        toml: include_str!("../scenes/pt_small.toml"),
    },
    BuiltinScene {
        name: "tap_1",
        toml: include_str!("../scenes/tap_1.toml"),
    },
    BuiltinScene {
        name: "tap_2",
        toml: include_str!("../scenes/tap_2.toml"),
    },
    BuiltinScene {
        name: "tap_3",
        toml: include_str!("../scenes/tap_3.toml"),
    },
    BuiltinScene {
        name: "pt_1",
        toml: include_str!("../scenes/pt_1.toml"),
    },
    BuiltinScene {
        name: "pt_2",
        toml: include_str!("../scenes/pt_2.toml"),
    },
    BuiltinScene {
        name: "pt_3",
        toml: include_str!("../scenes/pt_3.toml"),
    },
];

/// Largest scene file read, bytes (4 MiB: a scene is a page of TOML; its longest lists, the
/// scripted actions and the workspace polygon, are a few hundred lines).
pub const MAX_SCENE_FILE_BYTES: u64 = 4 << 20;

/// Reads a UTF-8 text file of at most `max_bytes`, without reading more than that (a device
/// such as `/dev/zero` or a huge file is refused, not loaded). The error is a message.
pub fn read_text_capped(path: &Path, max_bytes: u64) -> Result<String, String> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut bytes = Vec::new();
    file.take(max_bytes + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > max_bytes {
        return Err(format!(
            "larger than {} MiB, the most a file of this kind may be",
            max_bytes >> 20
        ));
    }
    String::from_utf8(bytes).map_err(|e| format!("not UTF-8 text: {e}"))
}

/// The built-in scenes, in a stable order.
pub fn builtin() -> &'static [BuiltinScene] {
    BUILTINS
}

impl Scene {
    /// Parses and validates TOML text. `origin` names the source in errors (a file path or
    /// `builtin:NAME`) and is the directory relative paths are resolved against.
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<Scene, SceneError> {
        let mut scene: Scene = toml::from_str(text).map_err(|e| SceneError::Parse {
            file: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        if let Target::Image { path } = &mut scene.target
            && path.is_relative()
            && let Some(dir) = origin.parent()
        {
            *path = dir.join(&*path);
        }
        if let InitialSand::Image { path, .. } = &mut scene.initial
            && path.is_relative()
            && let Some(dir) = origin.parent()
        {
            *path = dir.join(&*path);
        }
        scene.validate(origin)?;
        Ok(scene)
    }

    /// Loads a scene file from disk (at most [`MAX_SCENE_FILE_BYTES`]).
    pub fn from_path(path: &Path) -> Result<Scene, SceneError> {
        let text =
            read_text_capped(path, MAX_SCENE_FILE_BYTES).map_err(|message| SceneError::Io {
                file: path.to_path_buf(),
                message,
            })?;
        Scene::from_toml_str(&text, path)
    }

    /// A built-in scene by name.
    pub fn builtin(name: &str) -> Result<Scene, SceneError> {
        let b =
            BUILTINS
                .iter()
                .find(|b| b.name == name)
                .ok_or_else(|| SceneError::UnknownScene {
                    name: name.to_string(),
                    known: BUILTINS
                        .iter()
                        .map(|b| b.name)
                        .collect::<Vec<_>>()
                        .join(", "),
                })?;
        Scene::from_toml_str(b.toml, Path::new(&format!("builtin:{}", b.name)))
    }

    /// A built-in scene name, or else a path to a scene file.
    pub fn load(name_or_path: &str) -> Result<Scene, SceneError> {
        if BUILTINS.iter().any(|b| b.name == name_or_path) {
            Scene::builtin(name_or_path)
        } else if Path::new(name_or_path).exists() {
            Scene::from_path(Path::new(name_or_path))
        } else {
            Scene::builtin(name_or_path)
        }
    }
}
