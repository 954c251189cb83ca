//! Pipe casting's settings, their defaults and the rules that size the
//! grid, the adaptive grid's cells and the camera samples from a render.

use crate::render::contract::MAX_GRID;
use anyhow::{bail, Result};

/// How vertices map to joints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Grid {
    /// Cells per axis of the cube around the scene's bounds.
    Cells(u32),
    /// Every vertex a joint of its own: no sharing, the path tracer's image.
    PerVertex,
    /// Cells per axis chosen from the render's size (`auto_grid`), which the
    /// benchmark suite measured faster than the thesis's 256
    /// (docs/performance.md).
    Auto,
    /// Cells sized by each vertex's footprint (lib/joints.wgsl): the
    /// default, which beat `Auto` on the suite by both metrics
    /// (docs/results.md, "How the defaults were chosen").
    Adaptive,
}

/// The grid `Grid::Auto` picks for a render of `records` potential vertex
/// records (pixels x spp x (depth - 1)). A cell of side h biases a joint's
/// value by O(h) and holds O(records h^2) records, so the error
/// bias^2 + variance ~ a h^2 + b / (records h^2) is least for
/// h ~ records^(-1/4): the grid grows as the fourth root of the records.
/// The constant is the benchmark suite's (its grid sweep at commit 83482db):
/// at 128x128, 16 spp, depth 8 (1.8 M records) the fixed-time sweep's best
/// grids were 16 to 64, 32 the most common.
pub fn auto_grid(records: u64, max: u32) -> u32 {
    let g = 32.0 * (records.max(1) as f64 / 1.84e6).powf(0.25);
    (g.round() as u32).clamp(4, max.min(512))
}

/// The pixels a first-vertex cell spans at `--cell-pixels auto`, for a
/// render of `pixels` pixels at `spp` samples per pixel. The argument of
/// `auto_grid`, in pixels: a joint at the first vertex holds about
/// spp x c^2 records of a cell c pixels wide, and biases it by O(c / W)
/// of the view on a W-pixel-wide image, so the error
/// a (c / W)^2 + b / (spp c^2) is least for c ~ (pixels / spp)^(1/4).
/// The constant: at 128x128 and 16 spp, cells of about 3 pixels at the
/// scene's centre did about as well as the automatic grid on the suite (a
/// screen of 1.5, 2, 2.5, 3, 4 and 6 pixels, one seed, docs/performance.md).
pub fn auto_cell_pixels(pixels: u64, spp: u32) -> f32 {
    (3.0 * (pixels.max(1) as f64 / spp.max(1) as f64 / 1024.0).powf(0.25)) as f32
}

/// Camera samples per path at `--camera-samples auto` for light depth
/// `depth`: 2 x depth, at most 16, so that the K - 1 extra camera rays are
/// at most the 2 depth - 1 rays of a path that runs its whole depth (a
/// bounce and a shadow ray per segment but the last): camera samples pay
/// where a path is dear and a camera ray cheap. Of 1, 4 and 16 on the
/// benchmark suite at `--grid auto`, 16 reached path tracing's L2 RGB
/// fastest on 10 of the 11 scenes of light depth 6 to 12 (not scene 7);
/// on the depth-2 scene, where a path is three rays, 1 was fastest at
/// `--grid auto` and 4 on the adaptive grid (docs/results.md, "How the
/// defaults were chosen").
pub fn auto_camera_samples(depth: u32) -> u32 {
    depth.saturating_mul(2).clamp(1, 16)
}
/// Most camera samples per path (each invocation of the resolve traces
/// them one after another, within llvmpipe's loop limit).
pub const MAX_CAMERA_SAMPLES: u32 = 64;
/// Longest short segment, in cell sides (`--short-segments`).
pub const MAX_SHORT_SEGMENTS: f32 = 64.0;
/// The adaptive grid's cell sizes accepted, in pixels at the first vertex.
pub const MIN_CELL_PIXELS: f32 = 1.0 / 64.0;
pub const MAX_CELL_PIXELS: f32 = 4096.0;

#[derive(Clone, Debug)]
pub struct PipeSettings {
    pub grid: Grid,
    /// Split cells by the normal's dominant axis and sign (6 joints a cell).
    pub joint_normals: bool,
    /// Resolve pixels from their first vertex's own record (final gather).
    pub gather: bool,
    /// Offset each vertex by up to half a cell per axis before quantising it.
    pub jitter: bool,
    /// The adaptive grid: the pixels a first-vertex cell spans (None:
    /// `auto_cell_pixels`), and the factor cells grow by per diffuse vertex.
    pub cell_pixels: Option<f32>,
    pub cell_growth: f32,
    /// Camera samples per traced path: the path's own and K - 1 more, each
    /// read from the joint it reaches (None: `auto_camera_samples`, 1 with
    /// one joint per vertex).
    pub camera_samples: Option<u32>,
    /// Short segments: an edge whose next vertex lies within this many
    /// cell sides of its own takes its value from the path, not from the
    /// destination joint (0: off).
    pub short_segments: f32,
    /// Trace every batch into one graph, swept and resolved once (`false`:
    /// sweep and resolve each batch on its own, `--graph batches`).
    pub whole_graph: bool,
    /// Table slots to start from (rounded up to a power of two); None sizes
    /// the table from the scene's surface.
    pub initial_slots: Option<u32>,
}

impl Default for PipeSettings {
    fn default() -> PipeSettings {
        PipeSettings {
            grid: Grid::Adaptive,
            joint_normals: true,
            gather: false,
            jitter: false,
            cell_pixels: None,
            cell_growth: 1.0,
            camera_samples: None,
            short_segments: 0.0,
            whole_graph: true,
            initial_slots: None,
        }
    }
}

impl PipeSettings {
    pub(super) fn normal_buckets(&self) -> u32 {
        if self.joint_normals {
            6
        } else {
            1
        }
    }

    /// The camera samples per path of a render at light depth `depth`.
    pub fn camera_samples_at(&self, depth: u32) -> u32 {
        match (self.camera_samples, self.grid) {
            (Some(k), _) => k,
            (None, Grid::PerVertex) => 1,
            (None, _) => auto_camera_samples(depth),
        }
    }

    /// Checks each setting's range and the combinations that mean
    /// nothing, naming the settings as this struct does (the command
    /// line checks the ranges of its flags itself).
    pub fn validate(&self) -> Result<()> {
        if let Grid::Cells(g) = self.grid {
            if g == 0 || g > MAX_GRID {
                bail!("grid {g} is out of range: 1 to {MAX_GRID} cells per axis");
            }
        }
        if let Some(c) = self.cell_pixels {
            if !(MIN_CELL_PIXELS..=MAX_CELL_PIXELS).contains(&c) {
                bail!("cell_pixels {c} is out of range: {MIN_CELL_PIXELS} to {MAX_CELL_PIXELS} pixels");
            }
        }
        if !(1.0..=16.0).contains(&self.cell_growth) {
            bail!("cell_growth {} is out of range: 1 to 16", self.cell_growth);
        }
        if self.grid != Grid::Adaptive && (self.cell_pixels.is_some() || self.cell_growth != 1.0) {
            bail!("cell_pixels and cell_growth size the adaptive grid's cells: they need grid adaptive");
        }
        if let Some(k) = self.camera_samples {
            if k == 0 || k > MAX_CAMERA_SAMPLES {
                bail!("camera_samples {k} is out of range: 1 to {MAX_CAMERA_SAMPLES}");
            }
            if k > 1 && self.grid == Grid::PerVertex {
                bail!("camera_samples {k} needs shared joints: with grid vertex no other camera sample has a joint to read");
            }
        }
        let s = self.short_segments;
        if !(0.0..=MAX_SHORT_SEGMENTS).contains(&s) {
            bail!("short_segments {s} is out of range: 0 (off) to {MAX_SHORT_SEGMENTS} cell sides");
        }
        if s > 0.0 && self.grid == Grid::PerVertex {
            bail!(
                "short_segments needs shared joints: with grid vertex every edge already takes its value from the path"
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_automatic_grid_grows_as_the_fourth_root_of_the_records() {
        // The calibration point: 128x128, 16 spp, depth 8 gives 32 cells.
        assert_eq!(auto_grid(128 * 128 * 16 * 7, MAX_GRID), 32);
        // 16 times the records: twice the cells per axis.
        assert_eq!(auto_grid(16 * 128 * 128 * 16 * 7, MAX_GRID), 64);
        // Within 4 and 512 (or the given maximum).
        assert_eq!(auto_grid(1, MAX_GRID), 4);
        assert_eq!(auto_grid(u64::MAX, MAX_GRID), 512);
        assert_eq!(auto_grid(u64::MAX, 100), 100);
    }

    #[test]
    fn automatic_cells_shrink_with_the_samples_and_grow_with_the_image() {
        // 3 pixels at 1024 pixels a sample; a sixteenth of the samples per
        // pixel, twice the side.
        assert!((auto_cell_pixels(1024, 1) - 3.0).abs() < 1e-6);
        assert!((auto_cell_pixels(256 * 256, 64) - 3.0).abs() < 1e-6);
        assert!((auto_cell_pixels(256 * 256, 4) - 6.0).abs() < 1e-5);
        assert!((auto_cell_pixels(256 * 256, 1024) - 1.5).abs() < 1e-6);
    }

    #[test]
    fn automatic_camera_samples_are_twice_the_depth_at_most_16() {
        assert_eq!(auto_camera_samples(1), 2);
        assert_eq!(auto_camera_samples(2), 4);
        assert_eq!(auto_camera_samples(8), 16);
        assert_eq!(auto_camera_samples(64), 16);
        let vertex = PipeSettings { grid: Grid::PerVertex, ..PipeSettings::default() };
        assert_eq!(vertex.camera_samples_at(8), 1);
        let given = PipeSettings { camera_samples: Some(3), ..PipeSettings::default() };
        assert_eq!(given.camera_samples_at(8), 3);
    }

    #[test]
    fn settings_out_of_range_or_meaningless_together_are_refused() {
        let ok = PipeSettings::default();
        assert!(ok.validate().is_ok());
        for (bad, needle) in [
            (PipeSettings { grid: Grid::Cells(0), ..ok.clone() }, "grid 0"),
            (PipeSettings { grid: Grid::Cells(MAX_GRID + 1), ..ok.clone() }, "1 to 4096"),
            (PipeSettings { cell_pixels: Some(0.0), ..ok.clone() }, "cell_pixels 0"),
            (PipeSettings { cell_growth: 17.0, ..ok.clone() }, "cell_growth 17"),
            (PipeSettings { grid: Grid::Auto, cell_pixels: Some(2.0), ..ok.clone() }, "need grid adaptive"),
            (PipeSettings { camera_samples: Some(65), ..ok.clone() }, "1 to 64"),
            (PipeSettings { grid: Grid::PerVertex, camera_samples: Some(2), ..ok.clone() }, "needs shared joints"),
            (PipeSettings { short_segments: f32::NAN, ..ok.clone() }, "short_segments NaN"),
        ] {
            let e = bad.validate().unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        }
    }
}
