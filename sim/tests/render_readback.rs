//! What comes back from the GPU must be where the camera model says: the tool's blue blob is
//! centred on the pixel the pinhole model predicts (within 2 px) and covers the silhouette a
//! CPU ray caster finds, the floor reads the camera height in depth (within 1 mm), and a
//! grain's top reads its height — for a plain and a yawed, off-centre camera.

mod render_support;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use render_support::{blue_blob, camera};
use sandservo_scenes::CameraSpec;
use sandservo_sim::camera::Camera;
use sandservo_sim::render::fixtures::{GrainSet, default_sandbox, scene_view, tool_at};
use sandservo_sim::render::{RenderConfig, RenderError, renderer_or_skip};
use sandservo_sim::{ToolBox, ToolPart};

/// The nearest tool box hit by the ray through pixel `(u, v)`: (part, z-depth).
fn ray_cast(cam: &Camera, tool: &[ToolBox], u: f64, v: f64) -> Option<(ToolPart, f64)> {
    let origin = Vector3::from(cam.center_m());
    let dir = Vector3::from(cam.unproject_depth(u, v, 1.0)) - origin; // z-depth 1 per unit t
    let mut best: Option<(ToolPart, f64)> = None;
    for b in tool {
        let [x, y, z, w] = b.rotation_xyzw.map(f64::from);
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let o = q.inverse() * (origin - Vector3::from(b.center_m.map(f64::from)));
        let d = q.inverse() * dir;
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for k in 0..3 {
            let h = f64::from(b.half_extents_m[k]);
            if d[k].abs() < 1e-12 {
                if o[k].abs() > h {
                    t0 = f64::INFINITY;
                }
                continue;
            }
            let (a, c) = ((-h - o[k]) / d[k], (h - o[k]) / d[k]);
            t0 = t0.max(a.min(c));
            t1 = t1.min(a.max(c));
        }
        if t0 <= t1 && t0 > 0.0 && best.is_none_or(|(_, t)| t0 < t) {
            best = Some((b.part, t0));
        }
    }
    best
}

fn check_tool_against_ray_caster(test: &str, spec: &CameraSpec, tool: &[ToolBox]) {
    let cam = camera(spec);
    let Some(mut r) = renderer_or_skip(test, &cam, RenderConfig::default()) else {
        return;
    };
    let grains = GrainSet::new(0.0025);
    let frame = r
        .render(&scene_view(&grains, default_sandbox(), tool.to_vec()))
        .expect("render");
    let (n, centroid, mask) = blue_blob(&frame.rgb);
    let (w, h) = (cam.width_px(), cam.height_px());
    let (mut m, mut su, mut sv, mut inter, mut union) = (0usize, 0.0, 0.0, 0usize, 0usize);
    for j in 0..h {
        for i in 0..w {
            let tip = matches!(
                ray_cast(&cam, tool, f64::from(i), f64::from(j)),
                Some((ToolPart::Tip, _))
            );
            let blob = mask[(j * w + i) as usize];
            if tip {
                m += 1;
                su += f64::from(i);
                sv += f64::from(j);
            }
            inter += usize::from(tip && blob);
            union += usize::from(tip || blob);
        }
    }
    assert!(m > 200, "{test}: the ray caster sees only {m} tip pixels");
    let expected = [su / m as f64, sv / m as f64];
    let iou = inter as f64 / union as f64;
    eprintln!(
        "{test}: blob {n} px at {centroid:?}, ray caster {m} px at {expected:?}, IoU {iou:.3}"
    );
    assert!(
        (centroid[0] - expected[0]).hypot(centroid[1] - expected[1]) <= 2.0,
        "{test}: blob centroid {centroid:?} vs ray-cast silhouette centroid {expected:?}"
    );
    assert!(iou >= 0.95, "{test}: blob vs silhouette IoU {iou:.3}");
}

#[test]
fn tip_blob_is_centred_where_the_camera_projects_the_tip() {
    let test = "tip_blob_is_centred_where_the_camera_projects_the_tip";
    let cam = camera(&CameraSpec::default());
    let Some(mut r) = renderer_or_skip(test, &cam, RenderConfig::default()) else {
        return;
    };
    // The tip alone, right under the camera: only its top face shows, and a horizontal face
    // parallel to the image plane projects without distortion, so its centroid is the
    // projection of its centre.
    let mut tool = tool_at([0.004, -0.003, 0.05], 0.3);
    tool.retain(|b| b.part == ToolPart::Tip);
    let top = [
        0.004,
        -0.003,
        0.05 + 2.0 * f64::from(tool[0].half_extents_m[2]),
    ];
    let grains = GrainSet::new(0.0025);
    let frame = r
        .render(&scene_view(&grains, default_sandbox(), tool))
        .expect("render");
    let (n, centroid, _) = blue_blob(&frame.rgb);
    let p = cam.project(top).expect("in front");
    eprintln!(
        "{test}: blob {n} px at {centroid:?}, projected {:?}",
        [p.u_px, p.v_px]
    );
    assert!(n > 1000, "{test}: blob of {n} px");
    assert!((centroid[0] - p.u_px).hypot(centroid[1] - p.v_px) <= 2.0);
    // The tip's top face reads its height in depth.
    let d = frame
        .depth_m
        .get_pixel(p.u_px.round() as u32, p.v_px.round() as u32)[0];
    assert!(
        (f64::from(d) - p.depth_m).abs() < 1e-3,
        "tip top depth {d} vs {}",
        p.depth_m
    );
}

#[test]
fn tool_at_home_covers_the_ray_cast_silhouette() {
    let cam = camera(&CameraSpec::default());
    let home = cam.unproject_to_plane(493.0, 280.0, 0.07).expect("plane");
    check_tool_against_ray_caster(
        "tool_at_home_covers_the_ray_cast_silhouette",
        &CameraSpec::default(),
        &tool_at([home[0] as f32, home[1] as f32, 0.07], 0.0),
    );
}

#[test]
fn yawed_off_centre_camera_agrees_with_the_ray_caster() {
    let spec = CameraSpec {
        yaw_rad: 0.6,
        center_m: [0.02, -0.015],
        height_m: 0.40,
        ..CameraSpec::default()
    };
    check_tool_against_ray_caster(
        "yawed_off_centre_camera_agrees_with_the_ray_caster",
        &spec,
        &tool_at([0.06, 0.03, 0.02], -0.4),
    );
}

#[test]
fn floor_reads_the_camera_height_and_grains_their_height() {
    let test = "floor_reads_the_camera_height_and_grains_their_height";
    let spec = CameraSpec {
        height_m: 0.40,
        ..CameraSpec::default()
    };
    let cam = camera(&spec);
    let Some(mut r) = renderer_or_skip(test, &cam, RenderConfig::default()) else {
        return;
    };
    // A lone grain of radius 4 mm resting on the floor, and a flat bed of 4 mm grains: the
    // camera sees a sand surface, not grains, so the lone grain (narrower than the surface
    // filter) is not sand, and the bed reads its top.
    let mut grains = GrainSet::new(0.004).hex_bed([-0.12, -0.02], [-0.08, 0.08], 3, 0.0, 1);
    let lone = [0.05f32, 0.03, 0.004];
    grains.centers_m.push(lone);
    grains.albedo.push(1.0);
    let frame = r
        .render(&scene_view(&grains, default_sandbox(), Vec::new()))
        .expect("render");
    let floor = frame.depth_m.get_pixel(320, 240)[0];
    assert!(
        (f64::from(floor) - 0.40).abs() < 1e-3,
        "floor depth {floor}"
    );
    // Floor everywhere away from the sand and the walls, exactly; the lone grain too.
    let lone_px = cam.project(lone.map(f64::from)).expect("in front");
    for (u, v) in [
        (100, 100),
        (560, 400),
        (400, 60),
        (lone_px.u_px.round() as u32, lone_px.v_px.round() as u32),
    ] {
        let d = frame.depth_m.get_pixel(u, v)[0];
        assert!(
            (f64::from(d) - 0.40).abs() < 1e-3,
            "floor depth {d} at ({u}, {v})"
        );
    }
    // The bed's surface, at its middle: between the centres of its top layer and their
    // tops (drawn radius: physical times the appearance's scale).
    let top_z = grains
        .centers_m
        .iter()
        .map(|c| f64::from(c[2]))
        .fold(f64::MIN, f64::max);
    let drawn_r = 0.004 * f64::from(RenderConfig::default().appearance.grain_radius_scale);
    let mid = cam.project([-0.07, 0.0, top_z]).expect("in front");
    let (mu, mv) = (mid.u_px.round() as u32, mid.v_px.round() as u32);
    let height = 0.40 - f64::from(frame.depth_m.get_pixel(mu, mv)[0]);
    assert!(
        height > top_z - drawn_r && height < top_z + drawn_r,
        "bed surface at {height} m, top layer's centres at {top_z} m"
    );
    let p = frame.rgb.get_pixel(mu, mv).0;
    assert!(
        p.iter().all(|c| *c > 120),
        "the bed is sand-coloured: {p:?}"
    );
}

#[test]
fn malformed_views_are_refused_not_drawn() {
    let test = "malformed_views_are_refused_not_drawn";
    let cam = camera(&CameraSpec::default());
    let Some(mut r) = renderer_or_skip(test, &cam, RenderConfig::default()) else {
        return;
    };
    let mut grains = GrainSet::new(0.0025).hex_bed([-0.02, 0.02], [-0.02, 0.02], 1, 0.0, 1);
    grains.albedo.pop();
    let err = r.render(&scene_view(&grains, default_sandbox(), Vec::new()));
    assert!(
        matches!(err, Err(RenderError::InvalidView { .. })),
        "{err:?}"
    );
    grains.albedo.push(1.0);
    grains.centers_m[0][2] = f32::NAN;
    let err = r.render(&scene_view(&grains, default_sandbox(), Vec::new()));
    assert!(
        matches!(err, Err(RenderError::InvalidView { .. })),
        "{err:?}"
    );
    // And the renderer still works afterwards.
    grains.centers_m[0][2] = 0.0025;
    assert!(
        r.render(&scene_view(&grains, default_sandbox(), Vec::new()))
            .is_ok()
    );
}
