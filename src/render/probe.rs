//! Closest-hit queries on the GPU (`shaders/bvh_probe.wgsl`): the traversal
//! the renderers use, exposed for cross-checking against a CPU intersector.

use super::contract::{RayQuery, NO_HIT};
use super::gpu_scene::GpuScene;
use super::kernels::KernelSource;
use crate::gpu::Gpu;
use anyhow::Result;
use glam::Vec3;

/// A ray with its largest hit distance.
#[derive(Clone, Copy, Debug)]
pub struct ProbeRay {
    pub origin: Vec3,
    pub dir: Vec3,
    pub t_max: f32,
}

/// The closest hit: the scene's triangle index and barycentrics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbeHit {
    pub t: f32,
    pub triangle: u32,
    pub u: f32,
    pub v: f32,
}

/// Closest hits of `rays`; None where a ray hits nothing before its t_max.
pub fn closest_hits(gpu: &Gpu, scene: &GpuScene, rays: &[ProbeRay]) -> Result<Vec<Option<ProbeHit>>> {
    let kernel = gpu.kernel(&KernelSource::BvhProbe.compile("main", &scene.features.layout_overrides())?)?;
    let queries: Vec<RayQuery> =
        rays.iter().map(|r| RayQuery { org: r.origin.extend(0.0).into(), dir: r.dir.extend(r.t_max).into() }).collect();
    let ray_buf = gpu.buffer_with(&queries, "the probe rays")?;
    let hit_buf = gpu.readback_buffer(rays.len() as u64 * 16, "the probe hits")?;
    let mut bindings = scene.bindings(&kernel);
    bindings.extend([("probe_rays", &ray_buf), ("probe_hits", &hit_buf)]);
    gpu.dispatch(&kernel, &bindings, &(), rays.len() as u32)?;
    let hits: Vec<[u32; 4]> = gpu.download_as(&hit_buf)?;
    Ok(hits
        .iter()
        .take(rays.len())
        .map(|h| {
            (h[1] != NO_HIT).then(|| ProbeHit {
                t: f32::from_bits(h[0]),
                triangle: scene.order[h[1] as usize],
                u: f32::from_bits(h[2]),
                v: f32::from_bits(h[3]),
            })
        })
        .collect())
}
