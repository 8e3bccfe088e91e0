//! Triangle meshes of the rigid things: sandbox floor and walls, the table around it, the
//! tool's boxes. Flat-shaded (one normal per face), coloured per vertex.

use super::config::Appearance;
use crate::view::{SandboxView, ToolBox, ToolPart};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// One vertex as the GPU reads it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct Vertex {
    pub position_m: [f32; 3],
    pub normal: [f32; 3],
    pub albedo_rgb: [f32; 3],
}

impl Vertex {
    pub const ATTRIBUTES: [wgpu::VertexAttribute; 3] =
        wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x3];

    pub fn layout() -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: size_of::<Vertex>() as wgpu::BufferAddress,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &Self::ATTRIBUTES,
        }
    }
}

/// Appends a box (12 triangles) centred at `center` with half extents `half` along the
/// columns of the rotation `rot`.
fn push_box(
    out: &mut Vec<Vertex>,
    center: Vector3<f32>,
    half: Vector3<f32>,
    rot: &UnitQuaternion<f32>,
    albedo_rgb: [f32; 3],
) {
    let axes = [
        rot * Vector3::x() * half.x,
        rot * Vector3::y() * half.y,
        rot * Vector3::z() * half.z,
    ];
    for (k, sign) in [
        (0, 1.0f32),
        (0, -1.0),
        (1, 1.0),
        (1, -1.0),
        (2, 1.0),
        (2, -1.0),
    ] {
        let n = axes[k] * sign;
        let (a, b) = (axes[(k + 1) % 3], axes[(k + 2) % 3]);
        let c = center + n;
        let corners = [c - a - b, c + a - b, c + a + b, c - a + b];
        let normal = n.normalize();
        for i in [0, 1, 2, 0, 2, 3] {
            out.push(Vertex {
                position_m: corners[i].into(),
                normal: normal.into(),
                albedo_rgb,
            });
        }
    }
}

/// Appends an upward-facing horizontal rectangle at height `z`.
fn push_quad_up(out: &mut Vec<Vertex>, x: [f32; 2], y: [f32; 2], z: f32, albedo_rgb: [f32; 3]) {
    let corners = [[x[0], y[0]], [x[1], y[0]], [x[1], y[1]], [x[0], y[1]]];
    for i in [0, 1, 2, 0, 2, 3] {
        out.push(Vertex {
            position_m: [corners[i][0], corners[i][1], z],
            normal: [0.0, 0.0, 1.0],
            albedo_rgb,
        });
    }
}

/// The static scene: the table (a wide plane `table_half_size_m` around the origin, a little
/// below the floor), the floor's top face and the four walls.
pub(crate) fn sandbox_mesh(
    sb: &SandboxView,
    look: &Appearance,
    table_half_size_m: f32,
) -> Vec<Vertex> {
    let mut out = Vec::with_capacity(6 + 6 + 4 * 36);
    let s = table_half_size_m;
    let (hx, hy) = (sb.inner_size_m[0] / 2.0, sb.inner_size_m[1] / 2.0);
    let (t, h) = (sb.wall_thickness_m, sb.wall_height_m);
    push_quad_up(
        &mut out,
        [-s, s],
        [-s, s],
        -look.table_drop_m,
        look.table_rgb,
    );
    // The floor slab's top, out to the walls' outer faces (hidden under them but closes gaps).
    push_quad_up(
        &mut out,
        [-hx - t, hx + t],
        [-hy - t, hy + t],
        0.0,
        look.floor_rgb,
    );
    let id = UnitQuaternion::identity();
    // Walls stand on the table so no gap shows between them and the floor slab.
    let zc = (h - look.table_drop_m) / 2.0;
    let hz = (h + look.table_drop_m) / 2.0;
    for sx in [-1.0f32, 1.0] {
        let c = Vector3::new(sx * (hx + t / 2.0), 0.0, zc);
        push_box(
            &mut out,
            c,
            Vector3::new(t / 2.0, hy + t, hz),
            &id,
            look.wall_rgb,
        );
    }
    for sy in [-1.0f32, 1.0] {
        let c = Vector3::new(0.0, sy * (hy + t / 2.0), zc);
        push_box(
            &mut out,
            c,
            Vector3::new(hx, t / 2.0, hz),
            &id,
            look.wall_rgb,
        );
    }
    out
}

/// The tool's boxes, appended to `out`.
pub(crate) fn tool_mesh(out: &mut Vec<Vertex>, tool: &[ToolBox], look: &Appearance) {
    for b in tool {
        let [x, y, z, w] = b.rotation_xyzw;
        let rot = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let albedo = match b.part {
            ToolPart::Tip => look.tip_rgb,
            ToolPart::Handle => look.handle_rgb,
        };
        push_box(
            out,
            b.center_m.into(),
            b.half_extents_m.into(),
            &rot,
            albedo,
        );
    }
}
