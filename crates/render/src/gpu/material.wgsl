// Materials of the GPU backend: crate::material's shading written again in WGSL (simplex noise
// and its fractal sums, the procedural rock and fines looks, triplanar image textures, texture
// mixing of fines, dust, lodged fines, wetness, bump and fracture relief), with the same
// constants and the same order of operations, so a material looks the same on both devices.
// Prepended to trace.wgsl.

struct Material {
    coarse: vec4u, // kind (0 constant, 1 procedural, 2 image), look or texture index
    fine: vec4u,
    coarse_value: vec4f, // constant albedo (rgb) or image tile size (w)
    fine_value: vec4f,
    tint: vec4f, // rgb; w = Oren-Nayar sigma
    coat_tint: vec4f, // rgb; w = bump
    p0: vec4f, // mix_r, inv_feature, dust, wet
    p1: vec4f, // relief, inv_relief, gap_fill, fines_level
    p2: vec4f, // inv_gap_band
}

struct Texture {
    offset: u32, // into texels, 3 floats per texel
    width: u32,
    height: u32,
    _pad: u32,
}

@group(0) @binding(11) var<storage, read> textures: array<Texture>;
@group(0) @binding(12) var<storage, read> texels: array<f32>;

var<private> GRADIENTS: array<vec3f, 32> = array<vec3f, 32>(
    vec3f(0.248039, 0.000000, 0.968750),
    vec3f(-0.311717, -0.285558, 0.906250),
    vec3f(0.046925, 0.534681, 0.843750),
    vec3f(0.379799, -0.495380, 0.781250),
    vec3f(-0.684640, 0.121103, 0.718750),
    vec3f(0.636650, 0.404985, 0.656250),
    vec3f(-0.208890, -0.777062, 0.593750),
    vec3f(-0.390487, 0.751860, 0.531250),
    vec3f(0.829732, -0.303017, 0.468750),
    vec3f(-0.844632, -0.348652, 0.406250),
    vec3f(0.398017, 0.850540, 0.343750),
    vec3f(0.287203, -0.915649, 0.281250),
    vec3f(-0.844257, 0.489264, 0.218750),
    vec3f(0.964680, 0.212082, 0.156250),
    vec3f(-0.572596, -0.814459, 0.093750),
    vec3f(-0.128448, 0.991224, 0.031250),
    vec3f(0.764276, -0.644132, -0.031250),
    vec3f(-0.994746, -0.041136, -0.093750),
    vec3f(0.700123, 0.696716, -0.156250),
    vec3f(-0.045073, -0.974739, -0.218750),
    vec3f(-0.614847, 0.736792, -0.281250),
    vec3f(0.930675, -0.125221, -0.343750),
    vec3f(-0.750069, -0.521879, -0.406250),
    vec3f(0.193875, 0.861792, -0.468750),
    vec3f(0.421219, -0.735084, -0.531250),
    vec3f(-0.766584, 0.244561, -0.593750),
    vec3f(0.684968, 0.316473, -0.656250),
    vec3f(-0.268416, -0.641367, -0.718750),
    vec3f(-0.211268, 0.587379, -0.781250),
    vec3f(0.475113, -0.249706, -0.843750),
    vec3f(-0.408779, -0.107753, -0.906250),
    vec3f(0.134149, 0.208632, -0.968750),
);

// noise::ROTATION (columns).
const ROTATION = mat3x3f(
    vec3f(0.703424, -0.1300051, -0.6987799),
    vec3f(0.4163543, 0.8721655, 0.2568587),
    vec3f(0.5760588, -0.4716206, 0.6676304),
);
const NOISE_SCALE: f32 = 105.0;

fn hash3(x: i32, y: i32, z: i32, seed: u32) -> u32 {
    var h = seed ^ 0x9e3779b9u;
    h ^= bitcast<u32>(x) * 0x8da6b343u;
    h ^= bitcast<u32>(y) * 0xd8163841u;
    h ^= bitcast<u32>(z) * 0xcb1ab31fu;
    h ^= h >> 16u;
    h *= 0x7feb352du;
    h ^= h >> 15u;
    h *= 0x846ca68bu;
    return h ^ (h >> 16u);
}

fn gradient(x: i32, y: i32, z: i32, seed: u32) -> vec3f {
    return GRADIENTS[hash3(x, y, z, seed) >> 27u];
}

fn direction(seed: u32) -> vec3f {
    return gradient(0, 0, 0, seed ^ 0x51ed270bu);
}

// Simplex noise value (xyz unused) and gradient: (value, gradient) as vec4 (w = value).
fn simplex_grad(p: vec3f, seed: u32) -> vec4f {
    let F3 = 1.0 / 3.0;
    let G3 = 1.0 / 6.0;
    let s = (p.x + p.y + p.z) * F3;
    let cell = floor(p + vec3f(s));
    let t = (cell.x + cell.y + cell.z) * G3;
    let d0 = p - (cell - vec3f(t));
    var o1 = vec3i(0, 1, 0);
    var o2 = vec3i(1, 1, 0);
    if d0.x >= d0.y {
        if d0.y >= d0.z {
            o1 = vec3i(1, 0, 0);
            o2 = vec3i(1, 1, 0);
        } else if d0.x >= d0.z {
            o1 = vec3i(1, 0, 0);
            o2 = vec3i(1, 0, 1);
        } else {
            o1 = vec3i(0, 0, 1);
            o2 = vec3i(1, 0, 1);
        }
    } else if d0.y < d0.z {
        o1 = vec3i(0, 0, 1);
        o2 = vec3i(0, 1, 1);
    } else if d0.x < d0.z {
        o1 = vec3i(0, 1, 0);
        o2 = vec3i(0, 1, 1);
    }
    let c = vec3i(i32(cell.x), i32(cell.y), i32(cell.z));
    var offs = array<vec3i, 4>(vec3i(0), o1, o2, vec3i(1));
    var ds = array<vec3f, 4>(
        d0,
        d0 - vec3f(o1) + vec3f(G3),
        d0 - vec3f(o2) + vec3f(2.0 * G3),
        d0 - vec3f(1.0 - 3.0 * G3),
    );
    var n = 0.0;
    var g = vec3f(0.0);
    for (var k = 0; k < 4; k++) {
        let d = ds[k];
        let tt = 0.5 - dot(d, d);
        if tt > 0.0 {
            let o = offs[k];
            let gr = gradient(c.x + o.x, c.y + o.y, c.z + o.z, seed);
            let gd = dot(gr, d);
            let t2 = tt * tt;
            let t4 = t2 * t2;
            n += t4 * gd;
            g += gr * t4 - d * (8.0 * tt * t2 * gd);
        }
    }
    return vec4f(g * NOISE_SCALE, NOISE_SCALE * n);
}

fn noise(p: vec3f, seed: u32) -> f32 {
    return clamp(0.5 + 0.5 * simplex_grad(ROTATION * p, seed).w, 0.0, 0.999999);
}

fn fbm(p: vec3f, octaves: u32, seed: u32) -> f32 {
    var sum = 0.0;
    var amp = 1.0;
    var norm = 0.0;
    var q = ROTATION * p;
    for (var k = 0u; k < octaves; k++) {
        sum += amp * simplex_grad(q, seed + k * 1013u).w;
        norm += amp;
        amp *= 0.5;
        q = ROTATION * q * 2.03;
    }
    return clamp(0.5 + 0.5 * sum / norm, 0.0, 0.999999);
}

fn fbm_grad(p: vec3f, octaves: u32, seed: u32) -> vec3f {
    var g = vec3f(0.0);
    var amp = 1.0;
    var norm = 0.0;
    var freq = 1.0;
    var q = ROTATION * p;
    var back = transpose(ROTATION);
    for (var k = 0u; k < octaves; k++) {
        let gs = simplex_grad(q, seed + k * 1013u).xyz;
        g += back * gs * (amp * freq);
        norm += amp;
        amp *= 0.5;
        freq *= 2.03;
        q = ROTATION * q * 2.03;
        back = back * transpose(ROTATION);
    }
    return g * (0.5 / norm);
}

fn ridged_grad(p: vec3f, octaves: u32, seed: u32) -> vec3f {
    var g = vec3f(0.0);
    var amp = 1.0;
    var norm = 0.0;
    var freq = 1.0;
    var q = ROTATION * p;
    var back = transpose(ROTATION);
    for (var k = 0u; k < octaves; k++) {
        let sg = simplex_grad(q, seed + k * 7919u);
        let sgn = select(-1.0, 1.0, sg.w >= 0.0);
        g -= back * sg.xyz * (amp * freq * sgn);
        norm += amp;
        amp *= 0.5;
        freq *= 2.03;
        q = ROTATION * q * 2.03;
        back = back * transpose(ROTATION);
    }
    return g / norm;
}

fn mix3(a: vec3f, b: vec3f, t: f32) -> vec3f {
    return a + (b - a) * clamp(t, 0.0, 1.0);
}

fn smoothstep_(e0: f32, e1: f32, x: f32) -> f32 {
    let t = clamp((x - e0) / (e1 - e0), 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}

fn fines_look(p: vec3f, seed: u32, base: vec3f) -> vec3f {
    let patches = fbm(p * 0.25, 3u, seed);
    let grain = noise(p * 8.0, seed ^ 101u);
    return base * (0.7 + 0.45 * patches) * (0.8 + 0.4 * grain);
}

// RockLook::albedo, by the look's declaration index.
fn rock_albedo(look: u32, p: vec3f, seed: u32) -> vec3f {
    switch look {
        case 0u: { // limestone
            let base = vec3f(0.60, 0.58, 0.53);
            let m = fbm(p * 0.5, 3u, seed);
            let speck = smoothstep_(0.82, 0.9, noise(p * 6.0, seed ^ 77u));
            return mix3(base * (0.8 + 0.35 * m), vec3f(0.33, 0.32, 0.30), 0.6 * speck);
        }
        case 1u: { // quartzite
            let base = vec3f(0.28, 0.10, 0.075);
            let m = fbm(p * 0.7, 3u, seed);
            let band = abs(sin(dot(p, direction(seed)) * 1.5 + 5.0 * fbm(p * 0.3, 2u, seed ^ 5u)));
            let vein = smoothstep_(0.93, 0.99, 1.0 - band);
            return mix3(base * (0.75 + 0.5 * m), vec3f(0.55, 0.36, 0.30), vein);
        }
        case 2u: { // basalt
            let base = vec3f(0.075, 0.075, 0.08);
            let m = fbm(p * 2.0, 3u, seed);
            let speck = smoothstep_(0.86, 0.94, noise(p * 4.5, seed ^ 11u));
            return mix3(base * (0.75 + 0.5 * m), vec3f(0.28, 0.28, 0.27), 0.7 * speck);
        }
        case 3u: { // granite
            let n = noise(p * 5.0, seed);
            let n2 = noise(p * 5.0 + vec3f(17.3), seed ^ 3u);
            let grey = vec3f(0.32, 0.31, 0.30) * (0.85 + 0.3 * fbm(p, 2u, seed ^ 9u));
            let c = mix3(grey, vec3f(0.04, 0.04, 0.04), smoothstep_(0.28, 0.2, n));
            let c2 = mix3(c, vec3f(0.66, 0.63, 0.60), smoothstep_(0.75, 0.85, n2));
            return mix3(c2, vec3f(0.45, 0.33, 0.30), 0.5 * smoothstep_(0.8, 0.9, n));
        }
        case 4u: { // dolomite
            let base = vec3f(0.46, 0.43, 0.37);
            let m = fbm(p * 0.8, 3u, seed);
            let pit = smoothstep_(0.84, 0.92, noise(p * 4.0, seed ^ 31u));
            return mix3(base * (0.8 + 0.4 * m), vec3f(0.22, 0.21, 0.19), 0.7 * pit);
        }
        case 5u: { // greywacke
            let base = vec3f(0.135, 0.135, 0.13);
            let m = fbm(p * 1.5, 3u, seed);
            let speck = smoothstep_(0.85, 0.93, noise(p * 4.5, seed ^ 13u));
            return mix3(base * (0.75 + 0.5 * m), vec3f(0.36, 0.36, 0.33), 0.6 * speck);
        }
        case 6u: { // pink granite
            let n = noise(p * 3.5, seed);
            let n2 = noise(p * 3.5 + vec3f(17.3), seed ^ 3u);
            let pink = vec3f(0.42, 0.29, 0.25) * (0.85 + 0.3 * fbm(p, 2u, seed ^ 9u));
            let c = mix3(pink, vec3f(0.05, 0.05, 0.05), smoothstep_(0.2, 0.12, n));
            return mix3(c, vec3f(0.62, 0.60, 0.57), smoothstep_(0.8, 0.88, n2));
        }
        case 7u: { // gneiss
            let base = vec3f(0.27, 0.27, 0.26);
            let band = sin(dot(p, direction(seed ^ 0x9eu)) * 2.2 + 3.0 * fbm(p * 0.4, 2u, seed ^ 7u));
            let grain = noise(p * 3.0, seed ^ 21u);
            return base * (0.93 + 0.1 * band) * (0.82 + 0.36 * grain);
        }
        case 8u: {
            return fines_look(p, seed, vec3f(0.20, 0.14, 0.09));
        }
        case 9u: {
            return fines_look(p, seed, vec3f(0.40, 0.38, 0.35));
        }
        case 10u: {
            return fines_look(p, seed, vec3f(0.42, 0.28, 0.16));
        }
        default: {
            return fines_look(p, seed, vec3f(0.55, 0.46, 0.33));
        }
    }
}

fn wrap01(x: f32) -> f32 {
    return x - floor(x);
}

fn wrap_i(i: i32, n: i32) -> i32 {
    let r = i % n;
    return select(r, r + n, r < 0);
}

fn texel(t: Texture, i: i32, j: i32) -> vec3f {
    let w = i32(t.width);
    let h = i32(t.height);
    let k = t.offset + 3u * u32(wrap_i(j, h) * w + wrap_i(i, w));
    return vec3f(texels[k], texels[k + 1u], texels[k + 2u]);
}

// ImageTexture::lookup: bilinear with wrap-around.
fn texture_lookup(t: Texture, s: f32, tt: f32) -> vec3f {
    let x = wrap01(s) * f32(t.width) - 0.5;
    let y = wrap01(tt) * f32(t.height) - 0.5;
    let x0 = floor(x);
    let y0 = floor(y);
    let fx = x - x0;
    let fy = y - y0;
    let i = i32(x0);
    let j = i32(y0);
    let a = mix(texel(t, i, j), texel(t, i + 1, j), fx);
    let b = mix(texel(t, i, j + 1), texel(t, i + 1, j + 1), fx);
    return mix(a, b, fy);
}

fn triplanar(t: Texture, p: vec3f, n: vec3f, tile: f32) -> vec3f {
    let a = abs(n);
    var w = a * a * a * a;
    w = w / max(w.x + w.y + w.z, 1e-8);
    let q = p / tile;
    return texture_lookup(t, q.y, q.z) * w.x + texture_lookup(t, q.x, q.z) * w.y + texture_lookup(t, q.x, q.y) * w.z;
}

fn look_albedo(kind: vec4u, value: vec4f, p: vec3f, n: vec3f, inv_feature: f32, seed: u32) -> vec3f {
    if kind.x == 1u {
        return rock_albedo(kind.y, p * inv_feature, seed);
    }
    if kind.x == 2u {
        return triplanar(textures[kind.y], p, n, value.w);
    }
    return value.xyz;
}

fn upward_share(up: f32) -> f32 {
    let t = clamp((up - 0.35) / 0.6, 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}

fn dust_cover(d0: f32, n: f32) -> f32 {
    if d0 <= 0.0 {
        return 0.0;
    }
    let d = clamp(d0, 0.002, 0.998);
    let threshold = 0.5 - 0.145 * 0.59 * log(d / (1.0 - d));
    let t = clamp((n - threshold) / 0.24 + 0.5, 0.0, 1.0);
    return (0.5 + 0.4 * clamp(d, 0.0, 1.0)) * t * t * (3.0 - 2.0 * t);
}

fn mixing_rate(r: f32, n: f32) -> f32 {
    return clamp(r + r * n, 0.0, 1.0);
}

struct ShadePoint {
    albedo: vec3f,
    normal: vec3f, // object frame
}

// PreparedMaterial::shade: point `p` (object frame, metres), object-frame normal `n`, its world
// z component `up`, world height `z`, per-object `seed`.
fn shade(m: Material, p: vec3f, n: vec3f, up: f32, z: f32, seed: u32) -> ShadePoint {
    let shift = vec3f(f32(seed & 0x3ffu), f32((seed >> 10u) & 0x3ffu), f32((seed >> 20u) & 0x3ffu)) * (0.5 / 1024.0);
    let q = p + shift;
    let mix_r = m.p0.x;
    let inv_feature = m.p0.y;
    let coarse = look_albedo(m.coarse, m.coarse_value, q, n, inv_feature, seed) * m.tint.xyz;
    let dust = m.p0.z * upward_share(up);
    let gap_fill = m.p1.z;
    var lodged = 0.0;
    if gap_fill > 0.0 {
        let t = clamp(1.0 - (z - m.p1.w) * m.p2.x, 0.0, 1.0);
        lodged = gap_fill * sqrt(t) * (0.5 + 0.5 * upward_share(up));
    }
    var albedo = coarse;
    if mix_r > 0.0 || dust > 0.0 || lodged > 0.0 {
        let field = fbm(q * (0.5 * inv_feature), 2u, seed ^ 0xf1e5u);
        var mr = mixing_rate(mix_r, field);
        if dust > 0.0 {
            let speck = noise(q * (5.0 * inv_feature), seed ^ 0xd057u);
            mr = max(mr, dust_cover(dust, field + 0.3 * (speck - 0.5)));
        }
        if lodged > 0.0 {
            let fill = fbm(q * (0.2 * inv_feature), 2u, seed ^ 0x9a95u);
            mr = max(mr, dust_cover(lodged, fill));
        }
        let fine = look_albedo(m.fine, m.fine_value, q, n, inv_feature, seed ^ 0x5a5au) * m.coat_tint.xyz;
        albedo = fine * mr + coarse * (1.0 - mr);
    }
    let wet = m.p0.w;
    if wet > 0.0 {
        albedo = pow(max(albedo, vec3f(0.0)), vec3f(1.0 + wet));
    }
    let bump = m.coat_tint.w;
    let relief = m.p1.x;
    var normal = n;
    if bump > 0.0 || relief > 0.0 {
        var g = vec3f(0.0);
        if bump > 0.0 {
            g = fbm_grad(q * inv_feature, 2u, seed ^ 0xb0bu) * bump;
        }
        if relief > 0.0 {
            g += ridged_grad(q * m.p1.y, 2u, seed ^ 0x7e1eu) * relief;
        }
        let gt = g - n * dot(g, n);
        let b = n - gt;
        let bl = length(b);
        if bl > 0.0 {
            let bn = b / bl;
            if dot(bn, n) > 0.05 {
                normal = bn;
            }
        }
    }
    return ShadePoint(clamp(albedo, vec3f(0.0), vec3f(1.0)), normal);
}
