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
    // The blur: the centre and its 4 neighbours (a Gaussian of sigma <= 0.7 px puts under 2 %
    // on the corners; their weight goes to the edges).
    var sum = g.blur.x * textureLoad(fx_colour, px, 0).rgb;
    if (g.blur.y > 0.0) {
        let n = textureLoad(fx_colour, clamp(px + vec2<i32>(1, 0), vec2<i32>(0), last), 0).rgb
            + textureLoad(fx_colour, clamp(px - vec2<i32>(1, 0), vec2<i32>(0), last), 0).rgb
            + textureLoad(fx_colour, clamp(px + vec2<i32>(0, 1), vec2<i32>(0), last), 0).rgb
            + textureLoad(fx_colour, clamp(px - vec2<i32>(0, 1), vec2<i32>(0), last), 0).rgb;
        sum += g.blur.y * n;
    }
    var out = sum * g.gains.rgb;
    if (g.seeds.w != 0u) {
        // Gaussian-like noise per channel, drawn from the seed and the frame index: the sum of
        // the four bytes of one 32-bit hash (Irwin-Hall, n = 4: mean 510, std 147.8) is
        // close to normal and needs no transcendental function.
        let h = pcg3d(vec3<u32>(vec2<u32>(px) ^ vec2<u32>(g.seeds.x, g.seeds.y), g.seeds.z));
        let bytes = (h & vec3<u32>(255u)) + ((h >> vec3<u32>(8u)) & vec3<u32>(255u))
            + ((h >> vec3<u32>(16u)) & vec3<u32>(255u)) + (h >> vec3<u32>(24u));
        out += (vec3<f32>(bytes) - 510.0) / 147.8 * g.gains.w;
    }
    return vec4<f32>(clamp(out, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
}
