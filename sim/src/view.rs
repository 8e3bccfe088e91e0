//! What the camera can see, as plain data: the contract between the physics world and the
//! renderer. No Rapier types cross it, so the renderer can be tested on hand-made views.
//!
//! World frame: metres, `z` up, the sandbox floor's top face at `z = 0`, centred on the origin.

/// The grains, as the renderer needs them.
#[derive(Debug, Clone, Copy)]
pub struct GrainsView<'a> {
    /// Grain centres, world metres.
    pub centers_m: &'a [[f32; 3]],
    /// Radius shared by all grains, metres.
    pub radius_m: f32,
    /// Per-grain albedo multiplier (around 1.0; seeded by the world so it is stable over time).
    /// Same length as `centers_m`.
    pub albedo: &'a [f32],
    /// Whether each grain lies in loose, uncompacted sand (crumbly, like sand poured or
    /// broken up; the renderer draws its crumbs) rather than settled or pressed sand. A tap
    /// presses the grains under the tool's face. Empty: no grain is loose; otherwise the same
    /// length as `centers_m`.
    pub loose: &'a [bool],
}

/// The sandbox: floor and four walls around `[-x/2, x/2] x [-y/2, y/2]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SandboxView {
    /// Inner floor size along `x` and `y`, metres.
    pub inner_size_m: [f32; 2],
    /// Wall height above the floor, metres.
    pub wall_height_m: f32,
    /// Wall thickness, metres.
    pub wall_thickness_m: f32,
}

/// Which part of the tool a box belongs to (the renderer colours them differently).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ToolPart {
    /// The bright blue tip the vision pipeline tracks.
    Tip,
    /// The dark handle.
    Handle,
}

/// One oriented box of the tool.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolBox {
    /// Box centre, world metres.
    pub center_m: [f32; 3],
    /// Half extents along the box's own axes, metres.
    pub half_extents_m: [f32; 3],
    /// Orientation as a unit quaternion `[x, y, z, w]` (box axes to world).
    pub rotation_xyzw: [f32; 4],
    /// Tip or handle.
    pub part: ToolPart,
}

/// Everything the top-down camera sees at one instant.
#[derive(Debug, Clone)]
pub struct SceneView<'a> {
    /// The sand.
    pub grains: GrainsView<'a>,
    /// The box.
    pub sandbox: SandboxView,
    /// The tool's boxes (empty when there is no tool in the scene).
    pub tool: Vec<ToolBox>,
}
