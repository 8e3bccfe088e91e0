//! Scene helpers: the sandbox, the tool's reach in it, and the home pose, derived from a scene
//! file without building a world (the controller's plant and scene validation use them too).

use crate::error::{SimError, invalid};
use crate::tool::ToolShape;
use crate::view::SandboxView;
use sandservo_scenes::Scene;

/// The scene's sandbox as the renderer and world see it.
pub fn sandbox_view(scene: &Scene) -> Result<SandboxView, SimError> {
    let sb = &scene.sandbox;
    let v = SandboxView {
        inner_size_m: [sb.inner_size_m[0] as f32, sb.inner_size_m[1] as f32],
        wall_height_m: sb.wall_height_m as f32,
        wall_thickness_m: sb.wall_thickness_m as f32,
    };
    if v.inner_size_m.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(invalid("sandbox.inner_size_m", "must be > 0"));
    }
    Ok(v)
}

/// How far from the centre of a box of `inner_size_m` the tool centre point may go,
/// `[|x|, |y|]` world metres: the inner walls less the tip's reach at any yaw (its half
/// diagonal).
pub fn tool_reach_m(inner_size_m: [f64; 2], shape: &ToolShape) -> [f64; 2] {
    let t = shape.tip_half_extents_m;
    let reach = t[0].hypot(t[1]);
    [inner_size_m[0] / 2.0 - reach, inner_size_m[1] / 2.0 - reach]
}

/// Checks that the tool can reach every pixel of the scene's workspace polygon (the paper's
/// hatched area, inside which the controller clips its actions): each vertex, seen at the
/// pushing height, must lie within [`tool_reach_m`]. The polygon's edges map to straight
/// lines on that plane and the reachable area is a rectangle, so the vertices decide. Without
/// this, a waypoint the arm cannot reach stalls a leg until its timeout.
pub fn check_workspace_reachable(scene: &Scene, shape: &ToolShape) -> Result<(), SimError> {
    let camera = crate::camera::Camera::from_spec(&scene.camera)
        .map_err(|e| invalid("camera", e.to_string()))?;
    let z = scene.robot.push_height_m;
    let [hx, hy] = tool_reach_m(scene.sandbox.inner_size_m, shape);
    // An empty polygon means the whole image.
    let (w, h) = (
        f64::from(scene.camera.width_px),
        f64::from(scene.camera.height_px),
    );
    let corners = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]];
    let (vertices, whole): (&[[f64; 2]], bool) = if scene.workspace_px.is_empty() {
        (&corners, true)
    } else {
        (&scene.workspace_px, false)
    };
    for (i, &[u, v]) in vertices.iter().enumerate() {
        let Some(p) = camera.unproject_to_plane(u, v, z) else {
            return Err(invalid(
                "robot.push_height_m",
                "the pushing height is not below the camera",
            ));
        };
        if p[0].abs() > hx + 1e-9 || p[1].abs() > hy + 1e-9 {
            let field = if whole {
                "workspace_px (empty: the whole image)".to_string()
            } else {
                format!("workspace_px[{i}]")
            };
            return Err(invalid(
                &field,
                format!(
                    "pixel [{u}, {v}] lies at ({:.3}, {:.3}) m at the pushing height, outside \
                     what the tool can reach in the box (|x| <= {hx:.3} m, |y| <= {hy:.3} m); \
                     keep the workspace polygon inside the box",
                    p[0], p[1]
                ),
            ));
        }
    }
    Ok(())
}

/// The tool centre point above the scene's home pixel, at travel height.
pub fn home_position_m(scene: &Scene) -> Result<[f64; 3], SimError> {
    let camera = crate::camera::Camera::from_spec(&scene.camera)
        .map_err(|e| invalid("camera", e.to_string()))?;
    let [u, v] = scene.robot.home_px;
    camera
        .unproject_to_plane(u, v, scene.robot.travel_height_m)
        .ok_or_else(|| {
            invalid(
                "robot.travel_height_m",
                "home height is not below the camera",
            )
        })
}
