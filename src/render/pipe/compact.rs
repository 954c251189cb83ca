//! Merging a graph's runs across its segments, on the host. Each batch's
//! segment holds one run per joint it has records of, so a joint reached
//! by every batch has a run in every segment: at the thesis's fine grid
//! (grid 256, 840 K joints, about 1.7 edges a run) the runs of a 512x512,
//! 64-spp graph take 29 M runs' 8 bytes beside its edges' 16 each. Merged,
//! a joint has one run (or one per slice it spans): its edges from every
//! segment, in segment order and each segment's order within, so every
//! level sums the same terms, only in other blocks (docs/pipe-casting.md,
//! "Batches and memory"). The merged edges are cut into slices of at most
//! `slice_edges`, each a segment of its own to the sweeps (no paths), whose
//! blocks are counted anew from each run's start as `keep_edges` counts a
//! batch's (pipe_sweep.wgsl).

use crate::render::contract::{BLOCK_END, SWEEP_BLOCK};

/// One slice of a merged graph: its edges (`Merged::edges` in `range`),
/// its runs as (slot, first position) in slot order, the sweeps' chunk
/// spans and its longest run.
pub(super) struct Slice {
    pub range: std::ops::Range<usize>,
    pub runs: Vec<[u32; 2]>,
    pub spans: Vec<[u32; 2]>,
    pub longest_run: u32,
}

/// A merged graph: every edge in merged order, and its slices.
pub(super) struct Merged {
    pub edges: Vec<[u32; 4]>,
    pub slices: Vec<Slice>,
}

impl Merged {
    pub fn slice_edges(&self, slice: &Slice) -> &[[u32; 4]] {
        &self.edges[slice.range.clone()]
    }
}

/// A merge in progress: every segment's runs counted per slot, the merged
/// edges placed as each segment's edges arrive (`place`), in segment order.
pub(super) struct Merge {
    /// Per slot: where its next edge goes in the merged order.
    cursor: Vec<u64>,
    /// Per slot with edges: (slot, first merged position, edges).
    runs: Vec<(u32, u64, u64)>,
    /// Per segment: its runs as (slot, start, end).
    segment_runs: Vec<Vec<(u32, u32, u32)>>,
    edges: Vec<[u32; 4]>,
    slice_edges: u64,
}

impl Merge {
    /// A merge of segments whose runs are `runs` ((slot, first position) in
    /// their order, each ending where the next begins) over `records` edges
    /// each, for a table of `slots` slots, into slices of `slice_edges`.
    pub fn new(slots: usize, segments: &[(Vec<[u32; 2]>, u32)], slice_edges: u32) -> Merge {
        let mut count = vec![0u64; slots];
        let segment_runs: Vec<Vec<(u32, u32, u32)>> = segments
            .iter()
            .map(|(runs, records)| {
                let ends = runs.iter().skip(1).map(|r| r[1]).chain(std::iter::once(*records));
                runs.iter().zip(ends).map(|(r, end)| (r[0], r[1], end)).collect()
            })
            .collect();
        for &(slot, start, end) in segment_runs.iter().flatten() {
            count[slot as usize] += (end - start) as u64;
        }
        let mut cursor = vec![0u64; slots];
        let mut runs = Vec::new();
        let mut total = 0u64;
        for (slot, &n) in count.iter().enumerate() {
            cursor[slot] = total;
            if n > 0 {
                runs.push((slot as u32, total, n));
            }
            total += n;
        }
        Merge {
            cursor,
            runs,
            segment_runs,
            edges: vec![[0; 4]; total as usize],
            slice_edges: slice_edges.max(SWEEP_BLOCK) as u64,
        }
    }

    /// Places segment `i`'s edges (in its sorted order) after those of the
    /// segments before it.
    pub fn place(&mut self, i: usize, edges: &[[u32; 4]]) {
        for &(slot, start, end) in &self.segment_runs[i] {
            let at = self.cursor[slot as usize] as usize;
            let n = (end - start) as usize;
            self.edges[at..at + n].copy_from_slice(&edges[start as usize..end as usize]);
            self.cursor[slot as usize] += n as u64;
        }
    }

    /// The merged graph's slices: slice k holds merged positions
    /// [k slice_edges, (k + 1) slice_edges), a joint's run cut where a
    /// slice ends.
    pub fn finish(self) -> Merged {
        let (s, n) = (self.slice_edges as usize, self.edges.len());
        let mut edges = self.edges;
        let mut slices: Vec<Slice> = (0..n.div_ceil(s))
            .map(|k| Slice { range: k * s..((k + 1) * s).min(n), runs: Vec::new(), spans: Vec::new(), longest_run: 0 })
            .collect();
        for &(slot, first, count) in &self.runs {
            let (mut at, end) = (first as usize, (first + count) as usize);
            while at < end {
                let (k, start) = (at / s, at % s);
                let len = (end - at).min(s - start);
                let slice = &mut slices[k];
                slice.runs.push([slot, start as u32]);
                slice.longest_run = slice.longest_run.max(len as u32);
                for (i, e) in edges[at..at + len].iter_mut().enumerate() {
                    let ends = i as u32 % SWEEP_BLOCK == SWEEP_BLOCK - 1 || i + 1 == len;
                    e[3] = (e[3] & !BLOCK_END) | if ends { BLOCK_END } else { 0 };
                }
                at += len;
            }
        }
        for slice in &mut slices {
            slice.spans = chunk_spans(&edges[slice.range.clone()]);
        }
        Merged { edges, slices }
    }
}

/// Per chunk of SWEEP_BLOCK positions, the positions of the blocks that
/// start in it (a block ends at an edge with BLOCK_END): `keep_spans`.
pub(super) fn chunk_spans(edges: &[[u32; 4]]) -> Vec<[u32; 2]> {
    let n = edges.len();
    let block_start = |p: usize| {
        let mut q = p;
        while q > 0 && q < n && edges[q - 1][3] & BLOCK_END == 0 {
            q += 1;
        }
        q.min(n) as u32
    };
    let block = SWEEP_BLOCK as usize;
    (0..n.div_ceil(block))
        .map(|c| {
            let first = block_start(c * block);
            [first, first.max(block_start((c + 1) * block))]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An edge that names its segment, its position and its slot.
    fn edge(segment: u32, position: u32, slot: u32) -> [u32; 4] {
        [segment, position, slot, (slot + 1) | if position.is_multiple_of(3) { BLOCK_END } else { 0 }]
    }

    #[test]
    fn a_merge_keeps_each_joints_edges_in_segment_order_and_counts_its_blocks_anew() {
        // Three segments over 8 slots, runs of 0 to 70 edges (a run of no
        // edges too, as `keep_edges` writes for a joint whose records all
        // lack an edge), into slices of 64.
        let lengths: [&[(u32, u32)]; 3] =
            [&[(3, 5), (1, 70), (6, 0), (0, 2)], &[(1, 40), (3, 1)], &[(7, 33), (3, 64), (1, 1)]];
        let mut segments = Vec::new();
        let mut edges = Vec::new();
        for (s, runs) in lengths.iter().enumerate() {
            let (mut list, mut e, mut at) = (Vec::new(), Vec::new(), 0u32);
            for &(slot, n) in runs.iter() {
                list.push([slot, at]);
                e.extend((0..n).map(|i| edge(s as u32, at + i, slot)));
                at += n;
            }
            segments.push((list, at));
            edges.push(e);
        }
        let mut merge = Merge::new(8, &segments, 64);
        for (i, e) in edges.iter().enumerate() {
            merge.place(i, e);
        }
        let merged = merge.finish();
        let total = merged.edges.len();
        assert_eq!(total, 5 + 70 + 2 + 40 + 1 + 33 + 64 + 1);
        let slices: Vec<(&Slice, &[[u32; 4]])> = merged.slices.iter().map(|s| (s, merged.slice_edges(s))).collect();
        assert!(slices.iter().all(|(_, e)| e.len() <= 64) && slices.len() == 4);
        // Every slot's edges, read slice by slice and run by run, are its
        // edges of segment 0, then 1, then 2, each in its order.
        let mut by_slot: Vec<Vec<(u32, u32)>> = vec![Vec::new(); 8];
        for &(slice, edges) in &slices {
            let mut seen = std::collections::HashSet::new();
            for (r, run) in slice.runs.iter().enumerate() {
                assert!(seen.insert(run[0]), "slot {} twice in one slice", run[0]);
                let end = slice.runs.get(r + 1).map_or(edges.len() as u32, |n| n[1]);
                assert!(end - run[1] <= slice.longest_run);
                for (i, e) in edges[run[1] as usize..end as usize].iter().enumerate() {
                    assert_eq!(e[2], run[0]);
                    assert_eq!(e[3] & !BLOCK_END, run[0] + 1);
                    let ends = i % 32 == 31 || i as u32 + 1 == end - run[1];
                    assert_eq!(e[3] & BLOCK_END != 0, ends, "slot {}, edge {i} of its run", run[0]);
                    by_slot[run[0] as usize].push((e[0], e[1]));
                }
            }
        }
        for (slot, got) in by_slot.iter().enumerate() {
            let want: Vec<(u32, u32)> =
                edges.iter().flatten().filter(|e| e[2] == slot as u32).map(|e| (e[0], e[1])).collect();
            assert_eq!(got, &want, "slot {slot}");
        }
        // The spans cover every block once: each block starts in exactly
        // one chunk, whose span reaches its end.
        for &(slice, edges) in &slices {
            let mut covered = 0;
            for (c, span) in slice.spans.iter().enumerate() {
                assert!(span[0] as usize >= c * 32 || span[0] == span[1]);
                assert!(span[0] == span[1] || span[0] == covered, "chunk {c}: {span:?} after {covered}");
                covered = covered.max(span[1]);
            }
            assert_eq!(covered as usize, edges.len());
        }
    }
}
