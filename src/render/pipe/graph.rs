//! The graph of a render: the joints (`joints.rs`) and, per batch traced
//! into it, a segment that keeps what the sweeps and the resolve read of
//! that batch once its trace buffers are reused: its records' edges in
//! sorted order with the sweeps' chunk spans, its runs (one per joint it
//! has records of), and per path the pixel record and the path tracer's
//! estimate. A graph of all the render's samples is swept once, every
//! segment against the same values of each level below, and then every
//! segment resolved: no batch sees joint values the others do not.

use super::batch::BatchBuffers;
use super::joints::Joints;
use crate::gpu::{Buffer, Gpu, Recording};
use crate::render::contract::{Params, SWEEP_BLOCK};
use anyhow::Result;

/// Bytes a segment keeps per path (pixel record, path estimate), per
/// record (sorted edge), per run, and per SWEEP_BLOCK records (chunk span).
const PER_PATH: u64 = 32 + 16;
const PER_RECORD: u64 = 16;
const PER_RUN: u64 = 16;
const PER_SPAN: u64 = 8;

/// Device bytes of a segment of `paths` paths, `records` records and `runs` runs.
pub(super) fn segment_bytes(paths: u64, records: u64, runs: u64) -> u64 {
    PER_PATH * paths + PER_RECORD * records + PER_RUN * runs + PER_SPAN * records.div_ceil(SWEEP_BLOCK as u64)
}

/// One batch's part of the graph.
pub(super) struct Segment {
    /// The batch's tracing parameters (its pixels and samples).
    pub params: Params,
    pub paths: u32,
    pub records: u32,
    pub runs: u32,
    pub longest_run: u32,
    pub pixel_records: Buffer,
    pub path_film: Buffer,
    pub sorted_edges: Buffer,
    pub chunk_spans: Buffer,
    pub run_list: Buffer,
}

impl Segment {
    /// A segment of the sizes the batch's counters gave, to be filled by
    /// `keep` from the batch's buffers.
    pub fn new(gpu: &Gpu, params: Params, paths: u32, records: u32, runs: u32, longest_run: u32) -> Result<Segment> {
        let make = |bytes: u64, what: &str| gpu.buffer(bytes, what);
        let (p, r) = (paths as u64, records as u64);
        Ok(Segment {
            params,
            paths,
            records,
            runs,
            longest_run,
            pixel_records: make(32 * p, "a segment's pixel records")?,
            path_film: make(16 * p, "a segment's path estimates")?,
            sorted_edges: make(PER_RECORD * r, "a segment's sorted edges")?,
            chunk_spans: make(PER_SPAN * r.div_ceil(SWEEP_BLOCK as u64), "a segment's chunk spans")?,
            run_list: make(PER_RUN * runs as u64, "a segment's runs")?,
        })
    }

    pub fn bytes(&self) -> u64 {
        segment_bytes(self.paths as u64, self.records as u64, self.runs as u64)
    }

    /// Copies the batch's arrays in (its runs from the joints').
    pub fn keep(&self, r: &mut Recording, b: &BatchBuffers, joints: &Joints) {
        let (p, n) = (self.paths as u64, self.records as u64);
        r.copy(&b.pixel_records, &self.pixel_records, 32 * p);
        r.copy(&b.path_film, &self.path_film, 16 * p);
        r.copy(&b.sorted_edges, &self.sorted_edges, PER_RECORD * n);
        r.copy(&b.chunk_spans, &self.chunk_spans, PER_SPAN * n.div_ceil(SWEEP_BLOCK as u64));
        r.copy(&joints.runs, &self.run_list, PER_RUN * self.runs as u64);
    }

    pub fn view(&self) -> SegmentView<'_> {
        SegmentView {
            params: &self.params,
            paths: self.paths,
            records: self.records,
            runs: self.runs,
            longest_run: self.longest_run,
            sorted: 0,
            pixel_records: &self.pixel_records,
            path_film: &self.path_film,
            sorted_edges: &self.sorted_edges,
            chunk_spans: &self.chunk_spans,
            run_list: &self.run_list,
        }
    }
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
    pub pixel_records: &'a Buffer,
    pub path_film: &'a Buffer,
    pub sorted_edges: &'a Buffer,
    pub chunk_spans: &'a Buffer,
    pub run_list: &'a Buffer,
}

/// The batch's own arrays (its runs in the joints') as a segment.
pub(super) fn batch_view<'a>(
    b: &'a BatchBuffers,
    joints: &'a Joints,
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
        pixel_records: &b.pixel_records,
        path_film: &b.path_film,
        sorted_edges: &b.sorted_edges,
        chunk_spans: &b.chunk_spans,
        run_list: &joints.runs,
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
}
