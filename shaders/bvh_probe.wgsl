// Test kernel: closest hits of a batch of rays, for cross-checking the BVH
// traversal against a CPU brute-force intersector.

@group(0) @binding(16) var<storage, read> probe_rays: array<RayQuery>;
// Per ray: (t, triangle, u, v) as bits; triangle = NO_HIT on a miss.
@group(0) @binding(17) var<storage, read_write> probe_hits: array<vec4<u32>>;

var<private> loop_iterations: u32;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= arrayLength(&probe_rays) {
        return;
    }
    let r = probe_rays[i];
    let h = trace(r.org.xyz, r.dir.xyz, r.dir.w, false, &loop_iterations);
    probe_hits[i] = vec4<u32>(bitcast<u32>(h.t), h.tri, bitcast<u32>(h.u), bitcast<u32>(h.v));
    flush_bvh_stats();
}
