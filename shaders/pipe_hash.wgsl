// Table maintenance for pipe casting (src/render/pipe/joints.rs): inserting
// a list of keys (the hash tests), packing cells into keys (the key-packing
// test), and growing a table by rehashing its keys into a larger one
// (`insert` over the old table's slots) and moving each joint's persistent
// data to its new slot (`move_vec4`, `move_scalar`), and the slots that the
// graph's segments name (`remap_edges`, `remap_runs`).

var<immediate> hash: HashParams;

// insert: tagged keys to insert (entries whose high word is EMPTY_KEY are
// skipped, as in an old table); pack: per cell (x, y, z, kind << 8 |
// level << 4 | bucket), and the keys come back here.
@group(0) @binding(0) var<storage, read_write> keys: array<vec2<u32>>;
// Two words per slot (lib/hash.wgsl).
@group(0) @binding(1) var<storage, read_write> table: array<atomic<u32>>;
// insert: the slot each key landed in (NO_SLOT for empty or full); the
// moves read it as the map from old slot to new slot.
@group(0) @binding(2) var<storage, read_write> slots: array<u32>;
@group(0) @binding(3) var<storage, read_write> status: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read> move_src: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> move_dst: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> move_scalar_src: array<f32>;
@group(0) @binding(7) var<storage, read_write> move_scalar_dst: array<f32>;
@group(0) @binding(8) var<storage, read> cells: array<vec4<u32>>;
// A segment's sorted edges (destination slot + 1 under the flags in w) or
// (remap_pairs) its runs (slot in x), renamed to the grown table's slots (its pixels
// find j(x_1) by its key in the resolve).
@group(0) @binding(9) var<storage, read_write> remap: array<vec4<u32>>;
// A kept segment's runs, (slot, first position) each.
@group(0) @binding(10) var<storage, read_write> remap_pairs: array<vec2<u32>>;

var<private> loop_iterations: u32;

@compute @workgroup_size(WORKGROUP_SIZE)
fn insert(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= hash.count {
        return;
    }
    let key = keys[i];
    var slot = NO_SLOT;
    if key.x != EMPTY_KEY {
        slot = insert_key(key, hash.mask, hash.max_probe, &loop_iterations);
    }
    slots[i] = slot;
    flush_probe_length();
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn pack(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= hash.count {
        return;
    }
    let c = cells[i];
    keys[i] = cell_key(c.w >> 8u, (c.w >> 4u) & 0xfu, c.xyz, c.w & 0xfu);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn move_vec4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= hash.count {
        return;
    }
    let to = slots[i];
    if to != NO_SLOT {
        move_dst[to] = move_src[i];
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn move_scalar(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= hash.count {
        return;
    }
    let to = slots[i];
    if to != NO_SLOT {
        move_scalar_dst[to] = move_scalar_src[i];
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn remap_edges(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= hash.count {
        return;
    }
    let w = remap[i].w;
    let dest = w & DEST_MASK;
    if dest != 0u {
        remap[i].w = (w & ~DEST_MASK) | (slots[dest - 1u] + 1u);
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn remap_runs(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= hash.count {
        return;
    }
    remap_pairs[i].x = slots[remap_pairs[i].x];
}
