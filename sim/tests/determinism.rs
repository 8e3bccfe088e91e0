//! Same seed and same commands give bit-identical grains (single thread); a snapshot restored
//! into a fresh world continues exactly as the original; bad configurations, commands and
//! workspaces are refused with errors (and a refused command leaves the tool stopped).

// Bit-exact equality of floats is the contract under test here.
#![allow(clippy::float_cmp)]

use sandservo_scenes::{MaterialSpec, ScriptedAction};
use sandservo_sim::script::{ScriptParams, run_action};
use sandservo_sim::world::fixtures;
use sandservo_sim::{
    SandMaterial, SandWorld, SandboxView, SimConfig, SimError, ToolCommand, ToolShape,
};

fn small_world() -> SandWorld {
    fixtures::small_bed([0.04, 0.0, 0.06], std::f64::consts::PI).expect("the bed builds")
}

fn push(w: &mut SandWorld) {
    let p = ScriptParams {
        travel_height_m: 0.06,
        push_height_m: 0.002,
        tap_height_m: 0.008,
        speed_xy_m_per_s: 0.05,
        speed_z_m_per_s: 0.05,
        yaw_rate_rad_per_s: 1.0,
        settle_max_s: 1.0,
    };
    run_action(
        w,
        &ScriptedAction::Push {
            from_m: [0.03, 0.0],
            to_m: [-0.02, 0.0],
            yaw_rad: 0.0,
        },
        &p,
    )
    .expect("push runs");
}

fn bits(w: &SandWorld) -> Vec<[u32; 3]> {
    w.grain_centers_m()
        .iter()
        .map(|c| c.map(f32::to_bits))
        .collect()
}

#[test]
fn same_seed_and_commands_give_bit_identical_grains() {
    let mut a = small_world();
    let mut b = small_world();
    assert_eq!(bits(&a), bits(&b), "same initial state");
    push(&mut a);
    push(&mut b);
    assert_eq!(bits(&a), bits(&b), "same state after a push");
    assert_eq!(a.tool_pose(), b.tool_pose());
}

#[test]
fn snapshot_restore_continues_identically() {
    let mut a = small_world();
    let dir = std::env::temp_dir().join(format!("sandservo-snap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("world.snap");
    a.save_snapshot(&path).expect("saves");
    let mut b = small_world();
    // Perturb b so that the restore has something to undo.
    b.place_tool([0.0, 0.02, 0.05], 0.3).expect("place");
    b.step_for(0.1);
    b.load_snapshot(&path).expect("loads");
    assert_eq!(bits(&a), bits(&b));
    push(&mut a);
    push(&mut b);
    assert_eq!(bits(&a), bits(&b), "continuations agree bit for bit");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_corrupt_snapshot_is_an_error() {
    let mut w = small_world();
    let err = w
        .restore_bytes(b"not a snapshot")
        .expect_err("rejects garbage");
    assert!(err.to_string().contains("snapshot"), "{err}");
}

#[test]
fn bad_configurations_are_errors() {
    let neg = MaterialSpec {
        grain_radius_m: -0.003,
        ..MaterialSpec::default()
    };
    let err = SandMaterial::from_spec(&neg).expect_err("negative radius");
    assert!(err.to_string().contains("grain_radius_m"), "{err}");

    let material = SandMaterial::from_spec(&MaterialSpec::default()).expect("valid");
    let err = SandWorld::builder(
        material,
        SandboxView {
            inner_size_m: [0.05, 0.05],
            wall_height_m: 0.05,
            wall_thickness_m: 0.01,
        },
        &[[0.1, 0.0, 0.01]],
    )
    .tool_start_m([0.0, 0.0, 0.05])
    .build()
    .expect_err("bed larger than the box");
    assert!(err.to_string().contains("does not fit"), "{err}");

    let bad_dt = SimConfig {
        dt_s: f64::NAN,
        ..SimConfig::default()
    };
    assert!(bad_dt.validate().is_err());
    for (field, config) in [
        (
            "sim.consolidation_damping_per_s",
            SimConfig {
                consolidation_damping_per_s: -1.0,
                ..SimConfig::default()
            },
        ),
        (
            "sim.consolidation_s",
            SimConfig {
                consolidation_s: f64::INFINITY,
                ..SimConfig::default()
            },
        ),
        (
            "sim.consolidation_s",
            SimConfig {
                consolidation_s: 3600.0,
                ..SimConfig::default()
            },
        ),
    ] {
        let err = config.validate().expect_err(field);
        assert!(err.to_string().contains(field), "{field}: {err}");
    }
    SimConfig::default()
        .validate()
        .expect("the default settings are valid");
}

#[test]
fn a_nan_command_is_refused_and_leaves_the_tool_stopped() {
    let mut w = small_world();
    w.set_command(ToolCommand {
        vx_m_per_s: 0.05,
        ..ToolCommand::STOP
    })
    .expect("finite command");
    w.step_for(0.05);
    let err = w
        .set_command(ToolCommand {
            vy_m_per_s: f64::NAN,
            ..ToolCommand::STOP
        })
        .expect_err("NaN refused");
    assert!(
        matches!(
            err,
            SimError::NonFiniteCommand {
                component: "vy",
                ..
            }
        ),
        "{err}"
    );
    let before = w.tool_state().position_m;
    w.step_for(0.1);
    assert_eq!(w.tool_state().position_m, before, "tool stopped");
    assert_eq!(w.tool_state().velocity_m_per_s, [0.0; 3]);
}

#[test]
fn a_workspace_the_tool_cannot_reach_is_refused_before_any_sand_is_built() {
    use sandservo_sim::world::{check_workspace_reachable, tool_reach_m};
    let shape = ToolShape::default();
    for b in sandservo_scenes::builtin() {
        let scene = sandservo_scenes::Scene::builtin(b.name).expect("built in");
        check_workspace_reachable(&scene, &shape)
            .unwrap_or_else(|e| panic!("built-in scene {}: {e}", b.name));
    }
    let mut scene = sandservo_scenes::Scene::builtin("push_small").expect("built in");
    let [hx, hy] = tool_reach_m(scene.sandbox.inner_size_m, &shape);
    assert!(hx > 0.0 && hy > 0.0);
    // One vertex at the image's bottom edge: below the box's near wall.
    scene.workspace_px[2] = [478.0, 480.0];
    let err = SandWorld::from_scene(&scene).expect_err("unreachable vertex");
    let text = err.to_string();
    assert!(
        text.contains("workspace_px[2]") && text.contains("[478, 480]"),
        "{text}"
    );
    // No polygon means the whole image, which this small box does not fill.
    scene.workspace_px.clear();
    let err = check_workspace_reachable(&scene, &shape).expect_err("whole image");
    assert!(err.to_string().contains("whole image"), "{err}");
}
