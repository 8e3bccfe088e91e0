// Pass 4 (every frame): the tool over the copied static layer, tested against its depth.

@group(1) @binding(0) var s_depth: texture_2d<f32>;

struct ToolOut {
    @location(0) colour: vec4<f32>,
    @location(1) depth_m: f32,
};

@fragment
fn fs_tool(in: GeometryOut) -> ToolOut {
    let px = pixel_index(in.clip);
    // Hidden behind the sand, a wall or the floor (the tool pushing into the sand).
    if (in.depth_m >= textureLoad(s_depth, px, 0).x) {
        discard;
    }
    let n = normalize(in.normal);
    // No luminance field: it was fitted on the sand's plane, and the tip's colour was
    // calibrated on the real tool as it stands at home.
    let lit = in.albedo * (g.light_dir.w + key_light(n));
    var out: ToolOut;
    out.colour = vec4<f32>(clamp(lit, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
    out.depth_m = in.depth_m;
    return out;
}
