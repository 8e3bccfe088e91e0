// Pass 2 (only when the static layer changes), at an eighth of the resolution in each axis:
// the relief terms that vary over several grains. Per texel: occlusion by the surroundings
// (grooves, footprints, the foot of piles and walls), the key light's cast shadow (a march
// towards the light over the heightfield), and the slope of the surface (the shape of
// piles). The optical axis is vertical, so the height of the surface seen at a pixel is the
// camera height minus its z-depth. The shading pass samples this texture bilinearly.

// The surface seen at each pixel (nearest of grains and box), merged by the splat.
@group(1) @binding(0) var surface_depth: texture_2d<f32>;

fn depth_at(px: vec2<i32>) -> f32 {
    let size = vec2<i32>(g.image.xy);
    let q = clamp(px, vec2<i32>(0), size - vec2<i32>(1));
    return textureLoad(surface_depth, q, 0).x;
}

fn height_at(px: vec2<i32>) -> f32 {
    return g.occlusion.w - depth_at(px);
}

// The top of the grains near `px`: the highest of three taps a grain radius apart, so the
// gaps between grains do not read as slopes.
fn envelope_at(px: vec2<i32>, r_px: i32) -> f32 {
    let a = height_at(px);
    let b = height_at(px + vec2<i32>(r_px, 0));
    let c = height_at(px + vec2<i32>(0, r_px));
    return max(a, max(b, c));
}

const RING: array<vec2<f32>, 8> = array<vec2<f32>, 8>(
    vec2<f32>(0.924, 0.383), vec2<f32>(0.383, 0.924), vec2<f32>(-0.383, 0.924), vec2<f32>(-0.924, 0.383),
    vec2<f32>(-0.924, -0.383), vec2<f32>(-0.383, -0.924), vec2<f32>(0.383, -0.924), vec2<f32>(0.924, -0.383),
);

@fragment
fn fs_relief(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    // The full-resolution pixel at the centre of this texel's block.
    let step = i32(g.relief.z);
    let px = pixel_index(frag) * step + vec2<i32>(step / 2);
    let d = depth_at(px);
    let px_per_m = g.intrinsics.x / d;
    let r_m = g.occlusion.z;
    let r_px = r_m * px_per_m;
    let e = max(1, i32(round(r_px)));
    // Everything here is about the surface a few grains wide: the envelope of grain tops.
    let h = envelope_at(px, e);

    // Two rings of 8 samples. The near one gives the slope (a least-squares plane through
    // its samples) and, with the far one, the occlusion by the surroundings: how far they
    // rise above this point per metre of distance.
    let near_px = max(3.0, 3.0 * r_px);
    let far_px = max(6.0, 7.0 * r_px);
    var grad = vec2<f32>(0.0);
    var occ = 0.0;
    for (var k = 0; k < 8; k++) {
        let hn = envelope_at(px + vec2<i32>(round(RING[k] * near_px)), e) - h;
        // The far ring is wide enough that single taps are representative.
        let hf = height_at(px + vec2<i32>(round(RING[k] * far_px))) - h;
        grad += hn * RING[k];
        occ += clamp(hn / (near_px / px_per_m), 0.0, 1.0) + clamp(hf / (far_px / px_per_m), 0.0, 1.0);
    }
    // Slope along image u and v, rise per metre.
    let s = clamp(grad / (4.0 * near_px / px_per_m), vec2<f32>(-2.0), vec2<f32>(2.0));
    occ = occ / 16.0;

    // Cast shadow: anything rising above the ray towards the light by half a grain or more.
    let l = g.light_dir.xyz;
    let l_h = normalize(l.xy);
    let tan_e = l.z / length(l.xy);
    var p = world_at(vec2<f32>(px), d);
    p.z = h;
    var shadow = 0.0;
    for (var j = 1; j <= 8; j++) {
        let dist = r_m * 1.2 * pow(f32(j), 1.5);
        let q = p + vec3<f32>(l_h * dist, dist * tan_e);
        let qpx = pixel_of(q);
        if (qpx.x < 0.0 || qpx.y < 0.0 || qpx.x > g.image.x - 1.0 || qpx.y > g.image.y - 1.0) {
            break;
        }
        let hq = height_at(vec2<i32>(round(qpx.xy)));
        shadow = max(shadow, clamp((hq - q.z) / (0.5 * r_m), 0.0, 1.0));
    }
    return vec4<f32>(occ, shadow, 0.5 + s.x / 4.0, 0.5 + s.y / 4.0);
}
