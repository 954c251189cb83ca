//! A batch's buffers: the bytes per path and per record (which the memory
//! budget, `memory.rs`, sizes batches by) come from the same table that
//! allocates them.

use crate::gpu::{Buffer, Gpu};
use crate::render::contract::{
    GraphParams, PixelRecord, VertexRecord, RADIX_DIGITS, SORT_CHUNK, STATUS_WORDS, SWEEP_BLOCK,
};
use anyhow::Result;

/// What an array of a batch is sized by.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Per {
    Path,
    /// A vertex record slot (light depth - 1 per path).
    Record,
    /// A chunk of the radix sort (SORT_CHUNK record slots).
    SortChunk,
    /// A chunk of the sweeps (SWEEP_BLOCK record slots).
    SweepChunk,
    /// A word of one bit per path (32 paths).
    PathBits,
}

/// (array, what sizes it, bytes each, copies, read back by the host).
type Array = (&'static str, Per, u64, usize, bool);

const PIXEL_RECORDS: Array = ("the pixel records", Per::Path, size_of::<PixelRecord>() as u64, 1, false);
const FILM: Array = ("the film", Per::Path, 16, 1, true);
const PATH_FILM: Array = ("the path tracer's estimates", Per::Path, 16, 1, false);
const BIAS_FILM: Array = ("the bias estimate's film", Per::Path, 16, 1, true);
const REPRESENTED: Array = ("the path counts", Per::Path, 4, 1, true);
const DROPPED: Array = ("the dropped paths' bits", Per::PathBits, 4, 1, false);
const VERTEX_RECORDS: Array = ("the vertex records", Per::Record, size_of::<VertexRecord>() as u64, 1, false);
const RECORD_JOINTS: Array = ("the records' joints", Per::Record, 4, 2, false);
const RECORD_ORDER: Array = ("the sorted records", Per::Record, 4, 2, false);
const HIST: Array = ("the sort histograms", Per::SortChunk, RADIX_DIGITS as u64 * 4, 1, false);
const SCAN: Array = ("the sort scan", Per::SortChunk, 4, 1, false);
const RUN_SUMS: Array = ("the sweeps' block sums", Per::Record, 16, 1, false);
const RUN_UNKNOWN: Array = ("the sweeps' block counts", Per::Record, 4, 1, false);
const SORTED_EDGES: Array = ("the sorted edges", Per::Record, 16, 1, false);
const CHUNK_SPANS: Array = ("the sweeps' chunk spans", Per::SweepChunk, 8, 1, false);
/// Only with short segments on (a 16-byte stand-in otherwise): the values
/// the sweeps keep per level for the next records of short edges.
const RECORD_VALUES: Array = ("the short edges' record values", Per::Record, 16, 2, false);

const ARRAYS: [Array; 15] = [
    PIXEL_RECORDS,
    FILM,
    PATH_FILM,
    BIAS_FILM,
    REPRESENTED,
    DROPPED,
    VERTEX_RECORDS,
    RECORD_JOINTS,
    RECORD_ORDER,
    HIST,
    SCAN,
    RUN_SUMS,
    RUN_UNKNOWN,
    SORTED_EDGES,
    CHUNK_SPANS,
];

/// The buffers of one batch of paths, each named as the kernels bind it.
pub(super) struct BatchBuffers {
    /// Record slots (positions of the sorted order) the buffers hold.
    pub records: u64,
    pub graph: Buffer,
    pub status: Buffer,
    pub pixel_records: Buffer,
    pub vertex_records: Buffer,
    /// The sort's ping-pong pairs: each record's joint and its index.
    pub record_joints: [Buffer; 2],
    pub record_order: [Buffer; 2],
    pub hist: Buffer,
    pub scan: Buffer,
    pub run_sums: Buffer,
    pub run_unknown: Buffer,
    pub sorted_edges: Buffer,
    pub chunk_spans: Buffer,
    /// Per level's parity: V of the short edges' next records.
    pub record_values: [Buffer; 2],
    pub film: Buffer,
    /// Per path: the path tracer's estimate (from the trace), and its own
    /// camera sample's estimate less it (the bias estimate's).
    pub path_film: Buffer,
    pub bias_film: Buffer,
    pub represented: Buffer,
    /// One bit per path: dropped by the trace as non-finite.
    pub dropped: Buffer,
}

impl BatchBuffers {
    /// Device bytes per path with `slots` vertex records each, with or
    /// without short segments.
    pub fn bytes_per_path(slots: u32, short: bool) -> u64 {
        let arrays = ARRAYS.iter().chain(short.then_some(&RECORD_VALUES));
        let sum = |per: Per| -> u64 {
            arrays.clone().filter(|a| a.1 == per).map(|&(_, _, bytes, copies, _)| bytes * copies as u64).sum()
        };
        let records = slots as u64;
        sum(Per::Path)
            + sum(Per::PathBits).div_ceil(32)
            + records * sum(Per::Record)
            + (records * sum(Per::SortChunk)).div_ceil(SORT_CHUNK as u64)
            + (records * sum(Per::SweepChunk)).div_ceil(SWEEP_BLOCK as u64)
    }

    pub fn new(gpu: &Gpu, paths: u64, slots: u32, short: bool) -> Result<BatchBuffers> {
        let records = paths * slots as u64;
        let chunks = records.div_ceil(SORT_CHUNK as u64);
        let make = |(what, per, bytes, copies, readback): Array| -> Result<Vec<Buffer>> {
            let n = match per {
                Per::Path => paths,
                Per::Record => records,
                Per::SortChunk => chunks,
                Per::SweepChunk => records.div_ceil(SWEEP_BLOCK as u64),
                Per::PathBits => paths.div_ceil(32),
            };
            (0..copies)
                .map(|_| if readback { gpu.readback_buffer(n * bytes, what) } else { gpu.buffer(n * bytes, what) })
                .collect()
        };
        let one = |a: Array| -> Result<Buffer> { Ok(make(a)?.remove(0)) };
        let two = |a: Array| -> Result<[Buffer; 2]> {
            let mut v = make(a)?;
            Ok([v.remove(0), v.remove(0)])
        };
        Ok(BatchBuffers {
            records,
            graph: gpu.buffer(std::mem::size_of::<GraphParams>() as u64, "the graph parameters")?,
            status: gpu.readback_buffer(STATUS_WORDS as u64 * 4, "the pipe-casting counters")?,
            pixel_records: one(PIXEL_RECORDS)?,
            vertex_records: one(VERTEX_RECORDS)?,
            record_joints: two(RECORD_JOINTS)?,
            record_order: two(RECORD_ORDER)?,
            hist: one(HIST)?,
            scan: one(SCAN)?,
            run_sums: one(RUN_SUMS)?,
            run_unknown: one(RUN_UNKNOWN)?,
            sorted_edges: one(SORTED_EDGES)?,
            chunk_spans: one(CHUNK_SPANS)?,
            record_values: if short {
                two(RECORD_VALUES)?
            } else {
                [gpu.buffer(16, RECORD_VALUES.0)?, gpu.buffer(16, RECORD_VALUES.0)?]
            },
            film: one(FILM)?,
            path_film: one(PATH_FILM)?,
            bias_film: one(BIAS_FILM)?,
            represented: one(REPRESENTED)?,
            dropped: one(DROPPED)?,
        })
    }
}

/// Where the sweeps of levels d >= 1 write their blocks' sums: one entry
/// per sorted position of the largest segment swept.
#[derive(Clone, Copy)]
pub(super) struct BlockSums<'a> {
    pub run_sums: &'a Buffer,
    pub run_unknown: &'a Buffer,
}
