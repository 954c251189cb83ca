// Stackless BVH traversal over miss links (see src/scene/bvh.rs): closest
// hit and any hit.

struct Hit {
    t: f32,
    // NO_HIT when nothing was hit.
    tri: u32,
    u: f32,
    v: f32,
}

// Node i of the flattened hierarchy. Two vec4 loads: lavapipe fetches each
// load lane by lane, so fewer, wider loads are much cheaper than the
// struct's four.
fn bvh_node(i: u32) -> BvhNode {
    let lo_miss = bvh_word(2u * i);
    let hi_leaf = bvh_word(2u * i + 1u);
    return BvhNode(lo_miss.xyz, bitcast<u32>(lo_miss.w), hi_leaf.xyz, bitcast<u32>(hi_leaf.w));
}

// Slab test: true when the ray is inside the box somewhere in [t_min, t_max].
fn box_hit(lo: vec3<f32>, hi: vec3<f32>, org: vec3<f32>, inv_dir: vec3<f32>, t_min: f32, t_max: f32) -> bool {
    let t0 = (lo - org) * inv_dir;
    let t1 = (hi - org) * inv_dir;
    let tn = min(t0, t1);
    let tf = max(t0, t1);
    let t_near = max(max(tn.x, tn.y), max(tn.z, t_min));
    // The factor absorbs rounding in the slab distances (Ize 2013).
    let t_far = min(min(tf.x, tf.y), min(tf.z, t_max)) * 1.00000024;
    return t_near <= t_far;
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
    if !HAS_ALPHA {
        return traverse(org, dir, 0.0, NO_HIT, t_max, any_hit, iterations);
    }
    var t_min = 0.0;
    var skip = NO_HIT;
    var h: Hit;
    for (var n = 0u; n < ALPHA_PASSES; n++) {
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
// "While-while" traversal (Aila and Laine 2009): the inner loop steps
// through nodes until this ray reaches a leaf whose box it enters, so on a
// SIMD device (lavapipe runs 8 invocations in lockstep) the triangle tests
// run once for all lanes together instead of at every step for any lane.
fn traverse(org: vec3<f32>, dir: vec3<f32>, t_min: f32, skip: u32, t_max: f32, any_hit: bool, iterations: ptr<private, u32>) -> Hit {
    var hit = Hit(t_max, NO_HIT, 0.0, 0.0);
    let inv_dir = safe_inverse(dir);
    var i = 0u;
    var leaf = 0u;
    loop {
        // Find the next leaf this ray enters.
        while i != BVH_END {
            let node = bvh_node(i);
            *iterations += 1u;
            if !box_hit(node.lo, node.hi, org, inv_dir, t_min, hit.t) {
                i = node.miss;
            } else if node.leaf == 0u {
                i += 1u;
            } else {
                leaf = node.leaf;
                i = node.miss;
                break;
            }
        }
        if leaf == 0u {
            break;
        }
        let first = leaf >> BVH_LEAF_SHIFT;
        let count = leaf & BVH_LEAF_COUNT_MASK;
        leaf = 0u;
        for (var k = 0u; k < count; k++) {
            let r = intersect_triangle(first + k, org, dir);
            let past = select(r.x > 0.0, (r.x > t_min || (r.x == t_min && t_min > 0.0)) && first + k != skip, HAS_ALPHA);
            if past && r.x < hit.t {
                hit = Hit(r.x, first + k, r.y, r.z);
            }
        }
        if any_hit && hit.tri != NO_HIT {
            break;
        }
    }
    return hit;
}
