//! A pipe-casting render's own figures (`--stats`, the EXR's metadata).

use super::settings::{Grid, PipeSettings};
use crate::render::RenderStats;

/// Figures of a pipe-casting render (`--stats`, EXR metadata).
#[derive(Clone, Debug, Default)]
pub struct PipeStats {
    /// The settings rendered with.
    pub settings: PipeSettings,
    pub joints: u64,
    /// Vertex records (diffuse vertices) and the edges among them.
    pub records: u64,
    pub edges: u64,
    /// Edges that took their value from the path (`short_segments`).
    pub short_edges: u64,
    pub table_slots: u64,
    pub longest_probe: u32,
    /// Most records of one joint in one batch.
    pub longest_run: u32,
    /// The grid used (cells per axis; 1 for one joint per vertex, 0 for
    /// the adaptive grid, whose first-vertex cells span `cell_pixels`).
    pub grid: u32,
    pub cell_pixels: f32,
    /// Camera samples per path.
    pub camera_samples: u32,
    /// Light paths the pixel estimates average over (the thesis's paths
    /// represented by the graph), to compare with the rays cast.
    pub paths: f64,
    pub batches: u32,
    pub paths_per_batch: u32,
    /// Batches traced into the one graph of all samples (all of them unless
    /// the graph did not fit, or `whole_graph` was off), its segments'
    /// largest device footprint, and why the rest were swept one by one.
    pub graph_batches: u32,
    pub graph_bytes: u64,
    pub batches_because: Option<String>,
    /// The device memory it stayed within (the render's, or 7/8 of the
    /// device's where that is less).
    pub memory_budget: u64,
    /// Joint runs folded per level (one per joint of each segment).
    pub runs: u64,
    /// Joint values that overflowed to a non-finite number (dropped, counted).
    pub nonfinite_joints: u64,
    /// Batches traced again after the table filled, and table growths
    /// (of them, those under kept segments of the graph, whose slot
    /// numbers the growth renamed).
    pub retraced: u32,
    pub growths: u32,
    pub graph_growths: u32,
    /// Merges of the graph's runs across its segments (compact.rs), their
    /// host time, and the runs the graph's sweeps fold per level at the end.
    pub compactions: u32,
    pub compaction_seconds: f64,
    /// Times the batch buffers were halved (or more) to keep the graph.
    pub batch_shrinks: u32,
    pub graph_runs: u64,
}

impl PipeStats {
    pub fn load_factor(&self) -> f64 {
        self.joints as f64 / self.table_slots.max(1) as f64
    }

    /// Submissions per batch of the render whose figures these are.
    pub fn submissions_per_batch(&self, stats: &RenderStats) -> f64 {
        stats.submissions as f64 / self.batches.max(1) as f64
    }

    /// The settings and graph figures, as (name, value) pairs.
    pub fn pairs(&self, stats: &RenderStats) -> Vec<(String, String)> {
        let p = &self.settings;
        let grid = match p.grid {
            Grid::Cells(n) => n.to_string(),
            Grid::PerVertex => "vertex".into(),
            Grid::Auto => format!("auto ({})", self.grid),
            Grid::Adaptive => "adaptive".into(),
        };
        let on_off = |b: bool| if b { "on" } else { "off" }.to_string();
        // The graph's bytes per record, where every batch went into it.
        let per_record = if self.graph_batches == self.batches && self.records > 0 {
            format!("{:.1}", self.graph_bytes as f64 / self.records as f64)
        } else {
            "-".into()
        };
        let pairs = [
            ("grid", grid),
            ("joint_normals", on_off(p.joint_normals)),
            ("gather", on_off(p.gather)),
            ("jitter", on_off(p.jitter)),
            ("camera_samples", self.camera_samples.to_string()),
            ("cell_pixels", if p.grid == Grid::Adaptive { format!("{:.3}", self.cell_pixels) } else { "-".into() }),
            ("cell_growth", if p.grid == Grid::Adaptive { p.cell_growth.to_string() } else { "-".into() }),
            ("short_segments", if p.short_segments > 0.0 { p.short_segments.to_string() } else { "off".into() }),
            ("memory_budget_bytes", self.memory_budget.to_string()),
            ("joints", self.joints.to_string()),
            ("records", self.records.to_string()),
            ("edges", self.edges.to_string()),
            ("short_edges", self.short_edges.to_string()),
            ("table_slots", self.table_slots.to_string()),
            ("load_factor", format!("{:.3}", self.load_factor())),
            ("longest_probe", self.longest_probe.to_string()),
            ("longest_joint_run", self.longest_run.to_string()),
            ("paths_represented", format!("{:.4e}", self.paths)),
            ("paths_per_ray", format!("{:.3}", self.paths / stats.rays.max(1) as f64)),
            ("nonfinite_joint_values", self.nonfinite_joints.to_string()),
            ("graph", if p.whole_graph { "whole" } else { "batches" }.into()),
            ("batches", self.batches.to_string()),
            ("graph_batches", self.graph_batches.to_string()),
            ("graph_segment_bytes", self.graph_bytes.to_string()),
            ("graph_bytes_per_record", per_record),
            ("edges_per_record", format!("{:.3}", self.edges as f64 / self.records.max(1) as f64)),
            ("swept_one_by_one_because", self.batches_because.clone().unwrap_or_else(|| "-".into())),
            ("joint_runs_per_level", self.runs.to_string()),
            ("graph_runs", self.graph_runs.to_string()),
            ("graph_compactions", self.compactions.to_string()),
            ("graph_compaction_seconds", format!("{:.3}", self.compaction_seconds)),
            ("batch_shrinks", self.batch_shrinks.to_string()),
            ("paths_per_batch", self.paths_per_batch.to_string()),
            ("submissions_per_batch", format!("{:.2}", self.submissions_per_batch(stats))),
            ("table_growths", self.growths.to_string()),
            ("table_growths_under_the_graph", self.graph_growths.to_string()),
            ("batches_retraced", self.retraced.to_string()),
        ];
        pairs.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
    }
}
