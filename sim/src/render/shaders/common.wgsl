// Shared by every pass: the per-frame uniforms, the full-screen triangle, the geometry vertex
// shader, and the camera model. Prepended to each pass's own source.

struct Globals {
    // World -> wgpu clip space (see `Camera::projection_matrix`).
    view_proj: mat4x4<f32>,
    // World -> camera frame (OpenCV axes: x along u, y along v, z along the optical axis).
    view: mat4x4<f32>,
    // Camera frame -> world.
    cam_to_world: mat4x4<f32>,
    // fx, fy, cx, cy (pixels).
    intrinsics: vec4<f32>,
    // width, height (pixels), near, far (z-depths, metres).
    image: vec4<f32>,
    // xyz: unit vector towards the key light (world); w: ambient fraction.
    light_dir: vec4<f32>,
    // x: key gain (a flat unoccluded surface gets exactly its albedo), y: shadow strength,
    // z, w: unused.
    light: vec4<f32>,
    // x: cavity occlusion, y: relief occlusion, z: grain radius (m), w: camera height (m).
    occlusion: vec4<f32>,
    // rgb: sand colour of a grain of albedo 1; w: albedo contrast.
    sand_rgb: vec4<f32>,
    // xy: world direction of image u; zw: world direction of image v.
    image_axes: vec4<f32>,
    // xy: size of the relief texture (pixels); z: full-resolution pixels per relief texel.
    relief: vec4<f32>,
    // The luminance field's log coefficients of x, y, x^2, x y (`Lighting::falloff_log`).
    falloff_a: vec4<f32>,
    // x: coefficient of y^2; y, z: image centre (pixels); w: 1 / half the image width.
    falloff_b: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;

// Z-depth written where no grain is seen (f32::MAX); anything above this is empty.
const EMPTY_DEPTH: f32 = 1.0e30;

// Depth-buffer value of a z-depth, matching the projection matrix's third row.
fn ndc_depth(depth_m: f32) -> f32 {
    let near = g.image.z;
    let far = g.image.w;
    return far / (far - near) * (1.0 - near / depth_m);
}

// The world point seen at pixel `uv` (continuous, pixel centres at integers) at z-depth `d`.
fn world_at(uv: vec2<f32>, d: f32) -> vec3<f32> {
    let x = (uv.x - g.intrinsics.z) / g.intrinsics.x * d;
    let y = (uv.y - g.intrinsics.w) / g.intrinsics.y * d;
    return (g.cam_to_world * vec4<f32>(x, y, d, 1.0)).xyz;
}

// Pixel coordinates (u, v) of a world point, and its z-depth.
fn pixel_of(p: vec3<f32>) -> vec3<f32> {
    let c = (g.view * vec4<f32>(p, 1.0)).xyz;
    return vec3<f32>(
        g.intrinsics.x * c.x / c.z + g.intrinsics.z,
        g.intrinsics.y * c.y / c.z + g.intrinsics.w,
        c.z,
    );
}

// Framebuffer coordinate (pixel centre at i + 0.5) to the pixel index.
fn pixel_index(frag: vec4<f32>) -> vec2<i32> {
    return vec2<i32>(floor(frag.xy));
}

// Full-screen triangle: three vertices covering the viewport.
@vertex
fn vs_fullscreen(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let x = f32(i32(i & 1u) * 4 - 1);
    let y = f32(i32(i >> 1u) * 4 - 1);
    return vec4<f32>(x, y, 0.0, 1.0);
}

struct GeometryOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) albedo: vec3<f32>,
    // The camera-frame z (z-depth), interpolated perspective-correctly: exact on planes.
    @location(2) depth_m: f32,
};

@vertex
fn vs_geometry(
    @location(0) position_m: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) albedo: vec3<f32>,
) -> GeometryOut {
    var out: GeometryOut;
    out.clip = g.view_proj * vec4<f32>(position_m, 1.0);
    out.normal = normal;
    out.albedo = albedo;
    out.depth_m = (g.view * vec4<f32>(position_m, 1.0)).z;
    return out;
}

// Diffuse light of the key on a surface with normal `n`, before shadows and occlusion.
fn key_light(n: vec3<f32>) -> f32 {
    return g.light.x * max(dot(n, g.light_dir.xyz), 0.0);
}

// The large-scale luminance field at pixel `uv` (light falloff and vignetting), 1 at the
// image centre.
fn falloff(uv: vec2<f32>) -> f32 {
    let p = (uv - g.falloff_b.yz) * g.falloff_b.w;
    let a = g.falloff_a;
    return exp(a.x * p.x + a.y * p.y + a.z * p.x * p.x + a.w * p.x * p.y + g.falloff_b.x * p.y * p.y);
}
