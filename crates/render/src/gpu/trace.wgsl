// Radiance kernel of the GPU backend (after material.wgsl): one invocation per pixel of a tile, `sample_end -
// sample_begin` camera samples each, accumulated into the tile's per-pixel sums. It is the CPU
// integrator (crate::integrator::trace_sample) written again in WGSL over the same data: the
// two-level BVH (a binary BVH per library shape, one over the instances), the fines height
// field walked by the same DDA, Oren-Nayar, the sun disc and the importance-sampled
// environment map of each lighting, NEE with one shadow ray per vertex and lighting, MIS with
// the power heuristic, Russian roulette on the albedo-only throughput.
//
// WGSL lets an implementation assume no infinities or NaNs, so "no limit" is BIG and
// reciprocals of zero direction components are clamped.

const BIG: f32 = 3.0e38;
const PI: f32 = 3.14159265358979;
const FRAC_1_PI: f32 = 0.318309886183791;
const MAX_LIGHTS: u32 = 8u;
const STACK: u32 = 64u;
const ONE_MINUS_EPS: f32 = 0.99999994;
const HF_INSTANCE: u32 = 0xffffffffu;

struct Node {
    lo: vec3f,
    count: u32, // 0 = inner node (children first, first + 1), else primitives first..first+count
    hi: vec3f,
    first: u32,
}

struct Instance {
    rotation: vec4f, // unit quaternion x, y, z, w
    translation: vec3f,
    scale: f32,
    shape: u32,
    material: u32,
    _pad0: u32,
    _pad1: u32,
}

struct Shape {
    node_offset: u32,
    tri_offset: u32,
}

struct Light {
    sun_dir: vec3f,
    sun_omc: f32, // 1 - cos(angular radius)
    sun_radiance: vec3f,
    sun_probability: f32,
    has_sun: u32,
    env_w: u32,
    env_h: u32,
    env_rotation: f32,
    env_sampled: u32,
    texel_offset: u32, // into env (3 floats per texel)
    row_func_offset: u32,
    row_cdf_offset: u32,
    row_integral_offset: u32,
    marginal_cdf_offset: u32,
    env_integral: f32,
    exposure: f32, // tonemap::exposure of the lighting: the adaptive stop's units
}

struct Params {
    cam_right: vec3f, // world-from-camera rotation columns
    fx: f32,
    cam_down: vec3f,
    fy: f32,
    cam_forward: vec3f,
    cx: f32,
    cam_position: vec3f,
    cy: f32,
    orthographic: u32,
    image_width: u32,
    tile_x0: u32,
    tile_y0: u32,
    tile_w: u32,
    tile_h: u32,
    sample_begin: u32,
    sample_end: u32,
    seed_lo: u32,
    seed_hi: u32,
    light_count: u32,
    max_depth: u32,
    rr_depth: u32,
    tlas_count: u32, // instances in the TLAS (0 = none)
    hf_present: u32,
    hf_material: u32,
    hf_origin: vec2f,
    hf_cell: f32,
    hf_nx: u32,
    hf_ny: u32,
    hf_zmin: f32,
    hf_zmax: f32,
    spp: u32, // samples per pixel of the whole render: the sampler's point count
    min_spp: u32, // adaptive sampling: samples per batch, after each of which a pixel may stop
    threshold: f32, // adaptive sampling: the relative standard error a pixel stops below
    _pad0: u32,
    _pad1: u32,
}

// Also gather the denoiser's guides (see `accum`). A pipeline constant, so the plain pipeline
// keeps none of their per-pixel state in registers.
override GUIDES: bool = false;
// Adaptive sampling (render::Adaptive): samples come in batches of `min_spp` points, and after
// each batch a pixel stops once every lighting's relative standard error is below `threshold`.
// It needs the squared deviations, so it uses the guides' layout of `accum`.
override ADAPTIVE: bool = false;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> nodes: array<Node>; // TLAS first (root 0), then BLASes
@group(0) @binding(2) var<storage, read> tris: array<vec4f>; // 3 vertices per triangle, shape frame
@group(0) @binding(3) var<storage, read> instances: array<Instance>; // TLAS leaf order
@group(0) @binding(4) var<storage, read> shapes: array<Shape>;
@group(0) @binding(5) var<storage, read> materials: array<Material>; // material.wgsl
@group(0) @binding(6) var<storage, read> heights: array<f32>;
@group(0) @binding(7) var<storage, read> env: array<f32>;
@group(0) @binding(8) var<storage, read> lights: array<Light>;
// Per pixel `stride` entries (lights, or 2 lights + 2 with guides or adaptive sampling): k <
// lights the rgb sum of lighting k, with guides its first-vertex sun samples in w; then per
// lighting the rgb sum of squared deviations (Welford) and in w the sun samples that reached
// the sun; then the sums of first-hit albedo and normal, with in w the samples taken and
// whether the pixel has stopped (adaptive sampling).
@group(0) @binding(9) var<storage, read_write> accum: array<vec4f>;
@group(0) @binding(10) var<storage, read_write> ray_counts: array<u32>; // per pixel

// ---- random numbers: a pure function of (seed, pixel, sample, dimension) ----
//
// The CPU sampler's scheme (sampler.rs): each 2-D dimension pair of a pixel takes the points
// 0..spp of the first two Sobol dimensions, in an order shuffled per (pixel, dimension) and
// with a nested uniform (Owen) scramble per (pixel, dimension), so the spp points of a pixel are
// stratified in every dyadic shape of every pair while pairs stay decorrelated. WGSL has no
// 64-bit integers, so the hashes are 32-bit: the values differ from the CPU's, their
// stratification does not.

fn hash(x0: u32) -> u32 {
    // lowbias32 (Wellons): a well-mixing 32-bit integer hash.
    var x = x0;
    x ^= x >> 16u;
    x *= 0x7feb352du;
    x ^= x >> 15u;
    x *= 0x846ca68bu;
    x ^= x >> 16u;
    return x;
}

// The second Sobol dimension of point n as 32 fraction bits (the first is reverseBits(n)).
fn sobol_dim1(n0: u32) -> u32 {
    var n = n0;
    var v = 0x80000000u;
    var r = 0u;
    loop {
        if n == 0u {
            break;
        }
        if (n & 1u) != 0u {
            r ^= v;
        }
        n >>= 1u;
        v ^= v >> 1u;
    }
    return r;
}

// sampler.rs's `owen_scramble`: the hash-based nested uniform scramble (Burley 2020, pbrt-v4).
fn owen_scramble(v0: u32, seed: u32) -> u32 {
    var v = reverseBits(v0);
    v ^= v * 0x3d20adeau;
    v += seed;
    v *= (seed >> 16u) | 1u;
    v ^= v * 0x05526c56u;
    v ^= v * 0x53a22864u;
    return reverseBits(v);
}

struct Rng {
    key: u32,
    sample: u32, // within its batch
    dim: u32,
    batch: u32, // points of the batch: spp, or min_spp under adaptive sampling
    base: u32, // the batch's first point
    salt: u32, // the batch's permutation key (0 for the first)
}

// As PixelSampler::new, and under adaptive sampling as PixelSampler::progressive: batch b takes
// the points b * min_spp .. (b + 1) * min_spp in an order of its own, so a pixel that stops
// after whole batches has a stratified prefix of its sequence.
fn rng_new(pixel: u32, sample: u32) -> Rng {
    let k = hash(params.seed_lo ^ hash(params.seed_hi ^ hash(pixel ^ 0x9e3779b9u)));
    if ADAPTIVE {
        let batch = max(params.min_spp, 1u);
        let b = sample / batch;
        return Rng(k, sample % batch, 0u, batch, b * batch, select(hash(b ^ 0x6a09e667u), 0u, b == 0u));
    }
    return Rng(k, sample, 0u, max(params.spp, 1u), 0u, 0u);
}

// A pseudo-random permutation of 0..n keyed by key: sampler.rs's `permute` (Kensler 2013,
// cycle-walking over bijective mixes of the next power of two), in the same u32 arithmetic.
fn permute(i0: u32, n: u32, key: u32) -> u32 {
    if n <= 1u {
        return 0u;
    }
    var w = n - 1u;
    w |= w >> 1u;
    w |= w >> 2u;
    w |= w >> 4u;
    w |= w >> 8u;
    w |= w >> 16u;
    var i = i0;
    loop {
        i ^= key;
        i *= 0xe170893du;
        i ^= key >> 16u;
        i ^= (i & w) >> 4u;
        i ^= key >> 8u;
        i *= 0x0929eb3fu;
        i ^= key >> 23u;
        i ^= (i & w) >> 1u;
        i *= 1u | (key >> 27u);
        i *= 0x6935fa69u;
        i ^= (i & w) >> 11u;
        i *= 0x74dcb303u;
        i ^= (i & w) >> 2u;
        i *= 0x9e501cc3u;
        i ^= (i & w) >> 2u;
        i *= 0xc860a3dfu;
        i &= w;
        i ^= i >> 5u;
        if i < n {
            break;
        }
    }
    return (i + key) % n;
}

fn rng_2d(r: ptr<function, Rng>) -> vec2f {
    let h = hash((*r).key ^ hash((*r).dim * 0x85ebca6bu + 0x68e31da4u));
    (*r).dim += 1u;
    let idx = (*r).base + permute((*r).sample, (*r).batch, h ^ (*r).salt);
    let fx = owen_scramble(reverseBits(idx), hash(h ^ 0x2c1b3c6du));
    let fy = owen_scramble(sobol_dim1(idx), hash(h ^ 0x297a2d39u));
    return vec2f(f32(fx >> 8u), f32(fy >> 8u)) * (1.0 / 16777216.0);
}

// ---- geometry ----

fn quat_rotate(q: vec4f, v: vec3f) -> vec3f {
    let t = 2.0 * cross(q.xyz, v);
    return v + q.w * t + cross(q.xyz, t);
}

fn quat_conj(q: vec4f) -> vec4f {
    return vec4f(-q.xyz, q.w);
}

fn safe_inverse(d: vec3f) -> vec3f {
    let tiny = 1e-30;
    let s = select(vec3f(1.0), vec3f(-1.0), d < vec3f(0.0));
    let dd = select(d, s * tiny, abs(d) < vec3f(tiny));
    return 1.0 / dd;
}

// Entry t of the ray into the box if it enters within (0, tmax), else BIG.
fn slab(lo: vec3f, hi: vec3f, o: vec3f, inv: vec3f, tmax: f32) -> f32 {
    let ta = (lo - o) * inv;
    let tb = (hi - o) * inv;
    let tn = min(ta, tb);
    let tf = max(ta, tb);
    let t0 = max(max(tn.x, tn.y), max(tn.z, 0.0));
    let t1 = min(min(tf.x, tf.y), min(tf.z, tmax));
    return select(BIG, t0, t0 <= t1);
}

// Moller-Trumbore as obvhs's Triangle::intersect: t, or BIG for a miss.
fn tri_intersect(v0: vec3f, v1: vec3f, v2: vec3f, o: vec3f, d: vec3f, tmax: f32) -> f32 {
    let e1 = v0 - v1;
    let e2 = v2 - v0;
    let n = cross(e1, e2);
    let c = v0 - o;
    let r = cross(d, c);
    let det = dot(n, d);
    if det == 0.0 {
        return BIG;
    }
    let inv_det = 1.0 / det;
    let u = dot(r, e2) * inv_det;
    let v = dot(r, e1) * inv_det;
    let w = 1.0 - u - v;
    if u < 0.0 || v < 0.0 || w < 0.0 {
        return BIG;
    }
    let t = dot(n, c) * inv_det;
    if t > 0.0 && t <= tmax {
        return t;
    }
    return BIG;
}

// A hit inside one structure: t (BIG = none) and the triangle.
struct TriHit {
    t: f32,
    id: u32,
}

struct Hit {
    t: f32,
    instance: u32,
    triangle: u32, // global index into tris (instances) or the height field's triangle id
}

// The closest (or, with `first_hit`, the first) triangle of shape `shape` on the local ray.
fn trace_blas(shape: u32, o: vec3f, d: vec3f, tmax: f32, first_hit: bool) -> TriHit {
    let sh = shapes[shape];
    let inv = safe_inverse(d);
    var best_t = tmax;
    var best_tri = 0xffffffffu;
    var stack: array<u32, STACK>;
    var sp = 1u;
    stack[0] = sh.node_offset;
    while sp > 0u {
        sp -= 1u;
        let node = nodes[stack[sp]];
        if slab(node.lo, node.hi, o, inv, best_t) >= BIG {
            continue;
        }
        if node.count == 0u {
            let a = sh.node_offset + node.first;
            let na = nodes[a];
            let nb = nodes[a + 1u];
            let ta = slab(na.lo, na.hi, o, inv, best_t);
            let tb = slab(nb.lo, nb.hi, o, inv, best_t);
            // Push the farther child first so the nearer one is visited first.
            if ta < tb {
                if tb < BIG && sp < STACK { stack[sp] = a + 1u; sp += 1u; }
                if sp < STACK { stack[sp] = a; sp += 1u; }
            } else {
                if ta < BIG && sp < STACK { stack[sp] = a; sp += 1u; }
                if tb < BIG && sp < STACK { stack[sp] = a + 1u; sp += 1u; }
            }
        } else {
            for (var k = 0u; k < node.count; k++) {
                let tri = sh.tri_offset + node.first + k;
                let t = tri_intersect(tris[3u * tri].xyz, tris[3u * tri + 1u].xyz, tris[3u * tri + 2u].xyz, o, d, best_t);
                if t < best_t {
                    best_t = t;
                    best_tri = tri;
                    if first_hit {
                        return TriHit(best_t, best_tri);
                    }
                }
            }
        }
    }
    return TriHit(best_t, best_tri);
}

fn height(i: u32, j: u32) -> f32 {
    return heights[j * params.hf_nx + i];
}

fn hf_vertex(i: u32, j: u32) -> vec3f {
    return vec3f(params.hf_origin.x + f32(i) * params.hf_cell, params.hf_origin.y + f32(j) * params.hf_cell, height(i, j));
}

// Triangle `id` of the height field: as HeightFieldAccel::triangle.
fn hf_triangle(id: u32) -> array<vec3f, 3> {
    let cell = id / 2u;
    let i = cell % (params.hf_nx - 1u);
    let j = cell / (params.hf_nx - 1u);
    let a = hf_vertex(i, j);
    let b = hf_vertex(i + 1u, j);
    let c = hf_vertex(i + 1u, j + 1u);
    let d = hf_vertex(i, j + 1u);
    if id % 2u == 0u {
        return array<vec3f, 3>(a, b, c);
    }
    return array<vec3f, 3>(a, c, d);
}

// The height field's DDA (HeightFieldAccel::intersect): (t, triangle id) or t = BIG.
fn trace_height_field(o: vec3f, d: vec3f, tmax: f32) -> TriHit {
    let miss = TriHit(BIG, 0u);
    let cell = params.hf_cell;
    let lo = vec3f(params.hf_origin, params.hf_zmin);
    let hi = vec3f(params.hf_origin + vec2f(f32(params.hf_nx - 1u), f32(params.hf_ny - 1u)) * cell, params.hf_zmax);
    let pad = vec3f(0.0, 0.0, 1e-6 * (1.0 + abs(params.hf_zmax)));
    var t0 = 0.0;
    var t1 = tmax;
    for (var k = 0; k < 3; k++) {
        if d[k] != 0.0 {
            let ta = (lo[k] - pad[k] - o[k]) / d[k];
            let tb = (hi[k] + pad[k] - o[k]) / d[k];
            t0 = max(t0, min(ta, tb));
            t1 = min(t1, max(ta, tb));
        } else if o[k] < lo[k] - pad[k] || o[k] > hi[k] + pad[k] {
            return miss;
        }
    }
    if t0 > t1 {
        return miss;
    }
    let p = o + d * t0;
    let nxc = i32(params.hf_nx) - 1;
    let nyc = i32(params.hf_ny) - 1;
    var i = clamp(i32(floor((p.x - params.hf_origin.x) / cell)), 0, nxc - 1);
    var j = clamp(i32(floor((p.y - params.hf_origin.y) / cell)), 0, nyc - 1);
    let step_i = select(-1, 1, d.x > 0.0);
    let step_j = select(-1, 1, d.y > 0.0);
    let next_x = params.hf_origin.x + f32(i + select(0, 1, step_i > 0)) * cell;
    let next_y = params.hf_origin.y + f32(j + select(0, 1, step_j > 0)) * cell;
    var t_max_x = BIG;
    var t_dx = BIG;
    if d.x != 0.0 {
        t_max_x = (next_x - o.x) / d.x;
        t_dx = cell / abs(d.x);
    }
    var t_max_y = BIG;
    var t_dy = BIG;
    if d.y != 0.0 {
        t_max_y = (next_y - o.y) / d.y;
        t_dy = cell / abs(d.y);
    }
    let z_pad = 1e-6 * (1.0 + max(abs(params.hf_zmax), abs(params.hf_zmin)));
    var t_enter = t0;
    loop {
        let t_exit = min(min(t_max_x, t_max_y), t1);
        let iu = u32(i);
        let ju = u32(j);
        let h00 = height(iu, ju);
        let h10 = height(iu + 1u, ju);
        let h01 = height(iu, ju + 1u);
        let h11 = height(iu + 1u, ju + 1u);
        let z_a = o.z + d.z * t_enter;
        let z_b = o.z + d.z * t_exit;
        let margin = z_pad + 1e-4 * abs(z_a - z_b) + 1e-5 * abs(d.z) * t_exit;
        let ray_lo = min(z_a, z_b) - margin;
        let ray_hi = max(z_a, z_b) + margin;
        let cell_lo = min(min(h00, h10), min(h01, h11));
        let cell_hi = max(max(h00, h10), max(h01, h11));
        if ray_lo <= cell_hi && ray_hi >= cell_lo {
            let id = 2u * (ju * (params.hf_nx - 1u) + iu);
            var best_t = BIG;
            var best_id = 0u;
            for (var k = 0u; k < 2u; k++) {
                let v = hf_triangle(id + k);
                let t = tri_intersect(v[0], v[1], v[2], o, d, tmax);
                if t < best_t {
                    best_t = t;
                    best_id = id + k;
                }
            }
            if best_t < BIG {
                return TriHit(best_t, best_id);
            }
        }
        if t_exit >= t1 {
            return miss;
        }
        t_enter = t_exit;
        if t_max_x < t_max_y {
            i += step_i;
            t_max_x += t_dx;
        } else {
            j += step_j;
            t_max_y += t_dy;
        }
        if i < 0 || j < 0 || i >= nxc || j >= nyc {
            return miss;
        }
    }
    return miss;
}

// Closest hit (first_hit = false) or any hit (first_hit = true) with t <= tmax; t = BIG for none.
fn trace(o: vec3f, d: vec3f, tmax: f32, first_hit: bool) -> Hit {
    var best = Hit(BIG, 0u, 0u);
    var limit = tmax;
    // The height field first, as on the CPU: cheap, usually hit, and its t prunes the TLAS.
    if params.hf_present != 0u {
        let h = trace_height_field(o, d, tmax);
        if h.t < BIG {
            best = Hit(h.t, HF_INSTANCE, h.id);
            if first_hit {
                return best;
            }
            limit = h.t;
        }
    }
    if params.tlas_count == 0u {
        return best;
    }
    let inv = safe_inverse(d);
    var stack: array<u32, STACK>;
    var sp = 1u;
    stack[0] = 0u;
    while sp > 0u {
        sp -= 1u;
        let node = nodes[stack[sp]];
        if slab(node.lo, node.hi, o, inv, limit) >= BIG {
            continue;
        }
        if node.count == 0u {
            let a = node.first;
            let na = nodes[a];
            let nb = nodes[a + 1u];
            let ta = slab(na.lo, na.hi, o, inv, limit);
            let tb = slab(nb.lo, nb.hi, o, inv, limit);
            if ta < tb {
                if tb < BIG && sp < STACK { stack[sp] = a + 1u; sp += 1u; }
                if sp < STACK { stack[sp] = a; sp += 1u; }
            } else {
                if ta < BIG && sp < STACK { stack[sp] = a; sp += 1u; }
                if tb < BIG && sp < STACK { stack[sp] = a + 1u; sp += 1u; }
            }
        } else {
            for (var k = 0u; k < node.count; k++) {
                let idx = node.first + k;
                let inst = instances[idx];
                // The ray in the shape frame with the same parameter t.
                let q = quat_conj(inst.rotation);
                let s = 1.0 / inst.scale;
                let lo = quat_rotate(q, o - inst.translation) * s;
                let ld = quat_rotate(q, d) * s;
                let h = trace_blas(inst.shape, lo, ld, limit, first_hit);
                if h.t < limit {
                    limit = h.t;
                    best = Hit(h.t, idx, h.id);
                    if first_hit {
                        return best;
                    }
                }
            }
        }
    }
    return best;
}

// ---- lights ----

fn luminance(c: vec3f) -> f32 {
    return 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
}

struct Frame {
    s: vec3f,
    t: vec3f,
    n: vec3f,
}

// Duff et al. 2017 branchless basis, as bsdf::Frame::from_z.
fn frame_from_z(n: vec3f) -> Frame {
    let sign = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    return Frame(
        vec3f(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        vec3f(b, sign + n.y * n.y * a, -n.y),
        n
    );
}

fn to_local(f: Frame, v: vec3f) -> vec3f {
    return vec3f(dot(v, f.s), dot(v, f.t), dot(v, f.n));
}

fn to_world(f: Frame, v: vec3f) -> vec3f {
    return f.s * v.x + f.t * v.y + f.n * v.z;
}

fn sun_contains(l: Light, d: vec3f) -> bool {
    let diff = d - l.sun_dir;
    return dot(diff, diff) * 0.5 <= l.sun_omc;
}

fn sun_solid_angle(l: Light) -> f32 {
    return 2.0 * PI * l.sun_omc;
}

// Direction (xyz) and solid-angle density (w), uniform in the disc.
fn sun_sample(l: Light, u: vec2f) -> vec4f {
    let omc = u.x * l.sun_omc;
    let cos_t = 1.0 - omc;
    let sin_t = sqrt(max(omc * (2.0 - omc), 0.0));
    let phi = 2.0 * PI * u.y;
    let local = vec3f(sin_t * cos(phi), sin_t * sin(phi), cos_t);
    return vec4f(to_world(frame_from_z(l.sun_dir), local), 1.0 / sun_solid_angle(l));
}

fn env_uv(l: Light, d: vec3f) -> vec2f {
    let theta = acos(clamp(d.z, -1.0, 1.0));
    let phi = atan2(d.y, d.x) - l.env_rotation;
    var u = phi / (2.0 * PI);
    u = u - floor(u);
    return vec2f(min(u, ONE_MINUS_EPS), min(theta / PI, ONE_MINUS_EPS));
}

fn env_texel(l: Light, iu: u32, iv: u32) -> vec3f {
    let k = l.texel_offset + 3u * (iv * l.env_w + iu);
    return vec3f(env[k], env[k + 1u], env[k + 2u]);
}

fn env_eval(l: Light, d: vec3f) -> vec3f {
    let uv = env_uv(l, d);
    let iu = min(u32(uv.x * f32(l.env_w)), l.env_w - 1u);
    let iv = min(u32(uv.y * f32(l.env_h)), l.env_h - 1u);
    return env_texel(l, iu, iv);
}

// Distribution1D::sample over `n` segments with CDF at env[cdf..cdf + n + 1]: (x, segment).
fn sample_1d(cdf: u32, n: u32, u: f32) -> vec2f {
    // Last i with cdf[i] <= u (partition point of the n + 1 values, minus one).
    var lo = 0u;
    var hi = n + 1u;
    while lo < hi {
        let mid = (lo + hi) / 2u;
        if env[cdf + mid] <= u {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    var i = 0u;
    if lo > 0u {
        i = min(lo - 1u, n - 1u);
    }
    let c0 = env[cdf + i];
    let w = env[cdf + i + 1u] - c0;
    var du = 0.5;
    if w > 0.0 {
        du = (u - c0) / w;
    }
    let x = min((f32(i) + clamp(du, 0.0, 1.0)) / f32(n), ONE_MINUS_EPS);
    return vec2f(x, f32(i));
}

// EnvMap::sample: direction (xyz), solid-angle density (w; 0 = no sample); radiance via eval.
fn env_sample(l: Light, u: vec2f) -> vec4f {
    if l.env_sampled == 0u {
        return vec4f(0.0);
    }
    let nu = l.env_w;
    let nv = l.env_h;
    let sv = sample_1d(l.marginal_cdf_offset, nv, u.y);
    let iv = u32(sv.y);
    let row_integral = env[l.row_integral_offset + iv];
    var pdf_v = 1.0;
    if l.env_integral > 0.0 {
        pdf_v = row_integral / l.env_integral;
    }
    let su = sample_1d(l.row_cdf_offset + iv * (nu + 1u), nu, u.x);
    let iu = u32(su.y);
    var pdf_u = 1.0;
    if row_integral > 0.0 {
        pdf_u = env[l.row_func_offset + iv * nu + iu] / row_integral;
    }
    let pdf_uv = pdf_v * pdf_u;
    let sin_t = sin(PI * sv.x);
    if pdf_uv <= 0.0 || sin_t <= 0.0 {
        return vec4f(0.0);
    }
    let phi = 2.0 * PI * su.x + l.env_rotation;
    let theta = PI * sv.x;
    let d = vec3f(sin(theta) * cos(phi), sin(theta) * sin(phi), cos(theta));
    return vec4f(d, pdf_uv / (2.0 * PI * PI * sin_t));
}

fn env_pdf(l: Light, d: vec3f) -> f32 {
    if l.env_sampled == 0u {
        return 0.0;
    }
    let uv = env_uv(l, d);
    let sin_t = sin(PI * uv.y);
    if sin_t <= 0.0 {
        return 0.0;
    }
    let iv = min(u32(uv.y * f32(l.env_h)), l.env_h - 1u);
    let iu = min(u32(uv.x * f32(l.env_w)), l.env_w - 1u);
    var p = 1.0;
    if l.env_integral > 0.0 {
        p = env[l.row_func_offset + iv * l.env_w + iu] / l.env_integral;
    }
    return p / (2.0 * PI * PI * sin_t);
}

// ---- Oren-Nayar ----

fn on_eval(albedo: vec3f, a: f32, b: f32, wo: vec3f, wi: vec3f) -> vec3f {
    if wo.z <= 0.0 || wi.z <= 0.0 {
        return vec3f(0.0);
    }
    if b == 0.0 {
        return albedo * FRAC_1_PI;
    }
    let sin_i = sqrt(max(1.0 - wi.z * wi.z, 0.0));
    let sin_o = sqrt(max(1.0 - wo.z * wo.z, 0.0));
    var max_cos = 0.0;
    if sin_i > 1e-4 && sin_o > 1e-4 {
        max_cos = max((wi.x * wo.x + wi.y * wo.y) / (sin_i * sin_o), 0.0);
    }
    var sin_a = sin_o;
    var tan_b = sin_i / wi.z;
    if wi.z < wo.z {
        sin_a = sin_i;
        tan_b = sin_o / wo.z;
    }
    return albedo * FRAC_1_PI * (a + b * max_cos * sin_a * tan_b);
}

fn on_pdf(wo: vec3f, wi: vec3f) -> f32 {
    if wo.z <= 0.0 || wi.z <= 0.0 {
        return 0.0;
    }
    return wi.z * FRAC_1_PI;
}

// Malley's method with a concentric disc (bsdf::sample_cosine_hemisphere).
fn sample_cosine_hemisphere(u: vec2f) -> vec3f {
    let ox = 2.0 * u.x - 1.0;
    let oy = 2.0 * u.y - 1.0;
    var r = 0.0;
    var phi = 0.0;
    if ox == 0.0 && oy == 0.0 {
        r = 0.0;
    } else if abs(ox) > abs(oy) {
        r = ox;
        phi = PI / 4.0 * (oy / ox);
    } else {
        r = oy;
        phi = PI / 2.0 - PI / 4.0 * (ox / oy);
    }
    let x = r * cos(phi);
    let y = r * sin(phi);
    return vec3f(x, y, sqrt(max(1.0 - x * x - y * y, 0.0)));
}

fn power_heuristic(a: f32, b: f32) -> f32 {
    let a2 = a * a;
    let b2 = b * b;
    if a2 + b2 > 0.0 {
        return a2 / (a2 + b2);
    }
    return 0.0;
}

fn spawn(p: vec3f, ng: vec3f, d: vec3f) -> vec3f {
    let m = abs(p);
    let eps = 2e-6 * (1.0 + max(max(m.x, m.y), m.z));
    return p + ng * select(-eps, eps, dot(d, ng) > 0.0);
}

// ---- the kernel ----

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) gid: vec3u) {
    if gid.x >= params.tile_w || gid.y >= params.tile_h {
        return;
    }
    let x = params.tile_x0 + gid.x;
    let y = params.tile_y0 + gid.y;
    let pixel = y * params.image_width + x;
    let local_pixel = gid.y * params.tile_w + gid.x;
    let nl = min(params.light_count, MAX_LIGHTS);
    let guides = GUIDES;
    let moments = GUIDES || ADAPTIVE;
    let stride = select(nl, 2u * nl + 2u, moments);
    let base = local_pixel * stride;
    var acc: array<vec3f, MAX_LIGHTS>;
    // With guides: per lighting the squared deviations and the first-vertex sun samples tried
    // and lit, and the first hit's albedo and normal summed.
    var m2: array<vec3f, MAX_LIGHTS>;
    var tried: array<f32, MAX_LIGHTS>;
    var lit: array<f32, MAX_LIGHTS>;
    var albedo_sum = vec3f(0.0);
    var normal_sum = vec3f(0.0);
    for (var k = 0u; k < nl; k++) {
        let a = accum[base + k];
        acc[k] = a.xyz;
        if moments {
            tried[k] = a.w;
            let b = accum[base + nl + k];
            m2[k] = b.xyz;
            lit[k] = b.w;
        }
    }
    var taken = params.sample_begin;
    var stopped = false;
    if moments {
        let a = accum[base + 2u * nl];
        let b = accum[base + 2u * nl + 1u];
        albedo_sum = a.xyz;
        normal_sum = b.xyz;
        if ADAPTIVE {
            taken = u32(a.w);
            stopped = b.w != 0.0;
        }
    }
    var rays = ray_counts[local_pixel];
    for (var n = params.sample_begin; n < params.sample_end; n++) {
        if stopped {
            break;
        }
        // With guides, this sample's radiance per lighting, for its squared deviation.
        var one: array<vec3f, MAX_LIGHTS>;
        var rng = rng_new(pixel, n);
        let j = rng_2d(&rng);
        // Camera ray through (x + jx - 0.5, y + jy - 0.5), as Camera::generate_ray.
        let cu = (f32(x) + j.x - 0.5 - params.cx) / params.fx;
        let cv = (f32(y) + j.y - 0.5 - params.cy) / params.fy;
        var o = params.cam_position;
        var d = params.cam_forward;
        if params.orthographic != 0u {
            o = params.cam_position + params.cam_right * cu + params.cam_down * cv;
        } else {
            d = normalize(params.cam_right * cu + params.cam_down * cv + params.cam_forward);
        }
        var beta = vec3f(1.0);
        var prev_pdf = 0.0;
        for (var depth = 0u; depth < params.max_depth; depth++) {
            rays += 1u;
            let hit = trace(o, d, BIG, false);
            if hit.t >= BIG {
                if guides && depth == 0u {
                    // The camera sees the sky: albedo one, no normal, sun seen (as the CPU).
                    albedo_sum += vec3f(1.0);
                    for (var k = 0u; k < nl; k++) {
                        tried[k] += 1.0;
                        lit[k] += 1.0;
                    }
                }
                let dn = normalize(d);
                for (var k = 0u; k < nl; k++) {
                    let l = lights[k];
                    var w_env = 1.0;
                    if depth > 0u {
                        w_env = power_heuristic(prev_pdf, (1.0 - l.sun_probability) * env_pdf(l, dn));
                    }
                    var le = env_eval(l, dn) * w_env;
                    if l.has_sun != 0u && sun_contains(l, dn) {
                        var w_sun = 1.0;
                        if depth > 0u {
                            w_sun = power_heuristic(prev_pdf, l.sun_probability / sun_solid_angle(l));
                        }
                        le += l.sun_radiance * w_sun;
                    }
                    acc[k] += beta * le;
                    if moments {
                        one[k] += beta * le;
                    }
                }
                break;
            }
            // The surface, as integrator::surface: geometric normal facing the ray, shading in
            // the object frame (rotated, not scaled), a per-object noise seed from the bits of
            // the translation.
            var v: array<vec3f, 3>;
            var rot = vec4f(0.0, 0.0, 0.0, 1.0);
            var translation = vec3f(0.0);
            var material = params.hf_material;
            if hit.instance == HF_INSTANCE {
                v = hf_triangle(hit.triangle);
            } else {
                let inst = instances[hit.instance];
                rot = inst.rotation;
                translation = inst.translation;
                material = inst.material;
                v = array<vec3f, 3>(tris[3u * hit.triangle].xyz, tris[3u * hit.triangle + 1u].xyz, tris[3u * hit.triangle + 2u].xyz);
            }
            let cr = cross(v[1] - v[0], v[2] - v[0]);
            var n_obj = vec3f(0.0);
            if dot(cr, cr) > 0.0 {
                n_obj = normalize(cr);
            }
            let inv_rot = quat_conj(rot);
            if dot(n_obj, quat_rotate(inv_rot, d)) > 0.0 {
                n_obj = -n_obj;
            }
            let p = o + d * hit.t;
            let p_obj = quat_rotate(inv_rot, p - translation);
            var seed = 0x2545f491u;
            seed = (seed ^ bitcast<u32>(translation.x)) * 0x01000193u;
            seed = (seed ^ bitcast<u32>(translation.y)) * 0x01000193u;
            seed = (seed ^ bitcast<u32>(translation.z)) * 0x01000193u;
            let m = materials[material];
            let ng = quat_rotate(rot, n_obj);
            let sp = shade(m, p_obj, n_obj, ng.z, p.z, seed);
            let albedo = sp.albedo;
            let s2 = m.tint.w * m.tint.w;
            let on_a = 1.0 - s2 / (2.0 * (s2 + 0.33));
            let on_b = 0.45 * s2 / (s2 + 0.09);
            let wo = -normalize(d);
            // A bump normal facing away from the viewer would make the BSDF black: fall back.
            var ns = quat_rotate(rot, sp.normal);
            if dot(ns, wo) <= 0.0 {
                ns = ng;
            }
            if guides && depth == 0u {
                albedo_sum += albedo;
                normal_sum += ns;
            }
            let frame = frame_from_z(ns);
            let wo_l = to_local(frame, wo);
            let u_sun = rng_2d(&rng);
            let u_env = rng_2d(&rng);
            let u_bsdf = rng_2d(&rng);
            let u_rs = rng_2d(&rng);
            let u_rr = u_rs.x;
            let u_sel = u_rs.y;
            for (var k = 0u; k < nl; k++) {
                let l = lights[k];
                let ps = l.sun_probability;
                if u_sel < ps {
                    if guides && depth == 0u {
                        tried[k] += 1.0;
                    }
                    let ss = sun_sample(l, u_sun);
                    let wi = ss.xyz;
                    let pdf = ss.w * ps;
                    if dot(wi, ng) > 0.0 {
                        let wi_l = to_local(frame, wi);
                        let f = on_eval(albedo, on_a, on_b, wo_l, wi_l);
                        if any(f != vec3f(0.0)) {
                            rays += 1u;
                            if trace(spawn(p, ng, wi), wi, BIG, true).t >= BIG {
                                if guides && depth == 0u {
                                    lit[k] += 1.0;
                                }
                                let w = power_heuristic(pdf, on_pdf(wo_l, wi_l));
                                let c = beta * f * wi_l.z * l.sun_radiance * (w / pdf);
                                acc[k] += c;
                                if moments {
                                    one[k] += c;
                                }
                            }
                        }
                    }
                } else {
                    let es = env_sample(l, u_env);
                    if es.w > 0.0 {
                        let wi = es.xyz;
                        let le = env_eval(l, wi);
                        let pdf = es.w * (1.0 - ps);
                        if dot(wi, ng) > 0.0 && any(le != vec3f(0.0)) {
                            let wi_l = to_local(frame, wi);
                            let f = on_eval(albedo, on_a, on_b, wo_l, wi_l);
                            if any(f != vec3f(0.0)) {
                                rays += 1u;
                                if trace(spawn(p, ng, wi), wi, BIG, true).t >= BIG {
                                    let w = power_heuristic(pdf, on_pdf(wo_l, wi_l));
                                    let c = beta * f * wi_l.z * le * (w / pdf);
                                    acc[k] += c;
                                    if moments {
                                        one[k] += c;
                                    }
                                }
                            }
                        }
                    }
                }
            }
            // BSDF-sampled bounce.
            if wo_l.z <= 0.0 {
                break;
            }
            let wi_l = sample_cosine_hemisphere(u_bsdf);
            let pdf = on_pdf(wo_l, wi_l);
            if pdf <= 0.0 {
                break;
            }
            let f = on_eval(albedo, on_a, on_b, wo_l, wi_l);
            let wi = to_world(frame, wi_l);
            if dot(wi, ng) <= 0.0 {
                break;
            }
            beta *= f * (wi_l.z / pdf);
            if depth + 1u >= params.rr_depth {
                let q = min(max(max(beta.x, beta.y), beta.z), 0.95);
                if u_rr >= q {
                    break;
                }
                beta /= q;
            }
            prev_pdf = pdf;
            o = spawn(p, ng, wi);
            d = wi;
        }
        // Welford's update of the squared deviations from the running mean (n samples
        // before this one): no cancellation between large sums of squares.
        if moments {
            // `acc` already holds this sample (the sums are the plain pipeline's, so the raw
            // images keep their bytes); the mean before it is of the n samples before.
            let count = f32(n);
            for (var k = 0u; k < nl; k++) {
                var old_mean = one[k];
                if n > 0u {
                    old_mean = (acc[k] - one[k]) / count;
                }
                let new_mean = acc[k] / (count + 1.0);
                m2[k] += (one[k] - old_mean) * (one[k] - new_mean);
            }
        }
        taken = n + 1u;
        if ADAPTIVE && taken % max(params.min_spp, 1u) == 0u {
            // render.rs's PixelMoments::converged in f32: every lighting's estimated
            // relative variance of the mean, on exposed values, below threshold squared.
            let cnt = f32(taken);
            var all = true;
            for (var k = 0u; k < nl; k++) {
                let e = lights[k].exposure;
                let m = acc[k] / cnt * e;
                let var_mean = max(m2[k] / (max(cnt - 1.0, 1.0) * cnt), vec3f(0.0)) * (e * e);
                let rel = var_mean / (m * m + vec3f(0.01));
                if (rel.x + rel.y + rel.z) / 3.0 >= params.threshold * params.threshold {
                    all = false;
                }
            }
            stopped = all;
        }
    }
    for (var k = 0u; k < nl; k++) {
        accum[base + k] = vec4f(acc[k], tried[k]);
        if moments {
            accum[base + nl + k] = vec4f(m2[k], lit[k]);
        }
    }
    if moments {
        accum[base + 2u * nl] = vec4f(albedo_sum, f32(taken));
        accum[base + 2u * nl + 1u] = vec4f(normal_sum, select(0.0, 1.0, stopped));
    }
    ray_counts[local_pixel] = rays;
}
