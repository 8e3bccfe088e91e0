//! A scene made ready to run: the settled world, the camera's renderer, and the desired image
//! `I*`. For a scripted target the desired shape is made by applying the scene's scripted
//! actions to the same initial state (feasible by construction, the paper's Hypothesis 2) and
//! photographing it with the tool at home; the world is then restored to the initial state.

use crate::error::{SimError, invalid};
use crate::render::{RenderConfig, Renderer};
use crate::script::{ScriptParams, run_action};
use crate::truth::Heightmap;
use crate::world::{SandWorld, home_position_m};
use crate::{SimConfig, camera::Camera};
use image::RgbImage;
use sandservo_scenes::{Scene, Target};

/// Cell size of the ground-truth heightmaps kept for metrics, metres.
pub const TRUTH_CELL_M: f64 = 0.002;

/// Width of the box mean under which ground-truth heights are compared at the shape scale,
/// metres: about three grain diameters. Below it the heightmap says which grains lie where,
/// which no action controls (the desired state's own script, replayed 0.3 mm off, leaves
/// 55 % of tap_1's 2 mm-cell error there); at it, features as small as half the tool's width
/// are kept.
pub const TRUTH_SHAPE_WINDOW_M: f64 = 0.010;

/// Sand thinner than this does not count as sand in ground-truth occupancy (IoU), metres: a
/// grain diameter, so that a lone grain rolling on the floor is floor, as on the camera.
pub const TRUTH_MIN_HEIGHT_M: f64 = 0.003;

/// The frame index (the camera effects' draw) of the desired image: no run reaches it.
pub const DESIRED_FRAME_INDEX: u64 = u64::MAX / 2;

/// A prepared experiment.
pub struct Scenario {
    /// The world, settled, with the tool parked above the home pixel.
    pub world: SandWorld,
    /// The camera's renderer.
    pub renderer: Renderer,
    /// The desired image `I*`.
    pub desired: RgbImage,
    /// Ground-truth heightmap of the desired state (scripted targets only; metrics only).
    pub desired_heightmap: Option<Heightmap>,
}

impl std::fmt::Debug for Scenario {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scenario")
            .field("world", &self.world)
            .field("desired_px", &self.desired.dimensions())
            .finish_non_exhaustive()
    }
}

/// Turns a world in the scene's initial state into its desired state: applies the scene's
/// scripted target actions in order and parks the tool above the home pixel. An image target
/// has no desired state to simulate and is an error.
pub fn apply_scripted_target(world: &mut SandWorld, scene: &Scene) -> Result<(), SimError> {
    let Target::Scripted { actions } = &scene.target else {
        return Err(invalid(
            "target",
            "the desired shape is an image file, not scripted actions",
        ));
    };
    let params = ScriptParams::from_robot(&scene.robot);
    for action in actions {
        run_action(world, action, &params)?;
    }
    world.place_tool(home_position_m(scene)?, 0.0)
}

/// Builds the world, the renderer and the desired image of `scene`.
pub fn prepare(scene: &Scene, sim: SimConfig, render: RenderConfig) -> Result<Scenario, SimError> {
    prepare_with_setup(scene, sim, render).map(|(scenario, _)| scenario)
}

/// What [`prepare`] computes that depends only on the scene (its seed included) and the
/// renderer's configuration: the settled world's state, `I*` and its ground truth. Several
/// runs of one scene and seed (the strategies of a benchmark) share it through
/// [`prepare_from`], which skips the settling and the scripted target.
#[derive(Clone)]
pub struct SceneSetup {
    /// The settled initial world, as [`SandWorld::snapshot_bytes`].
    world_state: Vec<u8>,
    desired: RgbImage,
    desired_heightmap: Option<Heightmap>,
}

impl SceneSetup {
    /// A set-up from its parts (the set-up cache's entries).
    pub(crate) fn from_parts(
        world_state: Vec<u8>,
        desired: RgbImage,
        desired_heightmap: Option<Heightmap>,
    ) -> Self {
        Self {
            world_state,
            desired,
            desired_heightmap,
        }
    }

    /// Its parts: the world's snapshot, `I*` and `I*`'s ground truth.
    pub(crate) fn parts(&self) -> (&[u8], &RgbImage, Option<&Heightmap>) {
        (
            &self.world_state,
            &self.desired,
            self.desired_heightmap.as_ref(),
        )
    }
}

impl std::fmt::Debug for SceneSetup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SceneSetup")
            .field("world_state_bytes", &self.world_state.len())
            .field("desired_px", &self.desired.dimensions())
            .finish_non_exhaustive()
    }
}

/// The settled initial world of a scene, before its desired shape is made: a function of the
/// scene's sandbox, camera, material, initial sand, robot, workspace and seed and of the
/// simulator's settings only ([`SettledBed::key_for`]), so scenes that differ only in their
/// target or protocol (the paper's three letters on one flat bed) share it: the settling
/// (about a third of a letter's set-up) is done once for them all.
#[derive(Clone)]
pub struct SettledBed {
    key: String,
    /// The settled world, as [`SandWorld::snapshot_bytes`].
    world_state: Vec<u8>,
}

impl std::fmt::Debug for SettledBed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SettledBed")
            .field("world_state_bytes", &self.world_state.len())
            .finish_non_exhaustive()
    }
}

/// The parts of a scene the settled bed depends on ([`SandWorld::unsettled`] reads these and
/// nothing else), borrowed for the key.
#[derive(serde::Serialize)]
struct BedInputs<'a> {
    seed: u64,
    sandbox: &'a sandservo_scenes::Sandbox,
    camera: &'a sandservo_scenes::CameraSpec,
    material: &'a sandservo_scenes::MaterialSpec,
    initial: &'a sandservo_scenes::InitialSand,
    robot: &'a sandservo_scenes::RobotSpec,
    workspace_px: &'a [[f64; 2]],
}

impl SettledBed {
    /// What the settled bed of `scene` under `sim` depends on, as a string: two scenes with
    /// the same key settle into the same world, bit for bit. (JSON writes every `f64` so that
    /// it reads back exactly, and `Debug` does too for the simulator's settings.)
    pub fn key_for(scene: &Scene, sim: &SimConfig) -> Result<String, SimError> {
        let inputs = BedInputs {
            seed: scene.seed,
            sandbox: &scene.sandbox,
            camera: &scene.camera,
            material: &scene.material,
            initial: &scene.initial,
            robot: &scene.robot,
            workspace_px: &scene.workspace_px,
        };
        let json = serde_json::to_string(&inputs)
            .map_err(|e| invalid("scene", format!("cannot describe its bed: {e}")))?;
        Ok(format!("{json} {sim:?}"))
    }

    /// Builds `scene`'s world and lets it settle ([`SandWorld::with_config`]).
    pub fn settle(scene: &Scene, sim: SimConfig) -> Result<SettledBed, SimError> {
        let key = Self::key_for(scene, &sim)?;
        let mut world = SandWorld::with_config(scene, sim)?;
        Ok(SettledBed {
            key,
            world_state: world.snapshot_bytes()?,
        })
    }

    /// The key it was settled under ([`SettledBed::key_for`]).
    pub fn key(&self) -> &str {
        &self.key
    }
}

/// What the set-up of `scene` under `sim` ([`prepare_with_setup`]) depends on, as a string:
/// the settled bed's key ([`SettledBed::key_for`]) and the target. Two scenes with the same
/// key make the same set-up, bit for bit, whatever else of theirs (name, description,
/// protocol) differs; runs of both may start from either's ([`prepare_from`]).
pub fn setup_key(scene: &Scene, sim: &SimConfig) -> Result<String, SimError> {
    let target = serde_json::to_string(&scene.target)
        .map_err(|e| invalid("scene", format!("cannot describe its target: {e}")))?;
    Ok(format!("{} {target}", SettledBed::key_for(scene, sim)?))
}

/// [`prepare`], also returning the set-up for [`prepare_from`].
pub fn prepare_with_setup(
    scene: &Scene,
    sim: SimConfig,
    render: RenderConfig,
) -> Result<(Scenario, SceneSetup), SimError> {
    let mut world = SandWorld::with_config(scene, sim)?;
    // Taking the snapshot restores the world from it, so this world and every one made from
    // the set-up continue alike.
    let start = world.snapshot_bytes()?;
    setup_on(world, start, scene, render)
}

/// [`prepare_with_setup`] on a bed settled for a scene with the same bed (another letter):
/// the same scenario and set-up, bit for bit, without settling the sand again. A bed of
/// another key is refused.
pub fn prepare_on_bed(
    scene: &Scene,
    sim: SimConfig,
    render: RenderConfig,
    bed: &SettledBed,
) -> Result<(Scenario, SceneSetup), SimError> {
    let key = SettledBed::key_for(scene, &sim)?;
    if key != bed.key {
        return Err(invalid(
            "bed",
            format!(
                "the settled bed was made for another sandbox, sand, robot, seed or simulator \
                 setting than scene `{}`'s",
                scene.name
            ),
        ));
    }
    let mut world = SandWorld::unsettled(scene, sim)?;
    world.restore_bytes(&bed.world_state)?;
    setup_on(world, bed.world_state.clone(), scene, render)
}

/// The desired image and the set-up, made on `world` (settled, restored from `start`).
fn setup_on(
    mut world: SandWorld,
    start: Vec<u8>,
    scene: &Scene,
    render: RenderConfig,
) -> Result<(Scenario, SceneSetup), SimError> {
    let camera = Camera::from_spec(&scene.camera).map_err(|e| invalid("camera", e.to_string()))?;
    let mut renderer = Renderer::new(&camera, render)?;
    let home = home_position_m(scene)?;
    let (desired, desired_heightmap) = match &scene.target {
        Target::Scripted { .. } => {
            apply_scripted_target(&mut world, scene)?;
            // `I*` is a photograph of its own: its sensor noise is a draw no frame of the
            // run repeats.
            renderer.set_frame_index(DESIRED_FRAME_INDEX);
            let frame = renderer.render(&world.view())?;
            let truth = world.heightmap(TRUTH_CELL_M);
            world.restore_bytes(&start)?;
            (frame.rgb, Some(truth))
        }
        Target::Image { path } => {
            let img = image::open(path)
                .map_err(|e| invalid("target.path", format!("{}: {e}", path.display())))?
                .to_rgb8();
            let want = (scene.camera.width_px, scene.camera.height_px);
            if img.dimensions() != want {
                return Err(invalid(
                    "target.path",
                    format!(
                        "{} is {:?} px, the camera gives {want:?}",
                        path.display(),
                        img.dimensions()
                    ),
                ));
            }
            (img, None)
        }
    };
    world.place_tool(home, 0.0)?;
    // The renderer's frame counter restarts so that the run's camera effects do not depend on
    // how the desired image was made.
    renderer.set_frame_index(0);
    let setup = SceneSetup {
        world_state: start,
        desired: desired.clone(),
        desired_heightmap: desired_heightmap.clone(),
    };
    Ok((
        Scenario {
            world,
            renderer,
            desired,
            desired_heightmap,
        },
        setup,
    ))
}

/// The scenario [`prepare`] makes for `scene`, from a set-up [`prepare_with_setup`] made for
/// the same scene and render configuration: the same world, bit for bit, without settling the
/// sand or making `I*` again. A set-up of another scene is refused when its grains differ.
pub fn prepare_from(
    scene: &Scene,
    sim: SimConfig,
    render: RenderConfig,
    setup: &SceneSetup,
) -> Result<Scenario, SimError> {
    let mut world = SandWorld::unsettled(scene, sim)?;
    world.restore_bytes(&setup.world_state)?;
    let camera = Camera::from_spec(&scene.camera).map_err(|e| invalid("camera", e.to_string()))?;
    let mut renderer = Renderer::new(&camera, render)?;
    world.place_tool(home_position_m(scene)?, 0.0)?;
    renderer.set_frame_index(0);
    Ok(Scenario {
        world,
        renderer,
        desired: setup.desired.clone(),
        desired_heightmap: setup.desired_heightmap.clone(),
    })
}
