//! Traversal statistics: per ray kind, the rays traced and the wide BVH's
//! node visits and triangle tests, counted by a specialisation of each
//! tracing kernel (`BVH_STATS` in shaders/lib/bvh.wgsl) that `--stats`
//! renders with, so that the normal kernels carry no counting.

use crate::gpu::{Buffer, Gpu};
use crate::scene::wide_bvh::BVH_STATS_WORDS;
use anyhow::Result;

/// The ray kinds, in the order of `bvh_stats`' words (RAY_CAMERA,
/// RAY_BOUNCE, RAY_SHADOW).
pub const RAY_KINDS: [&str; 3] = ["camera", "bounce", "shadow"];

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraversalStats {
    /// Per kind: rays, node visits, triangle tests.
    pub rays: [u64; 3],
    pub nodes: [u64; 3],
    pub tris: [u64; 3],
}

impl TraversalStats {
    /// The counters' buffer, zeroed.
    pub fn buffer(gpu: &Gpu) -> Result<Buffer> {
        gpu.readback_buffer(BVH_STATS_WORDS as u64 * 4, "the traversal statistics")
    }

    /// The counts in `buffer` (64-bit sums as low and high words).
    pub fn read(gpu: &Gpu, buffer: &Buffer) -> Result<TraversalStats> {
        let w: Vec<u32> = gpu.download_as(buffer)?;
        let sum = |i: usize| w[i] as u64 | (w[i + 1] as u64) << 32;
        Ok(TraversalStats {
            rays: std::array::from_fn(|k| sum(6 * k)),
            nodes: std::array::from_fn(|k| sum(6 * k + 2)),
            tris: std::array::from_fn(|k| sum(6 * k + 4)),
        })
    }

    /// Per kind, (rays, node visits per ray, triangle tests per ray).
    pub fn per_ray(&self) -> [(u64, f64, f64); 3] {
        std::array::from_fn(|k| {
            let n = self.rays[k].max(1) as f64;
            (self.rays[k], self.nodes[k] as f64 / n, self.tris[k] as f64 / n)
        })
    }

    /// As (name, value) pairs for the EXR metadata.
    pub fn pairs(&self) -> Vec<(String, String)> {
        let mut out = Vec::new();
        for (kind, (rays, nodes, tris)) in RAY_KINDS.iter().zip(self.per_ray()) {
            out.push((format!("bvh_{kind}_rays"), rays.to_string()));
            out.push((format!("bvh_{kind}_nodes_per_ray"), format!("{nodes:.3}")));
            out.push((format!("bvh_{kind}_tests_per_ray"), format!("{tris:.3}")));
        }
        out
    }
}
