// Pass 1 (only when the box changed or the sand was re-splatted): rasterise the floor, walls
// and table into a small G-buffer (albedo, normal, z-depth). The grains come from the CPU
// splat and are merged with it per pixel by the later passes.

struct GBufferOut {
    @location(0) albedo: vec4<f32>,
    // xyz: world normal * 0.5 + 0.5.
    @location(1) normal: vec4<f32>,
    // z-depth, metres.
    @location(2) depth_m: f32,
};

@fragment
fn fs_geometry(in: GeometryOut) -> GBufferOut {
    var out: GBufferOut;
    out.albedo = vec4<f32>(in.albedo, 1.0);
    out.normal = vec4<f32>(normalize(in.normal) * 0.5 + 0.5, 1.0);
    out.depth_m = in.depth_m;
    return out;
}
