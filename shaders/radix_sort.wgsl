// Groups pipe casting's vertex records by joint with a stable LSD radix sort
// of (joint, record index), 8 bits a pass, so that every joint's records
// come out in record order and its sums are the same, bit for bit, for the
// same seed. Each chunk of CHUNK records is counted and scattered in order by
// one invocation (stable by construction, and far below llvmpipe's 65535
// loop iterations per invocation); the digit histograms (digit-major, chunk
// minor) are scanned in three steps. Then RANGES marks where each joint's
// run of sorted records starts and ends.

override STEP: u32 = 0u;
const STEP_COUNT: u32 = 0u;
const STEP_SCAN_REDUCE: u32 = 1u;
const STEP_SCAN_TOP: u32 = 2u;
const STEP_SCAN_APPLY: u32 = 3u;
const STEP_SCATTER: u32 = 4u;
const STEP_RANGES: u32 = 5u;

const CHUNK: u32 = 1024u;
const SCAN_BLOCK: u32 = 256u;

struct SortParams {
    // Records to sort.
    count: u32,
    // Bit offset of this pass's digit.
    shift: u32,
    chunks: u32,
    // 1 on the first pass: the values are the record indices themselves.
    first: u32,
    // Histogram entries (256 * chunks) and scan blocks.
    hist_len: u32,
    blocks: u32,
    // Keys at or above this (unused record slots) belong to no joint.
    invalid_key: u32,
}

var<immediate> sp: SortParams;

@group(0) @binding(0) var<storage, read> keys_in: array<u32>;
@group(0) @binding(1) var<storage, read> vals_in: array<u32>;
@group(0) @binding(2) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(3) var<storage, read_write> vals_out: array<u32>;
@group(0) @binding(4) var<storage, read_write> hist: array<u32>;
@group(0) @binding(5) var<storage, read_write> partials: array<u32>;
// Per joint: [start, end) of its sorted records (zeroed before RANGES).
@group(0) @binding(6) var<storage, read_write> ranges: array<vec2<u32>>;

fn digit(key: u32) -> u32 {
    return (key >> sp.shift) & 255u;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 64u;
    if STEP == STEP_COUNT {
        if i >= sp.chunks {
            return;
        }
        for (var d = 0u; d < 256u; d++) {
            hist[d * sp.chunks + i] = 0u;
        }
        let end = min(sp.count, (i + 1u) * CHUNK);
        for (var r = i * CHUNK; r < end; r++) {
            let h = digit(keys_in[r]) * sp.chunks + i;
            hist[h] += 1u;
        }
    } else if STEP == STEP_SCAN_REDUCE {
        if i >= sp.blocks {
            return;
        }
        var sum = 0u;
        let end = min(sp.hist_len, (i + 1u) * SCAN_BLOCK);
        for (var h = i * SCAN_BLOCK; h < end; h++) {
            sum += hist[h];
        }
        partials[i] = sum;
    } else if STEP == STEP_SCAN_TOP {
        if i > 0u {
            return;
        }
        var sum = 0u;
        for (var b = 0u; b < sp.blocks; b++) {
            let v = partials[b];
            partials[b] = sum;
            sum += v;
        }
    } else if STEP == STEP_SCAN_APPLY {
        if i >= sp.blocks {
            return;
        }
        var sum = partials[i];
        let end = min(sp.hist_len, (i + 1u) * SCAN_BLOCK);
        for (var h = i * SCAN_BLOCK; h < end; h++) {
            let v = hist[h];
            hist[h] = sum;
            sum += v;
        }
    } else if STEP == STEP_SCATTER {
        if i >= sp.chunks {
            return;
        }
        let end = min(sp.count, (i + 1u) * CHUNK);
        for (var r = i * CHUNK; r < end; r++) {
            let key = keys_in[r];
            let h = digit(key) * sp.chunks + i;
            let at = hist[h];
            hist[h] = at + 1u;
            keys_out[at] = key;
            vals_out[at] = select(vals_in[r], r, sp.first != 0u);
        }
    } else {
        if i >= sp.count {
            return;
        }
        let key = keys_in[i];
        if key >= sp.invalid_key {
            return;
        }
        if i == 0u || keys_in[i - 1u] != key {
            ranges[key].x = i;
        }
        if i + 1u == sp.count || keys_in[i + 1u] != key {
            ranges[key].y = i + 1u;
        }
    }
}
