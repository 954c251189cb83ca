//! The kernels' building blocks exposed for tests: closest-hit queries
//! (`shaders/bvh_probe.wgsl`: the traversal the renderers use, for
//! cross-checking against a CPU intersector) and BSDF sampling and
//! evaluation (`shaders/bsdf_probe.wgsl`: lib/shading.wgsl's lobes, for
//! checking each lobe's samples against its density).

use super::contract::{BsdfQuery, RayQuery, BOUNCE_OK, NO_HIT};
use super::gpu_scene::{gpu_material, GpuScene};
use super::kernels::KernelSource;
use super::traversal::TraversalStats;
use crate::gpu::Gpu;
use crate::scene::Material;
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
    Ok(counted_closest_hits(gpu, scene, rays)?.0)
}

/// As `closest_hits`, with the traversal's counts (each probe ray is a
/// camera ray) where `scene.features.traversal_stats` is on.
pub fn counted_closest_hits(
    gpu: &Gpu,
    scene: &GpuScene,
    rays: &[ProbeRay],
) -> Result<(Vec<Option<ProbeHit>>, TraversalStats)> {
    gpu.zero(&scene.bvh_stats)?;
    let kernel = gpu.kernel(&KernelSource::BvhProbe.compile("main", &scene.features.layout_overrides())?)?;
    let queries: Vec<RayQuery> =
        rays.iter().map(|r| RayQuery { org: r.origin.extend(0.0).into(), dir: r.dir.extend(r.t_max).into() }).collect();
    let ray_buf = gpu.buffer_with(&queries, "the probe rays")?;
    let hit_buf = gpu.readback_buffer(rays.len() as u64 * 16, "the probe hits")?;
    let mut bindings = scene.bindings(&kernel);
    bindings.extend([("probe_rays", &ray_buf), ("probe_hits", &hit_buf)]);
    gpu.dispatch(&kernel, &bindings, &(), rays.len() as u32)?;
    let hits: Vec<[u32; 4]> = gpu.download_as(&hit_buf)?;
    let hits = hits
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
        .collect();
    Ok((hits, TraversalStats::read(gpu, &scene.bvh_stats)?))
}

/// A BSDF query at a surface whose normal is +z: the unit direction
/// towards the viewer `v`, and a direction `l` at which to evaluate `lobe`
/// (a `contract::LOBE_*`).
#[derive(Clone, Copy, Debug)]
pub struct BsdfProbe {
    pub v: Vec3,
    pub l: Vec3,
    pub lobe: u32,
}

/// One lobe choice and bounce for a query (`choose_lobe`, `bounce`), and
/// `lobe_eval` at its `l`: f cos / p(lobe) and the lobe's density there.
#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    pub lobe: u32,
    /// False when the path would end here (the direction is below the surface).
    pub ok: bool,
    pub dir: Vec3,
    pub pdf: f32,
    pub weight: Vec3,
    pub eval: Vec3,
    pub eval_pdf: f32,
}

/// Runs `queries` for `material`, query i on random stream (i, `stream`).
pub fn bsdf_samples(gpu: &Gpu, material: &Material, queries: &[BsdfProbe], stream: u32) -> Result<Vec<BsdfSample>> {
    let kernel = gpu.kernel(&KernelSource::BsdfProbe.compile("main", &[])?)?;
    let m = gpu_material(material);
    let gpu_queries: Vec<BsdfQuery> = queries
        .iter()
        .map(|q| BsdfQuery {
            base_color: m.base_color,
            emission: m.emission,
            lobes: m.lobes,
            specular: m.specular,
            v: q.v.extend(f32::from_bits(stream)).into(),
            l: q.l.extend(f32::from_bits(q.lobe)).into(),
        })
        .collect();
    let query_buf = gpu.buffer_with(&gpu_queries, "the BSDF queries")?;
    let sample_buf = gpu.readback_buffer(queries.len() as u64 * 48, "the BSDF samples")?;
    let bindings = [("bsdf_queries", &query_buf), ("bsdf_samples", &sample_buf)];
    // No immediate block: the probe reads no tracing parameters.
    gpu.dispatch(&kernel, &bindings, &(), queries.len() as u32)?;
    let words: Vec<[u32; 4]> = gpu.download_as(&sample_buf)?;
    let f = |w: [u32; 4]| w.map(f32::from_bits);
    Ok(words
        .chunks_exact(3)
        .take(queries.len())
        .map(|c| {
            let (d, w, e) = (f(c[0]), f(c[1]), f(c[2]));
            BsdfSample {
                lobe: c[1][3] & !BOUNCE_OK,
                ok: c[1][3] & BOUNCE_OK != 0,
                dir: Vec3::new(d[0], d[1], d[2]),
                pdf: d[3],
                weight: Vec3::new(w[0], w[1], w[2]),
                eval: Vec3::new(e[0], e[1], e[2]),
                eval_pdf: e[3],
            }
        })
        .collect())
}
