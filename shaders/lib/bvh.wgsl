// BVH traversal with a short stack, closest hit and any hit.

const BVH_STACK: u32 = 64u;
const INTERIOR: u32 = 0x80000000u;

struct Hit {
    t: f32,
    tri: u32,
    u: f32,
    v: f32,
}

const NO_HIT: u32 = 0xffffffffu;

// Slab test; returns the entry distance or a huge value when missed.
fn box_entry(lo: vec3<f32>, hi: vec3<f32>, org: vec3<f32>, inv_dir: vec3<f32>, t_max: f32) -> f32 {
    let t0 = (lo - org) * inv_dir;
    let t1 = (hi - org) * inv_dir;
    let tn = min(t0, t1);
    let tf = max(t0, t1);
    let t_near = max(max(tn.x, tn.y), max(tn.z, 0.0));
    // The factor absorbs rounding in the slab distances (Ize 2013).
    let t_far = min(min(tf.x, tf.y), min(tf.z, t_max)) * 1.00000024;
    return select(3.0e38, t_near, t_near <= t_far);
}

// Moller-Trumbore; x = t (or a negative value when missed), y, z = barycentrics.
fn intersect_triangle(tri: u32, org: vec3<f32>, dir: vec3<f32>) -> vec3<f32> {
    let p0 = tri_verts[3u * tri].xyz;
    let e1 = tri_verts[3u * tri + 1u].xyz - p0;
    let e2 = tri_verts[3u * tri + 2u].xyz - p0;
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
fn trace(org: vec3<f32>, dir: vec3<f32>, t_max: f32, any_hit: bool) -> Hit {
    var hit = Hit(t_max, NO_HIT, 0.0, 0.0);
    let inv_dir = safe_inverse(dir);
    var stack: array<u32, BVH_STACK>;
    var sp = 0u;
    var node_index = 0u;
    if box_entry(bvh_nodes[0].lo, bvh_nodes[0].hi, org, inv_dir, hit.t) > 1.0e38 {
        return hit;
    }
    loop {
        let node = bvh_nodes[node_index];
        if (node.b & INTERIOR) != 0u {
            let first = node_index + 1u;
            let second = node.a;
            let c0 = bvh_nodes[first];
            let c1 = bvh_nodes[second];
            let d0 = box_entry(c0.lo, c0.hi, org, inv_dir, hit.t);
            let d1 = box_entry(c1.lo, c1.hi, org, inv_dir, hit.t);
            let hit0 = d0 < 1.0e38;
            let hit1 = d1 < 1.0e38;
            if hit0 && hit1 {
                let near = select(second, first, d0 <= d1);
                let far = select(first, second, d0 <= d1);
                stack[sp] = far;
                sp += 1u;
                node_index = near;
                continue;
            }
            if hit0 {
                node_index = first;
                continue;
            }
            if hit1 {
                node_index = second;
                continue;
            }
        } else {
            for (var i = 0u; i < node.b; i++) {
                let tri = node.a + i;
                let r = intersect_triangle(tri, org, dir);
                if r.x > 0.0 && r.x < hit.t {
                    hit = Hit(r.x, tri, r.y, r.z);
                }
            }
            if any_hit && hit.tri != NO_HIT {
                return hit;
            }
        }
        // Pop the next node whose box the current hit has not ruled out.
        loop {
            if sp == 0u {
                return hit;
            }
            sp -= 1u;
            node_index = stack[sp];
            let n = bvh_nodes[node_index];
            if box_entry(n.lo, n.hi, org, inv_dir, hit.t) < 1.0e38 {
                break;
            }
        }
    }
    return hit;
}
