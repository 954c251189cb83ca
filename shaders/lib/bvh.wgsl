// Traversal of the 8-wide compressed BVH (src/scene/wide_bvh.rs): closest
// hit and any hit.

// Traversal statistics, in a specialisation of each tracing kernel of its
// own (`--stats`, the BVH_STATS override): per ray kind (RAY_CAMERA, RAY_BOUNCE, RAY_SHADOW) the
// rays, node visits and triangle tests, as 64-bit sums (low word, then high)
// that each invocation adds to at its end (flush_bvh_stats).
@group(0) @binding(31) var<storage, read_write> bvh_stats: array<atomic<u32>, BVH_STATS_WORDS>;
// This invocation's counts so far, one component a kind; and this ray's.
var<private> stats_rays: vec3<u32>;
var<private> stats_nodes: vec3<u32>;
var<private> stats_tris: vec3<u32>;
var<private> ray_nodes: u32;
var<private> ray_tris: u32;
// The next closest-hit ray is a bounce (the first of a walk is its camera
// ray: camera_ray sets this false).
var<private> bounce_ray: bool;

fn count_ray(any_hit: bool) {
    let kind = select(select(RAY_CAMERA, RAY_BOUNCE, bounce_ray), RAY_SHADOW, any_hit);
    let one = vec3<u32>(vec3<u32>(kind) == vec3<u32>(RAY_CAMERA, RAY_BOUNCE, RAY_SHADOW));
    stats_rays += one;
    stats_nodes += one * ray_nodes;
    stats_tris += one * ray_tris;
    ray_nodes = 0u;
    ray_tris = 0u;
    bounce_ray = bounce_ray || !any_hit;
}

fn add_stat(word: u32, v: u32) {
    let old = atomicAdd(&bvh_stats[word], v);
    if old > 0xffffffffu - v {
        atomicAdd(&bvh_stats[word + 1u], 1u);
    }
}

// Adds this invocation's counts to `bvh_stats` (in the statistics
// specialisation; nothing otherwise).
fn flush_bvh_stats() {
    if BVH_STATS {
        for (var k = 0u; k < 3u; k++) {
            add_stat(6u * k, stats_rays[k]);
            add_stat(6u * k + 2u, stats_nodes[k]);
            add_stat(6u * k + 4u, stats_tris[k]);
        }
    }
}

struct Hit {
    t: f32,
    // NO_HIT when nothing was hit.
    tri: u32,
    u: f32,
    v: f32,
}

// Node i of the wide hierarchy (src/scene/wide_bvh.rs), as five vec4
// loads: lavapipe fetches each load lane by lane, so fewer, wider loads
// are much cheaper than the struct's members one by one.
fn wide_node(i: u32) -> WideNode {
    let a = bvh_word(5u * i);
    let b = bitcast<vec4<u32>>(bvh_word(5u * i + 1u));
    let c = bitcast<vec4<u32>>(bvh_word(5u * i + 2u));
    let d = bitcast<vec4<u32>>(bvh_word(5u * i + 3u));
    let e = bitcast<vec4<u32>>(bvh_word(5u * i + 4u));
    return WideNode(a.xyz, bitcast<u32>(a.w), b.x, b.y, b.zw, c.xy, c.zw, d.xy, d.zw, e.xy, e.zw);
}

// The near and far distances of four children's slabs along one axis:
// planes origin + q * step, each widened by `pad` (see child_hits).
struct Slabs {
    near: vec4<f32>,
    far: vec4<f32>,
}

// The four bytes of a word, lowest first (WGSL's unpack4xU8 needs 8-bit
// integers on the device).
fn bytes(w: u32) -> vec4<u32> {
    return (vec4<u32>(w) >> vec4<u32>(0u, 8u, 16u, 24u)) & vec4<u32>(0xffu);
}

fn slabs(lo: u32, hi: u32, step: f32, d: f32, pad: f32, inv: f32) -> Slabs {
    let t0 = (vec4<f32>(bytes(lo)) * step + (d - pad)) * inv;
    let t1 = (vec4<f32>(bytes(hi)) * step + (d + pad)) * inv;
    return Slabs(min(t0, t1), max(t0, t1));
}

// Which of four children (slots 4 * half to 4 * half + 3) the ray enters
// within [t_min, t_max].
fn quad_hits(n: WideNode, half: u32, d: vec3<f32>, pad: vec3<f32>, step: vec3<f32>, inv_dir: vec3<f32>, t_min: f32, t_max: f32) -> vec4<bool> {
    let x = slabs(n.lo_x[half], n.hi_x[half], step.x, d.x, pad.x, inv_dir.x);
    let y = slabs(n.lo_y[half], n.hi_y[half], step.y, d.y, pad.y, inv_dir.y);
    let z = slabs(n.lo_z[half], n.hi_z[half], step.z, d.z, pad.z, inv_dir.z);
    let near = max(max(x.near, y.near), max(z.near, vec4<f32>(t_min)));
    // The factor absorbs rounding in the slab distances (Ize 2013).
    let far = min(min(x.far, y.far), min(z.far, vec4<f32>(t_max))) * 1.00000024;
    return near <= far;
}

// Of children 4 * half to 4 * half + 3, the interior ones entered (bits at
// slot ^ flip) and their leaves' triangles (bits from the node's tri_base).
fn half_hits(n: WideNode, half: u32, interior: u32, flip: u32, d: vec3<f32>, pad: vec3<f32>, step: vec3<f32>, inv_dir: vec3<f32>, t_min: f32, t_max: f32) -> vec2<u32> {
    let hit = quad_hits(n, half, d, pad, step, inv_dir, t_min, t_max);
    let slot = vec4<u32>(0u, 1u, 2u, 3u) + vec4<u32>(4u * half);
    let inner = ((vec4<u32>(interior) >> slot) & vec4<u32>(1u)) != vec4<u32>(0u);
    let node_bits = select(vec4<u32>(0u), vec4<u32>(1u) << (slot ^ vec4<u32>(flip)), hit & inner);
    let leaf = bytes(n.leaves[half]);
    let leaf_bits = ((vec4<u32>(1u) << (leaf >> vec4<u32>(5u))) - vec4<u32>(1u)) << (leaf & vec4<u32>(31u));
    let tri_bits = select(vec4<u32>(0u), leaf_bits, hit);
    return vec2<u32>(node_bits.x | node_bits.y | node_bits.z | node_bits.w, tri_bits.x | tri_bits.y | tri_bits.z | tri_bits.w);
}

// What of a node's children the ray enters: its interior children (one
// bit each, at slot ^ flip, so that the highest bit is the nearest) and
// the triangles of its leaves (one bit each, from the node's tri_base).
struct ChildHits {
    // The node's child_base, and its interior mask (bits 0-7) with the
    // interior children entered (bits 8-15): a group.
    group: vec2<u32>,
    tri_base: u32,
    tris: u32,
}

// The quantised planes are decoded relative to the ray's origin, d = the
// node's origin - org, and widened by pad = (|d| + 256 step) 2^-22: more
// than the few roundings of q * step + d, so that a quantised box still
// holds its child's exact box in floating point.
fn child_hits(i: u32, org: vec3<f32>, inv_dir: vec3<f32>, flip: u32, t_min: f32, t_max: f32) -> ChildHits {
    let n = wide_node(i);
    let bits = n.scale_interior;
    let step = bitcast<vec3<f32>>((vec3<u32>(bits, bits >> 8u, bits >> 16u) & vec3<u32>(0xffu)) << vec3<u32>(23u));
    let interior = bits >> 24u;
    let d = n.origin - org;
    let pad = (abs(d) + 256.0 * step) * (1.0 / 4194304.0);
    // The halves in turn, without a loop: each loop's back-edges count
    // towards llvmpipe's 65535 a invocation (docs/lavapipe.md).
    let a = half_hits(n, 0u, interior, flip, d, pad, step, inv_dir, t_min, t_max);
    let b = half_hits(n, 1u, interior, flip, d, pad, step, inv_dir, t_min, t_max);
    let nodes = a.x | b.x;
    let tris = a.y | b.y;
    return ChildHits(vec2<u32>(n.child_base, interior | nodes << 8u), n.tri_base, tris);
}

// Moller-Trumbore; x = t (or a negative value when missed), y, z =
// barycentrics, w = the triangle's flags (tri_verts' first w: TRI_ALPHA).
fn intersect_triangle(tri: u32, org: vec3<f32>, dir: vec3<f32>) -> vec4<f32> {
    let v0 = tri_vert(3u * tri);
    let p0 = v0.xyz;
    let e1 = tri_vert(3u * tri + 1u).xyz;
    let e2 = tri_vert(3u * tri + 2u).xyz;
    let pv = cross(dir, e2);
    let det = dot(e1, pv);
    let inv_det = 1.0 / det;
    let tv = org - p0;
    let u = dot(tv, pv) * inv_det;
    let qv = cross(tv, e1);
    let v = dot(dir, qv) * inv_det;
    let t = dot(e2, qv) * inv_det;
    let ok = det != 0.0 && u >= 0.0 && v >= 0.0 && u + v <= 1.0;
    return vec4<f32>(select(-1.0, t, ok), u, v, v0.w);
}

fn safe_inverse(d: vec3<f32>) -> vec3<f32> {
    let tiny = vec3<f32>(1.0e-30);
    return 1.0 / select(d, select(-tiny, tiny, d >= vec3<f32>(0.0)), abs(d) < tiny);
}

// Closest hit with t in (0, t_max), passing through alpha cut-outs.
// `any_hit` stops at the first hit found. Adds the nodes it visits to
// `iterations`.
//
// Cut-outs: the traversal takes every triangle as opaque; where the hit it
// finds may be cut out (TRI_ALPHA) and is (cut_out, lib/textures.wgsl),
// the ray goes on from there, skipping that triangle, at most ALPHA_PASSES
// times (then the last is kept). Testing cut_out inside the leaf loop
// instead doubled the cost of a textured scene with one cut-out screen on
// lavapipe (0.37 to 0.75 s/spp, a development run). A shadow ray takes
// the closest hit too then: going on past an any-hit, not the nearest,
// could skip nearer ones.
fn trace(org: vec3<f32>, dir: vec3<f32>, t_max: f32, any_hit: bool, iterations: ptr<private, u32>) -> Hit {
    let h = trace_cut_outs(org, dir, t_max, any_hit, iterations);
    if BVH_STATS {
        count_ray(any_hit);
    }
    return h;
}

fn trace_cut_outs(org: vec3<f32>, dir: vec3<f32>, t_max: f32, any_hit: bool, iterations: ptr<private, u32>) -> Hit {
    if !HAS_ALPHA {
        return traverse(org, dir, 0.0, NO_HIT, t_max, any_hit, iterations);
    }
    var t_min = 0.0;
    var skip = NO_HIT;
    var h: Hit;
    for (var n = 0u; n < ALPHA_PASSES; n++) {
        *iterations += 1u;
        h = traverse(org, dir, t_min, skip, t_max, false, iterations);
        if h.tri == NO_HIT || (bitcast<u32>(tri_vert(3u * h.tri).w) & TRI_ALPHA) == 0u {
            break;
        }
        if !cut_out(h.tri, vec2<f32>(h.u, h.v), org, dir) {
            break;
        }
        t_min = h.t;
        skip = h.tri;
    }
    return h;
}

const ALPHA_PASSES: u32 = 32u;

// The closest hit with t in (t_min, t_max) (or at t_min itself, past a
// cut-out, for a triangle other than `skip`).
//
// Ylitie et al.'s traversal of the wide hierarchy: a group is a node's
// interior children that the ray entered and are still to visit; the
// nearest is taken, the rest pushed, and the child's own children tested
// at once. The stack holds at most one group a level.
//
// "While-while" (Aila and Laine 2009): the inner loop descends until this
// ray has triangles to test, so on a SIMD device (lavapipe runs 8
// invocations in lockstep) the triangle tests run once for all lanes
// together instead of at every step for any lane.
fn traverse(org: vec3<f32>, dir: vec3<f32>, t_min: f32, skip: u32, t_max: f32, any_hit: bool, iterations: ptr<private, u32>) -> Hit {
    var hit = Hit(t_max, NO_HIT, 0.0, 0.0);
    let inv_dir = safe_inverse(dir);
    let flip = select(0u, 1u, dir.x >= 0.0) | select(0u, 2u, dir.y >= 0.0) | select(0u, 4u, dir.z >= 0.0);
    // The root, as the one interior child (slot 0) of a node before it.
    var group = vec2<u32>(0u, 1u | (1u << flip) << 8u);
    var tri_base = 0u;
    var tris = 0u;
    var stack: Stack;
    // Every loop's back-edges are counted in `iterations` (llvmpipe's
    // limit counts them all).
    loop {
        *iterations += 1u;
        while tris == 0u {
            if (group.y >> 8u) == 0u {
                if stack.size == 0u {
                    break;
                }
                group = pop(&stack);
            }
            let bit = firstLeadingBit(group.y >> 8u);
            group.y ^= 1u << (bit + 8u);
            let slot = bit ^ flip;
            let child = group.x + countOneBits(group.y & ((1u << slot) - 1u));
            if (group.y >> 8u) != 0u {
                push(&stack, group);
            }
            *iterations += 1u;
            if BVH_STATS {
                ray_nodes += 1u;
            }
            let h = child_hits(child, org, inv_dir, flip, t_min, hit.t);
            group = h.group;
            tri_base = h.tri_base;
            tris = h.tris;
        }
        if tris == 0u {
            break;
        }
        while tris != 0u {
            let k = tri_base + firstTrailingBit(tris);
            tris &= tris - 1u;
            *iterations += 1u;
            if BVH_STATS {
                ray_tris += 1u;
            }
            let r = intersect_triangle(k, org, dir);
            let past = select(r.x > 0.0, (r.x > t_min || (r.x == t_min && t_min > 0.0)) && k != skip, HAS_ALPHA);
            if past && r.x < hit.t {
                hit = Hit(r.x, k, r.y, r.z);
            }
        }
        if any_hit && hit.tri != NO_HIT {
            break;
        }
    }
    return hit;
}

// The traversal stack: the newest BVH_STACK_REGS groups in registers
// (newest in .x), older ones in a private array, oldest first, which only
// trees deeper than BVH_STACK_REGS + 1 levels fill. The array is at module
// scope: WGSL zeroes a function's local at every call, which for this one
// made the path tracer 3.5 times slower on lavapipe (docs/lavapipe.md). Eight
// registers measured no faster than four on the 2-million-triangle scene,
// whose tree is 11 levels deep (docs/performance.md).
struct Stack {
    // Each group's child_base, and its masks.
    base: vec4<u32>,
    masks: vec4<u32>,
    size: u32,
}

var<private> bvh_spill: array<vec2<u32>, BVH_STACK - BVH_STACK_REGS>;

fn push(s: ptr<function, Stack>, g: vec2<u32>) {
    if (*s).size >= BVH_STACK_REGS {
        bvh_spill[(*s).size - BVH_STACK_REGS] = vec2<u32>((*s).base.w, (*s).masks.w);
    }
    (*s).base = vec4<u32>(g.x, (*s).base.xyz);
    (*s).masks = vec4<u32>(g.y, (*s).masks.xyz);
    (*s).size += 1u;
}

fn pop(s: ptr<function, Stack>) -> vec2<u32> {
    let g = vec2<u32>((*s).base.x, (*s).masks.x);
    (*s).size -= 1u;
    var oldest = vec2<u32>(0u);
    if (*s).size >= BVH_STACK_REGS {
        oldest = bvh_spill[(*s).size - BVH_STACK_REGS];
    }
    (*s).base = vec4<u32>((*s).base.yzw, oldest.x);
    (*s).masks = vec4<u32>((*s).masks.yzw, oldest.y);
    return g;
}
