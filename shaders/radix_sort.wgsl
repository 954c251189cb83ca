// Groups pipe casting's vertex records by joint with a stable LSD radix sort
// of (joint, record index), RADIX_BITS bits a round, so that every joint's
// records come out in record order and its sums are the same, bit for bit,
// for the same seed. Each chunk of SORT_CHUNK records is counted and
// scattered in order by one invocation (stable by construction, and far
// below llvmpipe's 65535 loop iterations per invocation); the digit
// histograms (digit-major, chunk minor) are scanned in three steps. A round
// is count, scan_reduce, scan_top, scan_apply, scatter; then `mark_runs` marks
// where each joint's run of sorted records starts and ends, and `list_runs`
// lists the runs (the sweeps fold one joint per run) and finds the longest
// (the host sizes the sweeps' fold windows by it).

var<immediate> sort: SortParams;

@group(0) @binding(0) var<storage, read> keys_in: array<u32>;
@group(0) @binding(1) var<storage, read> vals_in: array<u32>;
@group(0) @binding(2) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(3) var<storage, read_write> vals_out: array<u32>;
@group(0) @binding(4) var<storage, read_write> hist: array<u32>;
@group(0) @binding(5) var<storage, read_write> scan: array<u32>;
// Per joint: [start, end) of its sorted records (zeroed before `mark_runs`).
@group(0) @binding(6) var<storage, read_write> ranges: array<vec2<u32>>;
@group(0) @binding(7) var<storage, read_write> status: array<atomic<u32>>;
// The batch's runs, one per joint it has records of (`list_runs`).
@group(0) @binding(8) var<storage, read_write> runs: array<vec4<u32>>;

fn digit(key: u32) -> u32 {
    return (key >> sort.shift) & (RADIX_DIGITS - 1u);
}

// Per chunk: how many of its keys have each digit.
@compute @workgroup_size(WORKGROUP_SIZE)
fn count(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= sort.chunks {
        return;
    }
    for (var d = 0u; d < RADIX_DIGITS; d++) {
        hist[d * sort.chunks + i] = 0u;
    }
    let end = min(sort.count, (i + 1u) * SORT_CHUNK);
    for (var r = i * SORT_CHUNK; r < end; r++) {
        let h = digit(keys_in[r]) * sort.chunks + i;
        hist[h] += 1u;
    }
}

// Per scan block: the sum of its histogram entries.
@compute @workgroup_size(WORKGROUP_SIZE)
fn scan_reduce(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= sort.blocks {
        return;
    }
    var sum = 0u;
    let end = min(sort.hist_len, (i + 1u) * SCAN_BLOCK);
    for (var h = i * SCAN_BLOCK; h < end; h++) {
        sum += hist[h];
    }
    scan[i] = sum;
}

// One invocation: the exclusive scan of the block sums.
@compute @workgroup_size(WORKGROUP_SIZE)
fn scan_top(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    if invocation(gid, groups) > 0u {
        return;
    }
    var sum = 0u;
    for (var b = 0u; b < sort.blocks; b++) {
        let v = scan[b];
        scan[b] = sum;
        sum += v;
    }
}

// Per scan block: the exclusive scan of its entries from its block's offset.
@compute @workgroup_size(WORKGROUP_SIZE)
fn scan_apply(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= sort.blocks {
        return;
    }
    var sum = scan[i];
    let end = min(sort.hist_len, (i + 1u) * SCAN_BLOCK);
    for (var h = i * SCAN_BLOCK; h < end; h++) {
        let v = hist[h];
        hist[h] = sum;
        sum += v;
    }
}

// Per chunk: its records to their sorted positions, in order.
@compute @workgroup_size(WORKGROUP_SIZE)
fn scatter(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= sort.chunks {
        return;
    }
    let end = min(sort.count, (i + 1u) * SORT_CHUNK);
    for (var r = i * SORT_CHUNK; r < end; r++) {
        let key = keys_in[r];
        let h = digit(key) * sort.chunks + i;
        let at = hist[h];
        hist[h] = at + 1u;
        keys_out[at] = key;
        vals_out[at] = select(vals_in[r], r, sort.first != 0u);
    }
}

// Per sorted record: marks the start and end of its joint's run.
@compute @workgroup_size(WORKGROUP_SIZE)
fn mark_runs(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= sort.count {
        return;
    }
    let key = keys_in[i];
    if key >= sort.invalid_key {
        return;
    }
    if i == 0u || keys_in[i - 1u] != key {
        ranges[key].x = i;
    }
    if i + 1u == sort.count || keys_in[i + 1u] != key {
        ranges[key].y = i + 1u;
    }
}

// Per joint (sort.count = table slots): the joints this batch has records
// of, listed in `runs` as (slot, start, end, 0) in any order (each joint's
// fold is its own: the order changes no sum), their count in STATUS_RUNS,
// and the longest run into STATUS_LONGEST_RUN.
@compute @workgroup_size(WORKGROUP_SIZE)
fn list_runs(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let j = invocation(gid, groups);
    if j >= sort.count {
        return;
    }
    let run = ranges[j];
    if run.y > run.x {
        atomicMax(&status[STATUS_LONGEST_RUN], run.y - run.x);
        runs[atomicAdd(&status[STATUS_RUNS], 1u)] = vec4<u32>(j, run.x, run.y, 0u);
    }
}
