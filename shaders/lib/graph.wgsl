// What pipe casting's kernels share (pipe_trace, pipe_sweep, pipe_hash):
// the value for "no joint" and the counters of their `status` buffer,
// written with integer atomics (order-independent; src/render/pipe.rs
// mirrors the indices).

const NO_JOINT: u32 = 0xffffffffu;
// In a pixel record's flags: x_1 has a record of its own (for --gather).
const FLAG_FIRST_RECORD: u32 = 0x20000000u;

const STATUS_TABLE_FULL: u32 = 0u;
const STATUS_LONGEST_PROBE: u32 = 1u;
const STATUS_LONGEST_RUN: u32 = 2u;
const STATUS_JOINTS: u32 = 3u;
const STATUS_RECORDS: u32 = 4u;
const STATUS_EDGES: u32 = 5u;
const STATUS_NONFINITE_JOINTS: u32 = 6u;
