// An invocation's index in a one-dimensional dispatch. The GPU layer splits
// a dispatch larger than the device's workgroup count limit into rows of
// `groups.x` workgroups (src/gpu/mod.rs), so the index spans both axes;
// invocations past the requested count return at once.

fn invocation(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * WORKGROUP_SIZE;
}
