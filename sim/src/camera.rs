//! The top-down camera as a pinhole model: world metres <-> image pixels.
//!
//! Built from the scene's [`CameraSpec`] (a RealSense-like 640 x 480, `fx = fy ~ 615 px`,
//! principal point at the centre), mounted `height_m` above the floor with the optical axis
//! along world `-z`. With `yaw_rad = 0`, image `u` runs along world `+x` and `v` along world
//! `-y`.
//!
//! Conventions (OpenCV's): the camera frame has `x` along `u`, `y` along `v` and `z` along the
//! optical axis; pixel `(i, j)` (column, row) is centred on the continuous coordinate
//! `(u, v) = (i, j)`, so the mean of a blob's pixel indices is directly comparable with
//! [`Camera::project`]. Depth is the z-depth along the optical axis (a point on the floor is
//! at the camera height), not the distance along the ray.
//!
//! The tests, the ground-truth metrics and the renderer use this model; the controller works in
//! pixels only.

use nalgebra::{Matrix3, Matrix4, Point3, Vector3};
use sandservo_scenes::CameraSpec;

/// Why a [`CameraSpec`] cannot make a camera.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// A field is outside its domain.
    #[error("invalid camera: `camera.{field}` = {value}: {reason}")]
    InvalidSpec {
        /// The field of [`CameraSpec`], e.g. `fx_px`.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is wrong.
        reason: &'static str,
    },
}

/// Largest image side accepted, pixels (keeps buffer sizes far from overflow).
pub const MAX_IMAGE_SIDE_PX: u32 = 8192;

/// A pixel position with the depth of the point it images.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelDepth {
    /// Column coordinate, pixels (continuous; pixel `i` is centred on `u = i`).
    pub u_px: f64,
    /// Row coordinate, pixels (continuous; pixel `j` is centred on `v = j`).
    pub v_px: f64,
    /// Z-depth along the optical axis, metres.
    pub depth_m: f64,
}

/// A pinhole camera looking straight down at the sandbox.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    width_px: u32,
    height_px: u32,
    fx_px: f64,
    fy_px: f64,
    cx_px: f64,
    cy_px: f64,
    /// Optical centre in the world, metres.
    center_m: Vector3<f64>,
    /// Rows are the camera axes expressed in the world: `p_cam = r * (p_world - center)`.
    world_to_cam: Matrix3<f64>,
}

fn check(
    field: &'static str,
    value: f64,
    ok: bool,
    reason: &'static str,
) -> Result<(), CameraError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(CameraError::InvalidSpec {
            field,
            value,
            reason,
        })
    }
}

impl Camera {
    /// Builds the camera of a scene, validating every field.
    pub fn from_spec(spec: &CameraSpec) -> Result<Camera, CameraError> {
        let side_ok = |s: u32| s > 0 && s <= MAX_IMAGE_SIDE_PX;
        check(
            "width_px",
            f64::from(spec.width_px),
            side_ok(spec.width_px),
            "must be in 1..=8192",
        )?;
        check(
            "height_px",
            f64::from(spec.height_px),
            side_ok(spec.height_px),
            "must be in 1..=8192",
        )?;
        check("fx_px", spec.fx_px, spec.fx_px > 0.0, "must be > 0")?;
        check("fy_px", spec.fy_px, spec.fy_px > 0.0, "must be > 0")?;
        check("cx_px", spec.cx_px, true, "must be finite")?;
        check("cy_px", spec.cy_px, true, "must be finite")?;
        check(
            "height_m",
            spec.height_m,
            spec.height_m > 0.0,
            "must be > 0 (above the floor)",
        )?;
        check("center_m[0]", spec.center_m[0], true, "must be finite")?;
        check("center_m[1]", spec.center_m[1], true, "must be finite")?;
        check("yaw_rad", spec.yaw_rad, true, "must be finite")?;
        let (s, c) = spec.yaw_rad.sin_cos();
        // Camera x (image u), y (image v), z (optical axis) in world coordinates: a rotation
        // about the vertical of the yaw-0 frame (u = +x, v = -y, axis = -z).
        #[rustfmt::skip]
        let world_to_cam = Matrix3::new(
            c,   s,  0.0,
            s,  -c,  0.0,
            0.0, 0.0, -1.0,
        );
        Ok(Camera {
            width_px: spec.width_px,
            height_px: spec.height_px,
            fx_px: spec.fx_px,
            fy_px: spec.fy_px,
            cx_px: spec.cx_px,
            cy_px: spec.cy_px,
            center_m: Vector3::new(spec.center_m[0], spec.center_m[1], spec.height_m),
            world_to_cam,
        })
    }

    /// Image width, pixels.
    pub fn width_px(&self) -> u32 {
        self.width_px
    }

    /// Image height, pixels.
    pub fn height_px(&self) -> u32 {
        self.height_px
    }

    /// Focal lengths `(fx, fy)`, pixels.
    pub fn focal_px(&self) -> [f64; 2] {
        [self.fx_px, self.fy_px]
    }

    /// Principal point `(cx, cy)`, pixels.
    pub fn principal_point_px(&self) -> [f64; 2] {
        [self.cx_px, self.cy_px]
    }

    /// Optical centre in the world, metres.
    pub fn center_m(&self) -> [f64; 3] {
        self.center_m.into()
    }

    /// Height of the optical centre above the floor, metres.
    pub fn height_m(&self) -> f64 {
        self.center_m.z
    }

    /// The rotation taking world vectors to camera vectors (rows: camera `x`, `y`, `z` axes in
    /// world coordinates).
    pub fn world_to_camera_rotation(&self) -> Matrix3<f64> {
        self.world_to_cam
    }

    /// A world point in the camera frame (`z` = depth along the optical axis), metres.
    pub fn world_to_camera(&self, p_world_m: [f64; 3]) -> [f64; 3] {
        (self.world_to_cam * (Vector3::from(p_world_m) - self.center_m)).into()
    }

    /// A camera-frame point in the world, metres.
    pub fn camera_to_world(&self, p_cam_m: [f64; 3]) -> [f64; 3] {
        (self.world_to_cam.transpose() * Vector3::from(p_cam_m) + self.center_m).into()
    }

    /// The pixel where a world point is imaged, with its depth; `None` for a point at or
    /// behind the optical centre's plane (it is not imaged). Points outside the image still
    /// project (to coordinates outside `0..width`).
    pub fn project(&self, p_world_m: [f64; 3]) -> Option<PixelDepth> {
        let [x, y, z] = self.world_to_camera(p_world_m);
        if z.is_nan() || z <= 0.0 {
            return None;
        }
        Some(PixelDepth {
            u_px: self.fx_px * x / z + self.cx_px,
            v_px: self.fy_px * y / z + self.cy_px,
            depth_m: z,
        })
    }

    /// Whether a continuous pixel coordinate falls on a pixel of the image.
    pub fn in_image(&self, u_px: f64, v_px: f64) -> bool {
        u_px >= -0.5
            && v_px >= -0.5
            && u_px < f64::from(self.width_px) - 0.5
            && v_px < f64::from(self.height_px) - 0.5
    }

    /// The world point imaged at pixel `(u, v)` with z-depth `depth_m`.
    pub fn unproject_depth(&self, u_px: f64, v_px: f64, depth_m: f64) -> [f64; 3] {
        let x = (u_px - self.cx_px) / self.fx_px * depth_m;
        let y = (v_px - self.cy_px) / self.fy_px * depth_m;
        self.camera_to_world([x, y, depth_m])
    }

    /// Where the ray through pixel `(u, v)` meets the horizontal plane `z = plane_z_m`; `None`
    /// when the plane is not in front of the camera.
    pub fn unproject_to_plane(&self, u_px: f64, v_px: f64, plane_z_m: f64) -> Option<[f64; 3]> {
        // The optical axis is vertical, so every point of the plane has the same z-depth.
        let depth_m = self.center_m.z - plane_z_m;
        (depth_m > 0.0 && depth_m.is_finite()).then(|| {
            let mut p = self.unproject_depth(u_px, v_px, depth_m);
            p[2] = plane_z_m; // exact, not up to rounding
            p
        })
    }

    /// Size on the image of one metre at z-depth `depth_m`, pixels per metre (along `u`).
    pub fn px_per_m_at_depth(&self, depth_m: f64) -> f64 {
        self.fx_px / depth_m
    }

    /// The view matrix for the GPU: world to camera frame (OpenCV axes), homogeneous.
    pub fn view_matrix(&self) -> Matrix4<f32> {
        let r = self.world_to_cam;
        let t = -(r * self.center_m);
        #[rustfmt::skip]
        let m = Matrix4::new(
            r[(0, 0)], r[(0, 1)], r[(0, 2)], t.x,
            r[(1, 0)], r[(1, 1)], r[(1, 2)], t.y,
            r[(2, 0)], r[(2, 1)], r[(2, 2)], t.z,
            0.0,       0.0,       0.0,       1.0,
        );
        m.cast::<f32>()
    }

    /// The projection matrix for the GPU: camera frame (OpenCV axes) to wgpu clip space, with
    /// depth `0` at `near_m` and `1` at `far_m` (z-depths, metres).
    ///
    /// Pixel `i` covers framebuffer `[i, i + 1)`, so its centre `i + 0.5` must be `u = i`:
    /// hence the half-pixel shifts. Clip `y` points up while `v` points down.
    pub fn projection_matrix(&self, near_m: f64, far_m: f64) -> Matrix4<f32> {
        let (w, h) = (f64::from(self.width_px), f64::from(self.height_px));
        let a = far_m / (far_m - near_m);
        let b = -far_m * near_m / (far_m - near_m);
        #[rustfmt::skip]
        let m = Matrix4::new(
            2.0 * self.fx_px / w, 0.0,                   2.0 * (self.cx_px + 0.5) / w - 1.0, 0.0,
            0.0,                  -2.0 * self.fy_px / h, 1.0 - 2.0 * (self.cy_px + 0.5) / h, 0.0,
            0.0,                  0.0,                   a,                                  b,
            0.0,                  0.0,                   1.0,                                0.0,
        );
        m.cast::<f32>()
    }

    /// The depth-buffer value (wgpu NDC `z`) of a z-depth under
    /// [`projection_matrix`](Self::projection_matrix)`(near_m, far_m)`.
    pub fn ndc_depth(depth_m: f64, near_m: f64, far_m: f64) -> f64 {
        far_m / (far_m - near_m) * (1.0 - near_m / depth_m)
    }

    /// A world point through `view` then `projection`, as the GPU sees it: returns NDC.
    pub fn ndc_of(&self, p_world_m: [f64; 3], near_m: f64, far_m: f64) -> Option<[f64; 3]> {
        let vp = (self.projection_matrix(near_m, far_m) * self.view_matrix()).cast::<f64>();
        let c = vp * Point3::from(p_world_m).to_homogeneous();
        (c.w > 0.0).then(|| [c.x / c.w, c.y / c.w, c.z / c.w])
    }
}
