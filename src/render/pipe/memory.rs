//! The memory budget: how many paths a batch holds beside a joint table of
//! a given size and the graph kept so far, and, while the graph keeps every
//! batch, what makes room for the next one (merging the graph's runs,
//! smaller batches) or gives up on keeping it (the fallback to batches
//! swept one by one). Pure arithmetic on sizes, so it is tested without a
//! device.

use super::graph::{segment_bytes, BlockSumBuffers, FilmBuffers};
use crate::render::contract::SWEEP_BLOCK;
use anyhow::{bail, Result};

/// The table grows when joints fill more than this share of it.
pub(super) const MAX_LOAD: f64 = 0.5;
/// Fewest paths a batch may hold before the budget counts as too small.
pub(super) const MIN_BATCH_PATHS: u64 = 64;

/// How the memory budget splits between the joints and a batch of paths.
pub(super) struct Budget {
    pub memory: u64,
    /// Vertex record slots per path (light depth - 1, at least 1).
    pub vertex_slots: u64,
    /// The render's paths (pixels x spp).
    pub total_paths: u64,
    /// The host reads the joint sums back through a staging copy (16
    /// bytes a slot), as a fallback from the graph does, where they are not
    /// host visible.
    pub sums_staged: bool,
    /// The scene's buffers.
    pub fixed: u64,
    /// Bytes per joint slot: fewer while the joints sum one level at a time.
    pub per_slot: std::cell::Cell<u64>,
    pub per_path: u64,
    /// Most paths a batch's arrays fit in one binding each.
    pub paths_cap: u64,
    pub table_limit: u64,
}

impl Budget {
    /// Paths per batch beside a table of `slots` slots and `kept` bytes
    /// of the graph's segments.
    pub fn batch_paths(&self, slots: u64, kept: u64) -> Result<u64> {
        if slots > self.table_limit {
            bail!(
                "a joint table of {slots} slots is more than one binding of this device holds ({})",
                self.table_limit
            );
        }
        let taken = self.fixed + self.per_slot.get() * slots + kept;
        let paths = self.memory.saturating_sub(taken) / self.per_path;
        if paths < MIN_BATCH_PATHS {
            bail!(
                "the memory budget of {} MiB is too small: the scene, a table of {slots} joint slots and the graph take {} MiB; lower the grid or raise the budget",
                self.memory >> 20,
                taken >> 20
            );
        }
        Ok(paths.min(self.paths_cap))
    }

    /// The table size after `slots` for `joints` joints: doubled until under
    /// the load limit, within one binding and (old and new side by side
    /// while rehashing, beside `kept` bytes of the graph's segments) within
    /// the budget.
    pub fn grown(&self, slots: u64, joints: u64, kept: u64) -> Result<u64> {
        let mut next = slots * 2;
        while joints as f64 > MAX_LOAD * next as f64 {
            next *= 2;
        }
        if next > self.table_limit {
            bail!(
                "pipe casting needs more than {} joint slots (one binding of this device) for {joints}+ joints; lower the grid",
                self.table_limit
            );
        }
        let need = self.fixed + self.per_slot.get() * (slots + next) + kept;
        if need + MIN_BATCH_PATHS * self.per_path > self.memory {
            bail!(
                "pipe casting needs {} MiB for {joints}+ joints, more than its memory budget of {} MiB; lower the grid or raise the budget",
                need >> 20,
                self.memory >> 20
            );
        }
        Ok(next)
    }
}

/// What the graph holds so far, for the budget's decisions.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct GraphSize {
    /// Device bytes of its segments.
    pub kept: u64,
    /// The paths and edges traced into it, and its largest segment's.
    pub paths: u64,
    pub edges: u64,
    pub most_paths: u64,
    pub most_edges: u64,
    /// The runs and edges its segments hold now (a merge regroups the
    /// edges into runs of their joint), and the joints they belong to.
    pub runs: u64,
    pub segment_edges: u64,
    pub joints: u64,
}

impl GraphSize {
    /// The slice a merge cuts each joint's edges into: the largest
    /// segment's edges, at least a sweep block.
    pub fn slice(&self) -> u64 {
        self.most_edges.max(SWEEP_BLOCK as u64)
    }
}

/// What to do before the next batch of a render that keeps its graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Room {
    /// The next batch fits beside the graph.
    Fits,
    /// Batch buffers for this many paths, and the batch asked again.
    Shrink(u64),
    /// Merge the graph's runs, and ask again.
    Merge,
    /// Sweep and resolve the graph now; the batches from here on go one by one.
    FallBack,
}

impl Budget {
    /// A segment of `paths` paths at most: every record slot an edge, and
    /// a run per record slot or table slot.
    pub fn worst_segment(&self, paths: u64, slots: u64) -> u64 {
        let records = paths * self.vertex_slots;
        segment_bytes(paths, records, records.min(slots))
    }

    /// What the graph's resolve allocates for its segments of at most
    /// `paths` paths and `records` edges: films, and block sums (where the
    /// batch's are shorter).
    pub fn resolve_scratch(paths: u64, records: u64) -> u64 {
        FilmBuffers::bytes(paths) + BlockSumBuffers::bytes(records)
    }

    /// Room for the graph beside the batch buffers: what its segments hold
    /// (`kept`) and, while it is kept (`whole`), the render's worst case, at
    /// most seven eighths of what the table leaves (a batch is then no
    /// larger than the next, whose sizes the graph's films and block sums
    /// follow); none where one batch holds the whole render (a graph of
    /// one batch keeps nothing).
    pub fn reserve(&self, whole: bool, slots: u64, kept: u64) -> u64 {
        let left = self.memory.saturating_sub(self.fixed + self.per_slot.get() * slots);
        let one_batch = self.batch_paths(slots, 0).is_ok_and(|p| p >= self.total_paths);
        if whole && !one_batch {
            kept.max(self.worst_segment(self.total_paths, slots).min(left / 8 * 7))
        } else {
            kept
        }
    }

    /// What a graph of `g` with `kept` bytes of segments needs past the
    /// budget for a next segment of `paths` paths beside batch buffers for
    /// `buffers` paths and a table of `slots`: the segment, and the films
    /// and block sums of the graph's resolve, beside the table and the
    /// batch buffers; and, those freed for a fallback, beside the staging
    /// of its sums' readback.
    pub fn over(&self, g: &GraphSize, slots: u64, kept: u64, paths: u64, buffers: u64) -> u64 {
        let scratch = Self::resolve_scratch(g.most_paths.max(paths), g.most_edges.max(paths * self.vertex_slots));
        let next = self.worst_segment(paths, slots) + scratch;
        let staging = if self.sums_staged { 16 * slots } else { 0 };
        let falling_back = staging + self.per_path * MIN_BATCH_PATHS;
        let table = self.per_slot.get() * slots;
        let with_batch = (self.per_path * buffers).max(falling_back);
        (self.fixed + kept + next + table + with_batch).saturating_sub(self.memory)
    }

    /// What merging the graph's runs would free, at least: a merge leaves
    /// about one run a joint and slice (compact.rs).
    pub fn merge_frees(g: &GraphSize) -> u64 {
        segment_bytes(0, 0, g.runs.saturating_sub(g.joints + g.segment_edges.div_ceil(g.slice())))
    }

    /// Whether to merge the graph's runs before the next batch of `paths`
    /// (buffers for `buffers`): where it does not fit and a merge frees
    /// what is missing and a sixteenth of the graph at least (each merge
    /// reads the whole graph back).
    pub fn merge_first(&self, g: &GraphSize, slots: u64, paths: u64, buffers: u64) -> bool {
        let over = self.over(g, slots, g.kept, paths, buffers);
        over > 0 && Self::merge_frees(g) >= over.max(g.kept / 16)
    }

    /// What makes room for the next batch of `paths` (buffers for
    /// `buffers`) once the graph is as merged as `merge_first` says, with
    /// `frees` what a merge would still free, `rest` the render's paths not
    /// yet traced, `least` the smallest batch and `used(p)` the paths that
    /// batches use of buffers for p. Smaller batches, down to `least`: the
    /// largest halving with which the graph goes on, where the rest's
    /// edges, at the graph's edges per path so far, would fit beside the
    /// graph with its runs merged (else many small batches would only put
    /// the fallback off); with batches as small as they go, merged runs,
    /// however few, are the last resort before the fallback (the estimate of
    /// what a merge frees errs low, so this is not repeated for nothing).
    #[allow(clippy::too_many_arguments)]
    pub fn room(
        &self,
        g: &GraphSize,
        slots: u64,
        (paths, buffers): (u64, u64),
        frees: u64,
        rest: u64,
        least: u64,
        used: impl Fn(u64) -> u64,
    ) -> Room {
        let over = self.over(g, slots, g.kept, paths, buffers);
        if over == 0 {
            return Room::Fits;
        }
        let rest_edges = (g.edges as f64 / g.paths.max(1) as f64 * rest as f64) as u64;
        let merged = g.kept - frees.min(g.kept);
        let may_finish = self.over(g, slots, merged + segment_bytes(rest, rest_edges, 0), least, least) == 0;
        if may_finish {
            let mut smaller = used(buffers / 2);
            while smaller >= least && self.over(g, slots, g.kept, smaller, smaller) > 0 {
                smaller = used(smaller / 2);
            }
            if smaller >= least {
                return Room::Shrink(smaller);
            }
            if frees >= over {
                return Room::Merge;
            }
        }
        Room::FallBack
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIB: u64 = 1 << 20;

    /// A budget of `memory` bytes for a render of a million paths of seven
    /// record slots: 1 MiB of scene, 100 bytes a joint slot, 1000 a path.
    fn budget(memory: u64) -> Budget {
        Budget {
            memory,
            vertex_slots: 7,
            total_paths: 1 << 20,
            sums_staged: false,
            fixed: MIB,
            per_slot: 100.into(),
            per_path: 1000,
            paths_cap: 1 << 22,
            table_limit: 1 << 24,
        }
    }

    /// A graph of `kept` bytes, its batches of 4096 paths and 20,000 edges.
    fn graph(kept: u64) -> GraphSize {
        GraphSize {
            kept,
            paths: 1 << 16,
            edges: 320_000,
            most_paths: 4096,
            most_edges: 20_000,
            runs: 100_000,
            segment_edges: 320_000,
            joints: 10_000,
        }
    }

    /// Whole samples of a 1024-pixel image, as the render rounds batches.
    fn used(p: u64) -> u64 {
        if p >= 1024 {
            p / 1024 * 1024
        } else {
            p
        }
    }

    #[test]
    fn a_batch_that_fits_beside_the_graph_needs_nothing() {
        let b = budget(1 << 30);
        let g = graph(10 * MIB);
        assert_eq!(b.over(&g, 4096, g.kept, 4096, 4096), 0);
        assert!(!b.merge_first(&g, 4096, 4096, 4096));
        assert_eq!(b.room(&g, 4096, (4096, 4096), Budget::merge_frees(&g), 1 << 19, 64, used), Room::Fits);
    }

    #[test]
    fn what_is_over_grows_byte_for_byte_with_the_graph() {
        let b = budget(64 * MIB);
        let g = graph(0);
        let at = |kept: u64| b.over(&g, 4096, kept, 4096, 4096);
        let fits = (0..).map(|k| k * MIB).find(|&k| at(k + MIB) > 0).unwrap();
        assert_eq!(at(fits + 3 * MIB) - at(fits + 2 * MIB), MIB);
        // The staging of a fallback's readback counts where the sums are not host visible.
        let staged = Budget { sums_staged: true, ..budget(64 * MIB) };
        assert!(staged.over(&g, 1 << 20, 0, 64, 64) >= b.over(&g, 1 << 20, 0, 64, 64));
    }

    #[test]
    fn a_merge_comes_first_where_it_frees_what_is_missing_and_a_sixteenth() {
        // Two million runs of ten thousand joints: a merge frees most of them.
        let runs = |kept: u64| GraphSize { runs: 2_000_000, ..graph(kept) };
        let just_over =
            |b: &Budget| (0..).map(|k| k * 1024).find(|&k| b.over(&runs(k), 4096, k, 4096, 4096) > 0).unwrap();
        let b = budget(64 * MIB);
        let k = just_over(&b);
        assert!(Budget::merge_frees(&runs(k)) > k / 16);
        assert!(b.merge_first(&runs(k), 4096, 4096, 4096));
        assert!(!b.merge_first(&runs(k - 1024), 4096, 4096, 4096), "it fits: nothing to merge");
        let merged = GraphSize { runs: 10_000, ..runs(k) };
        assert!(!b.merge_first(&merged, 4096, 4096, 4096), "nothing left to merge");
        // A graph so large that what the merge frees is under a sixteenth of it.
        let large = budget(1 << 30);
        let k = just_over(&large);
        assert!(Budget::merge_frees(&runs(k)) < k / 16);
        assert!(!large.merge_first(&runs(k), 4096, 4096, 4096));
    }

    #[test]
    fn batches_halve_to_the_largest_that_fits_where_the_rest_would_fit() {
        let b = budget(64 * MIB);
        let buffers = 32_768;
        // A graph that fits beside batches of 8192 paths but not 16,384.
        let kept = (0..).map(|k| k * 1024).find(|&k| b.over(&graph(k), 4096, k, 16_384, 16_384) > 0).unwrap();
        let g = graph(kept);
        assert!(b.over(&g, 4096, kept, 8192, 8192) == 0);
        assert_eq!(b.room(&g, 4096, (buffers, buffers), 0, 1024, 64, used), Room::Shrink(8192));
    }

    #[test]
    fn the_graph_is_given_up_where_the_rest_of_the_render_would_not_fit() {
        let b = budget(64 * MIB);
        let kept = (0..).map(|k| k * 1024).find(|&k| b.over(&graph(k), 4096, k, 16_384, 16_384) > 0).unwrap();
        let g = graph(kept);
        // The rest of the render, at 4.9 edges a path, takes far more than the budget.
        assert_eq!(b.room(&g, 4096, (32_768, 32_768), 0, 1 << 24, 64, used), Room::FallBack);
    }

    #[test]
    fn a_last_merge_before_the_fallback_once_batches_are_as_small_as_they_go() {
        let b = budget(64 * MIB);
        // Over even with the smallest batch, with a merge that frees what is missing.
        let kept = (0..).map(|k| k * 1024).find(|&k| b.over(&graph(k), 4096, k, 64, 64) > 0).unwrap();
        let g = graph(kept);
        let over = b.over(&g, 4096, kept, 4096, 4096);
        // The rest fits once merged (the merge frees a lot), so it is worth merging.
        let frees = kept;
        assert_eq!(b.room(&g, 4096, (4096, 4096), frees.max(over), 64, 64, used), Room::Merge);
        assert_eq!(b.room(&g, 4096, (4096, 4096), 0, 64, 64, used), Room::FallBack);
    }

    #[test]
    fn a_budget_too_small_for_the_smallest_batch_is_an_error() {
        let b = budget(2 * MIB);
        let e = b.batch_paths(1 << 14, 0).unwrap_err().to_string();
        assert!(e.contains("too small"), "{e}");
        assert_eq!(budget(1 << 30).batch_paths(4096, 0).unwrap(), ((1 << 30) - MIB - 409_600) / 1000);
    }
}
