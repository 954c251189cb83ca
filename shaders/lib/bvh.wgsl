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

// Slab test: true when the ray enters the box before t_max.
fn box_hit(lo: vec3<f32>, hi: vec3<f32>, org: vec3<f32>, inv_dir: vec3<f32>, t_max: f32) -> bool {
    let t0 = (lo - org) * inv_dir;
    let t1 = (hi - org) * inv_dir;
    let tn = min(t0, t1);
    let tf = max(t0, t1);
    let t_near = max(max(tn.x, tn.y), max(tn.z, 0.0));
    // The factor absorbs rounding in the slab distances (Ize 2013).
    let t_far = min(min(tf.x, tf.y), min(tf.z, t_max)) * 1.00000024;
    return t_near <= t_far;
}

// Moller-Trumbore; x = t (or a negative value when missed), y, z = barycentrics.
fn intersect_triangle(tri: u32, org: vec3<f32>, dir: vec3<f32>) -> vec3<f32> {
    let p0 = tri_vert(3u * tri).xyz;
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
    return vec3<f32>(select(-1.0, t, ok), u, v);
}

fn safe_inverse(d: vec3<f32>) -> vec3<f32> {
    let tiny = vec3<f32>(1.0e-30);
    return 1.0 / select(d, select(-tiny, tiny, d >= vec3<f32>(0.0)), abs(d) < tiny);
}

// Closest hit with t in (0, t_max). `any_hit` stops at the first hit found.
// Adds the nodes it visits to `iterations`.
//
// "While-while" traversal (Aila and Laine 2009): the inner loop steps
// through nodes until this ray reaches a leaf whose box it enters, so on a
// SIMD device (lavapipe runs 8 invocations in lockstep) the triangle tests
// run once for all lanes together instead of at every step for any lane.
fn trace(org: vec3<f32>, dir: vec3<f32>, t_max: f32, any_hit: bool, iterations: ptr<private, u32>) -> Hit {
    var hit = Hit(t_max, NO_HIT, 0.0, 0.0);
    let inv_dir = safe_inverse(dir);
    var i = 0u;
    var leaf = 0u;
    loop {
        // Find the next leaf this ray enters.
        while i != BVH_END {
            let node = bvh_node(i);
            *iterations += 1u;
            if !box_hit(node.lo, node.hi, org, inv_dir, hit.t) {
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
            if r.x > 0.0 && r.x < hit.t {
                hit = Hit(r.x, first + k, r.y, r.z);
            }
        }
        if any_hit && hit.tri != NO_HIT {
            break;
        }
    }
    return hit;
}
