// Pass 5 (every frame, only when camera effects are on): the optics' blur, exposure and
// white-balance gains and sensor noise, seeded.

// PCG-style integer hash (Jarzynski & Olano 2020): deterministic and well mixed.
fn pcg3d(v_in: vec3<u32>) -> vec3<u32> {
    var v = v_in * 1664525u + 1013904223u;
    v.x += v.y * v.z;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v = v ^ (v >> vec3<u32>(16u));
    v.x += v.y * v.z;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    return v;
}

@group(1) @binding(0) var fx_colour: texture_2d<f32>;

@fragment
fn fs_effects(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let px = pixel_index(frag);
    let last = vec2<i32>(g.image.xy) - vec2<i32>(1);
    var sum = vec3<f32>(0.0);
    for (var dv = -1; dv <= 1; dv++) {
        for (var du = -1; du <= 1; du++) {
            let k = abs(du) + abs(dv);
            let wgt = select(select(g.blur.z, g.blur.y, k == 1), g.blur.x, k == 0);
            let q = clamp(px + vec2<i32>(du, dv), vec2<i32>(0), last);
            sum += wgt * textureLoad(fx_colour, q, 0).rgb;
        }
    }
    var out = sum * g.gains.rgb;
    if (g.seeds.w != 0u) {
        // Gaussian noise per channel from two hashes per pixel (Box-Muller), drawn from the
        // seed and the frame index.
        let p = vec2<u32>(px);
        let a = pcg3d(vec3<u32>(p.x, p.y, g.seeds.z ^ g.seeds.x));
        let b = pcg3d(vec3<u32>(p.y ^ g.seeds.y, p.x, g.seeds.z + 0x9e3779b9u));
        let u1 = (vec3<f32>(a >> vec3<u32>(8u)) + 0.5) / 16777216.0;
        let u2 = vec3<f32>(b >> vec3<u32>(8u)) / 16777216.0;
        out += sqrt(-2.0 * log(u1)) * cos(6.2831853 * u2) * g.gains.w;
    }
    return vec4<f32>(clamp(out, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
}
