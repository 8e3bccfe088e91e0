//! The pinhole camera must agree with itself and with the scene's conventions: yaw 0 puts `u`
//! along world `+x` and `v` along world `-y`, the floor lies at the camera height in depth,
//! unprojection inverts projection, and the GPU matrices image a point where `project` does.

use sandservo_scenes::CameraSpec;
use sandservo_sim::camera::{Camera, CameraError};

fn camera(spec: &CameraSpec) -> Camera {
    match Camera::from_spec(spec) {
        Ok(c) => c,
        Err(e) => panic!("valid spec refused: {e}"),
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn centre_of_the_floor_images_at_the_principal_point_at_camera_height() {
    let cam = camera(&CameraSpec::default());
    let p = cam
        .project([0.0, 0.0, 0.0])
        .expect("floor is in front of the camera");
    assert!(
        close(p.u_px, 320.0, 1e-9) && close(p.v_px, 240.0, 1e-9),
        "{p:?}"
    );
    assert!(close(p.depth_m, 0.42, 1e-12), "{p:?}");
}

#[test]
fn yaw_zero_puts_u_along_plus_x_and_v_along_minus_y() {
    let cam = camera(&CameraSpec::default());
    let c = cam.project([0.0, 0.0, 0.0]).expect("in front");
    let px = cam.project([0.01, 0.0, 0.0]).expect("in front");
    let py = cam.project([0.0, 0.01, 0.0]).expect("in front");
    // 1 cm at 0.42 m is 615 * 0.01 / 0.42 = 14.64 px.
    let d = 615.0 * 0.01 / 0.42;
    assert!(
        close(px.u_px - c.u_px, d, 1e-9) && close(px.v_px, c.v_px, 1e-9),
        "{px:?}"
    );
    assert!(
        close(py.v_px - c.v_px, -d, 1e-9) && close(py.u_px, c.u_px, 1e-9),
        "{py:?}"
    );
}

#[test]
fn yaw_rotates_the_image_about_the_optical_axis() {
    let cam = camera(&CameraSpec {
        yaw_rad: std::f64::consts::FRAC_PI_2,
        ..CameraSpec::default()
    });
    // With yaw pi/2, u runs along world +y.
    let c = cam.project([0.0, 0.0, 0.0]).expect("in front");
    let py = cam.project([0.0, 0.01, 0.0]).expect("in front");
    assert!(
        py.u_px - c.u_px > 14.0 && close(py.v_px, c.v_px, 1e-9),
        "{py:?}"
    );
}

#[test]
fn raised_points_are_nearer_and_off_centre_points_spread() {
    let cam = camera(&CameraSpec {
        center_m: [0.05, -0.02],
        height_m: 0.40,
        ..CameraSpec::default()
    });
    let low = cam.project([0.1, 0.05, 0.0]).expect("in front");
    let high = cam.project([0.1, 0.05, 0.1]).expect("in front");
    assert!(close(low.depth_m, 0.40, 1e-12) && close(high.depth_m, 0.30, 1e-12));
    // Perspective pushes raised points away from the principal point.
    assert!((high.u_px - 320.0).abs() > (low.u_px - 320.0).abs());
    assert!(
        cam.project([0.0, 0.0, 0.5]).is_none(),
        "a point above the camera is not imaged"
    );
}

#[test]
fn unprojection_onto_a_plane_inverts_projection() {
    let cam = camera(&CameraSpec {
        yaw_rad: 0.3,
        center_m: [0.01, 0.02],
        ..CameraSpec::default()
    });
    for &(u, v, h) in &[
        (0.0, 0.0, 0.0),
        (639.0, 479.0, 0.02),
        (100.5, 300.25, -0.01),
    ] {
        let p = cam
            .unproject_to_plane(u, v, h)
            .expect("plane below the camera");
        assert!(close(p[2], h, 0.0));
        let back = cam.project(p).expect("in front");
        assert!(
            close(back.u_px, u, 1e-9) && close(back.v_px, v, 1e-9),
            "{back:?}"
        );
        assert!(close(back.depth_m, 0.42 - h, 1e-12));
    }
    assert!(cam.unproject_to_plane(10.0, 10.0, 0.5).is_none());
}

#[test]
fn gpu_matrices_image_points_where_project_does() {
    let cam = camera(&CameraSpec {
        yaw_rad: -0.7,
        center_m: [0.03, 0.0],
        ..CameraSpec::default()
    });
    let (near, far) = (0.05, 5.0);
    for p in [[0.0, 0.0, 0.0], [0.12, -0.08, 0.03], [-0.2, 0.1, 0.06]] {
        let px = cam.project(p).expect("in front");
        let ndc = cam.ndc_of(p, near, far).expect("in front");
        // Framebuffer coordinate of the point; pixel i's centre (i + 0.5) is u = i.
        let fb_x = (ndc[0] + 1.0) / 2.0 * 640.0 - 0.5;
        let fb_y = (1.0 - ndc[1]) / 2.0 * 480.0 - 0.5;
        assert!(
            close(fb_x, px.u_px, 1e-3) && close(fb_y, px.v_px, 1e-3),
            "{ndc:?} vs {px:?}"
        );
        let z = Camera::ndc_depth(px.depth_m, near, far);
        assert!(close(ndc[2], z, 1e-5), "{} vs {z}", ndc[2]);
    }
}

#[test]
fn invalid_specs_are_refused_with_the_field_named() {
    let bad = [
        CameraSpec {
            fx_px: 0.0,
            ..CameraSpec::default()
        },
        CameraSpec {
            height_m: -0.1,
            ..CameraSpec::default()
        },
        CameraSpec {
            width_px: 0,
            ..CameraSpec::default()
        },
        CameraSpec {
            yaw_rad: f64::NAN,
            ..CameraSpec::default()
        },
    ];
    let fields = ["fx_px", "height_m", "width_px", "yaw_rad"];
    for (spec, want) in bad.iter().zip(fields) {
        match Camera::from_spec(spec) {
            Err(CameraError::InvalidSpec { field, .. }) => assert_eq!(field, want),
            Ok(_) => panic!("accepted an invalid {want}"),
        }
    }
}
