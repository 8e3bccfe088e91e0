// Pass 3 (only when the static layer changes): light every pixel once. The surface pass says
// whether sand or the rasterised box/table is what the camera sees. Sand is shaded with the
// normal of the reconstructed surface, darkened a little where it bridges gaps between grains
// (its cavity term); everything gets the oblique key light with cast shadows, ambient light
// darkened by the surroundings, and the large-scale luminance field of the real camera.

@group(1) @binding(0) var grain_packed: texture_2d<f32>;
@group(1) @binding(1) var geo_albedo: texture_2d<f32>;
@group(1) @binding(2) var geo_normal: texture_2d<f32>;
@group(1) @binding(3) var relief_tex: texture_2d<f32>;
@group(1) @binding(4) var relief_sampler: sampler;

@fragment
fn fs_shade(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let px = pixel_index(frag);
    // Alpha 0: no grain here (the splat merged the box and table in front).
    let p = textureLoad(grain_packed, px, 0);
    // Relief texel centres sit at the centres of their blocks: sample at the same place in
    // normalised coordinates.
    let uv = frag.xy / (g.relief.xy * g.relief.z);
    let relief = textureSampleLevel(relief_tex, relief_sampler, uv, 0.0);

    var albedo: vec3<f32>;
    var n: vec3<f32>;
    var grain_occ = 0.0;
    if (p.a > 0.0) {
        let nxy = p.rg * 2.0 - 1.0;
        n = vec3<f32>(nxy, sqrt(max(0.0, 1.0 - dot(nxy, nxy))));
        grain_occ = p.b;
        albedo = g.sand_rgb.rgb * (1.0 + g.sand_rgb.w * (p.a * 2.0 - 1.0));
    } else {
        albedo = textureLoad(geo_albedo, px, 0).rgb;
        n = normalize(textureLoad(geo_normal, px, 0).xyz * 2.0 - 1.0);
    }
    let ambient = g.light_dir.w * (1.0 - g.occlusion.x * grain_occ) * (1.0 - g.occlusion.y * relief.r);
    let direct = key_light(n) * (1.0 - g.light.y * relief.g) * (1.0 - 0.5 * g.occlusion.x * grain_occ);
    return vec4<f32>(albedo * (ambient + direct) * falloff(vec2<f32>(px)), 1.0);
}
