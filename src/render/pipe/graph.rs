//! The graph of a render: the joints (`joints.rs`) and, per batch traced
//! into it, a segment that keeps what the sweeps and the resolve read of
//! that batch once its trace buffers are reused: its records' edges in
//! sorted order with the sweeps' chunk spans, its runs (one per joint it
//! has records of), and per path one bit: whether the trace dropped it.
//! Where the budget asks, the segments' runs are merged (compact.rs): the
//! batches' segments then keep their paths alone, and slices of the merged
//! edges, segments of no paths, hold every edge.
//! The resolve traces each path's own camera sample again rather than keep
//! its pixel record (32 bytes a path), and the host sums the path tracer's
//! estimates as each batch is traced (16 bytes a path). A graph of all the
//! render's samples is swept once, every segment against the same values of
//! each level below, and then every segment resolved: no batch sees joint
//! values the others do not.

use super::batch::{BatchBuffers, BlockSums};
use super::compact::{Merge, Merged, Slice};
use crate::gpu::{Buffer, Gpu};
use crate::render::contract::{Params, SWEEP_BLOCK};
use anyhow::Result;

/// Bytes a segment keeps per record with an edge (sorted edge), per run
/// (slot and first position), per SWEEP_BLOCK edges (chunk span), and per
/// 32 paths (dropped bits).
const PER_RECORD: u64 = 16;
const PER_RUN: u64 = 8;
const PER_SPAN: u64 = 8;
const PER_32_PATHS: u64 = 4;

/// Device bytes of a segment of `paths` paths, `records` records and `runs` runs.
pub(super) fn segment_bytes(paths: u64, records: u64, runs: u64) -> u64 {
    PER_32_PATHS * paths.div_ceil(32)
        + PER_RECORD * records
        + PER_RUN * runs
        + PER_SPAN * records.div_ceil(SWEEP_BLOCK as u64)
}

/// One batch's part of the graph.
pub(super) struct Segment {
    /// The batch's tracing parameters (its pixels and samples).
    pub params: Params,
    pub paths: u32,
    pub records: u32,
    pub runs: u32,
    pub longest_run: u32,
    pub dropped: Buffer,
    pub sorted_edges: Buffer,
    pub chunk_spans: Buffer,
    pub run_list: Buffer,
}

impl Segment {
    /// A segment of `paths` paths, `records` edges and `runs` runs, to be
    /// filled from the batch's buffers (passes::record_keep).
    pub fn new(gpu: &Gpu, params: Params, paths: u32, records: u32, runs: u32, longest_run: u32) -> Result<Segment> {
        let make = |bytes: u64, what: &str| gpu.buffer(bytes, what);
        let (p, r) = (paths as u64, records as u64);
        Ok(Segment {
            params,
            paths,
            records,
            runs,
            longest_run,
            dropped: make(PER_32_PATHS * p.div_ceil(32), "a segment's dropped paths")?,
            sorted_edges: make(PER_RECORD * r, "a segment's sorted edges")?,
            chunk_spans: make(PER_SPAN * r.div_ceil(SWEEP_BLOCK as u64), "a segment's chunk spans")?,
            run_list: make(PER_RUN * runs as u64, "a segment's runs")?,
        })
    }

    /// A slice of a merged graph (compact.rs): edges and runs, no paths.
    fn slice(gpu: &Gpu, merged: &Merged, slice: &Slice) -> Result<Segment> {
        let edges = merged.slice_edges(slice);
        let records = edges.len() as u32;
        let seg =
            Segment::new(gpu, bytemuck::Zeroable::zeroed(), 0, records, slice.runs.len() as u32, slice.longest_run)?;
        gpu.upload(&seg.sorted_edges, bytemuck::cast_slice(edges))?;
        gpu.upload(&seg.run_list, bytemuck::cast_slice(&slice.runs))?;
        gpu.upload(&seg.chunk_spans, bytemuck::cast_slice(&slice.spans))?;
        Ok(seg)
    }

    /// Device bytes it holds.
    pub fn bytes(&self) -> u64 {
        [&self.dropped, &self.sorted_edges, &self.chunk_spans, &self.run_list].iter().map(|b| b.size()).sum()
    }

    pub fn view(&self) -> SegmentView<'_> {
        SegmentView {
            params: &self.params,
            paths: self.paths,
            records: self.records,
            runs: self.runs,
            longest_run: self.longest_run,
            sorted: 0,
            own: Own::Retraced { dropped: &self.dropped },
            sorted_edges: &self.sorted_edges,
            chunk_spans: &self.chunk_spans,
            run_list: &self.run_list,
        }
    }
}

/// Merges the runs of the graph's `segments` across them (compact.rs),
/// for a table of `slots` slots: each segment's runs and edges are read
/// back and its device copies freed, in order, and the merged edges become
/// slices of at most `slice_edges` edges, segments of no paths appended to
/// the list; the batches' segments keep their paths (and dropped bits) for
/// the resolve. Returns the graph's device bytes after. Where the host
/// cannot read device memory in place, each readback and upload is staged,
/// one buffer at a time: at most the largest segment's edges, 16 bytes an
/// edge, within the resolve's block sums (20 bytes an edge of the largest
/// segment) that the budget reserved beside the graph and is not holding.
pub(super) fn compact(gpu: &Gpu, segments: &mut Vec<Segment>, slots: u64, slice_edges: u32) -> Result<u64> {
    // (segments emptied by an earlier merge hold nothing to read or free)
    let empty = |s: &Segment| s.records == 0 && s.runs == 0;
    let runs = segments
        .iter()
        .map(|s| {
            if empty(s) {
                return Ok((Vec::new(), 0));
            }
            let mut runs: Vec<[u32; 2]> = gpu.download_as(&s.run_list)?;
            runs.truncate(s.runs as usize);
            Ok((runs, s.records))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut merge = Merge::new(slots as usize, &runs, slice_edges);
    drop(runs);
    for (i, seg) in segments.iter_mut().enumerate() {
        if empty(seg) {
            continue;
        }
        if seg.records > 0 {
            let mut edges: Vec<[u32; 4]> = gpu.download_as(&seg.sorted_edges)?;
            edges.truncate(seg.records as usize);
            merge.place(i, &edges);
        }
        let none = |what: &str| gpu.buffer(0, what);
        (seg.records, seg.runs, seg.longest_run) = (0, 0, 0);
        seg.sorted_edges = none("a segment's sorted edges")?;
        seg.chunk_spans = none("a segment's chunk spans")?;
        seg.run_list = none("a segment's runs")?;
    }
    segments.retain(|s| s.paths > 0);
    let merged = merge.finish();
    for slice in &merged.slices {
        segments.push(Segment::slice(gpu, &merged, slice)?);
    }
    Ok(segments.iter().map(Segment::bytes).sum())
}

/// What the sweeps and the resolve read of one segment: a kept segment's
/// arrays or, swept on its own, the batch's.
#[derive(Clone, Copy)]
pub(super) struct SegmentView<'a> {
    pub params: &'a Params,
    pub paths: u32,
    pub records: u32,
    pub runs: u32,
    pub longest_run: u32,
    /// Which of the batch's ping-pong buffers holds the sorted order (read
    /// only with short segments, which a kept segment never has).
    pub sorted: usize,
    pub own: Own<'a>,
    pub sorted_edges: &'a Buffer,
    pub chunk_spans: &'a Buffer,
    pub run_list: &'a Buffer,
}

impl SegmentView<'_> {
    /// A kept segment's: its edges alone, its runs (slot, start) in
    /// sorted order, its paths' own camera samples traced again.
    pub fn kept(&self) -> bool {
        matches!(self.own, Own::Retraced { .. })
    }
}

/// Where the resolve takes each path's own camera sample from.
#[derive(Clone, Copy)]
pub(super) enum Own<'a> {
    /// The batch's pixel records and path estimates.
    Records { pixel_records: &'a Buffer, path_film: &'a Buffer },
    /// Traced again (`GraphParams::own_retraced`); the paths the trace
    /// dropped, one bit each.
    Retraced { dropped: &'a Buffer },
}

/// The batch's own arrays (its runs in the joints', `run_list`) as a segment.
pub(super) fn batch_view<'a>(
    b: &'a BatchBuffers,
    run_list: &'a Buffer,
    params: &'a Params,
    paths: u32,
    counts: (u32, u32, u32),
    sorted: usize,
) -> SegmentView<'a> {
    let (records, runs, longest_run) = counts;
    SegmentView {
        params,
        paths,
        records,
        runs,
        longest_run,
        sorted,
        own: Own::Records { pixel_records: &b.pixel_records, path_film: &b.path_film },
        sorted_edges: &b.sorted_edges,
        chunk_spans: &b.chunk_spans,
        run_list,
    }
}

/// Where the resolve writes a segment's film samples: per path the film
/// sample, the bias estimate's sample and the paths represented.
pub(super) struct Films<'a> {
    pub film: &'a Buffer,
    pub bias_film: &'a Buffer,
    pub represented: &'a Buffer,
}

/// Films of their own for resolving a graph's segments, which may hold
/// more paths than the batch buffers of the moment.
pub(super) struct FilmBuffers {
    pub film: Buffer,
    pub bias_film: Buffer,
    pub represented: Buffer,
}

impl FilmBuffers {
    pub fn bytes(paths: u64) -> u64 {
        (16 + 16 + 4) * paths
    }

    pub fn new(gpu: &Gpu, paths: u64) -> Result<FilmBuffers> {
        Ok(FilmBuffers {
            film: gpu.readback_buffer(16 * paths, "the graph's film")?,
            bias_film: gpu.readback_buffer(16 * paths, "the graph's bias film")?,
            represented: gpu.readback_buffer(4 * paths, "the graph's path counts")?,
        })
    }

    pub fn bind(&self) -> Films<'_> {
        Films { film: &self.film, bias_film: &self.bias_film, represented: &self.represented }
    }
}

impl BatchBuffers {
    pub fn films(&self) -> Films<'_> {
        Films { film: &self.film, bias_film: &self.bias_film, represented: &self.represented }
    }

    pub fn block_sums(&self) -> BlockSums<'_> {
        BlockSums { run_sums: &self.run_sums, run_unknown: &self.run_unknown }
    }
}

/// Block sums of their own for sweeping segments longer than the batch
/// buffers of the moment (which may have shrunk since they were traced).
pub(super) struct BlockSumBuffers {
    run_sums: Buffer,
    run_unknown: Buffer,
}

impl BlockSumBuffers {
    pub fn bytes(records: u64) -> u64 {
        (16 + 4) * records
    }

    pub fn new(gpu: &Gpu, records: u64) -> Result<BlockSumBuffers> {
        Ok(BlockSumBuffers {
            run_sums: gpu.buffer(16 * records, "the graph's block sums")?,
            run_unknown: gpu.buffer(4 * records, "the graph's block counts")?,
        })
    }

    pub fn bind(&self) -> BlockSums<'_> {
        BlockSums { run_sums: &self.run_sums, run_unknown: &self.run_unknown }
    }
}
