// Table maintenance for pipe casting (src/render/pipe.rs): inserting a list
// of keys (the hash tests), and growing a table by rehashing its keys into a
// larger one and moving each joint's persistent data to its new slot.

override STEP: u32 = 0u;
const STEP_INSERT: u32 = 0u;
const STEP_MOVE: u32 = 1u;
const STEP_MOVE_SCALAR: u32 = 2u;

struct HashParams {
    count: u32,
    mask: u32,
    max_probe: u32,
}

var<immediate> hp: HashParams;

// INSERT: keys to insert (EMPTY_KEY entries are skipped, as in an old table).
@group(0) @binding(0) var<storage, read> keys: array<u32>;
@group(0) @binding(1) var<storage, read_write> table: array<atomic<u32>>;
// INSERT: the slot each key landed in (NO_SLOT for empty or full);
// MOVE: the map from old slot to new slot.
@group(0) @binding(2) var<storage, read_write> slots: array<u32>;
@group(0) @binding(3) var<storage, read_write> status: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read> move_src: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> move_dst: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> move_scalar_src: array<f32>;
@group(0) @binding(7) var<storage, read_write> move_scalar_dst: array<f32>;

var<private> steps: u32;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 64u;
    if i >= hp.count {
        return;
    }
    if STEP == STEP_INSERT {
        let key = keys[i];
        var slot = NO_SLOT;
        if key != EMPTY_KEY {
            slot = insert_key(key, hp.mask, hp.max_probe, &steps);
        }
        slots[i] = slot;
        flush_probe_length();
    } else {
        let to = slots[i];
        if to != NO_SLOT {
            if STEP == STEP_MOVE {
                move_dst[to] = move_src[i];
            } else {
                move_scalar_dst[to] = move_scalar_src[i];
            }
        }
    }
}
