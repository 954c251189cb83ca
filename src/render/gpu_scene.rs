//! A scene's GPU buffers (the storage buffers of `shaders/lib/scene.wgsl`,
//! bound by their names there): the triangles in BVH order (as p0, e1, e2),
//! their shading data, nodes, materials, emitters.

use super::contract::{
    Emitter, EnvironmentHeader, Light, Material, MaterialTextures, ALPHA_BLEND, ALPHA_MASK, ALPHA_MIN, ALPHA_OPAQUE,
    ENV_EMITTER, LIGHT_DIRECTIONAL, LIGHT_EMITTER, LIGHT_POINT, LIGHT_SPOT, NO_TEXTURE, TEX_NEAREST, TEX_WRAP_CLAMP,
    TEX_WRAP_MIRROR, TEX_WRAP_REPEAT, TRI_ALPHA,
};
use crate::gpu::{Buffer, Gpu, Kernel};
use crate::scene::bvh::{Bvh, MAX_TRIANGLES};
use crate::scene::wide_bvh::{WideBvh, BVH_STACK, BVH_WIDTH};
use crate::scene::{AlphaMode, Environment, LightKind, Scene};
use anyhow::{bail, Result};
use glam::Vec3;
use std::time::Instant;

// The kernels' specialisation constants (the prelude declares them, with
// these defaults; `SceneFeatures::overrides` gives their values).
crate::gpu_overrides! {
    overrides;
    /// Some metal is smooth (a perfect mirror), some material is glass,
    /// some dielectric has a specular layer (docs/materials.md), some metal
    /// or specular layer is rough (GGX, lib/microfacet.wgsl).
    override HAS_MIRROR: bool = true;
    override HAS_GLASS: bool = true;
    override HAS_COAT: bool = true;
    override HAS_GGX: bool = true;
    /// The emitter table has entries; some are punctual lights; an
    /// environment image lights the scene.
    override HAS_EMITTERS: bool = true;
    override HAS_LIGHTS: bool = true;
    override HAS_ENV: bool = true;
    /// Some material has a texture; some a normal map (lib/shading.wgsl's
    /// normal_mapped); some lets rays through (alpha MASK or BLEND:
    /// cut_out; off by default, for the kernels that trace without
    /// shading, bvh_probe.wgsl).
    override HAS_TEXTURES: bool = true;
    override HAS_NORMAL_MAPS: bool = true;
    override HAS_ALPHA: bool = false;
    /// The scene-relative part of the ray offset (lib/sampling.wgsl's
    /// `offset_origin`; `GpuScene::scene_eps`).
    override SCENE_EPS: f32 = 0.0;
    /// The traversal counts node visits and triangle tests (lib/bvh.wgsl).
    override BVH_STATS: bool = false;
    /// The arrays that may outgrow one binding (lib/scene.wgsl): the parts
    /// in use and the index of part k's first element.
    override VERTS_PARTS: u32 = 1;
    override VERTS_AT_1: u32 = 0;
    override VERTS_AT_2: u32 = 0;
    override VERTS_AT_3: u32 = 0;
    override SHADING_PARTS: u32 = 1;
    override SHADING_AT_1: u32 = 0;
    override SHADING_AT_2: u32 = 0;
    override SHADING_AT_3: u32 = 0;
    override NODES_PARTS: u32 = 1;
    override NODES_AT_1: u32 = 0;
}

/// The arrays of shaders/lib/scene.wgsl that may span several bindings:
/// each part's binding name, and its overrides (the parts in use, then
/// where parts 1, 2, ... start).
const ARRAY_BINDINGS: [(&[&str], &[&str]); 3] = [
    (&["tri_verts_0", "tri_verts_1", "tri_verts_2", "tri_verts_3"], &[VERTS_PARTS, VERTS_AT_1, VERTS_AT_2, VERTS_AT_3]),
    (
        &["tri_shading_0", "tri_shading_1", "tri_shading_2", "tri_shading_3"],
        &[SHADING_PARTS, SHADING_AT_1, SHADING_AT_2, SHADING_AT_3],
    ),
    (&["bvh_nodes_0", "bvh_nodes_1"], &[NODES_PARTS, NODES_AT_1]),
];

/// How an array is laid over its bindings: the parts in use, and the index
/// (in vec4 entries) at which each part after the first starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Split {
    pub parts: u32,
    pub starts: [u32; 3],
}

impl Split {
    /// An array in one binding.
    pub const WHOLE: Split = Split { parts: 1, starts: [0; 3] };
}

impl Default for Split {
    fn default() -> Split {
        Split::WHOLE
    }
}

/// What a kernel can be specialised to (its `override` constants).
#[derive(Clone, Copy, Debug, Default)]
pub struct SceneFeatures {
    /// Some metal is smooth (a perfect mirror).
    pub mirror: bool,
    pub glass: bool,
    /// Some dielectric has a specular layer.
    pub coat: bool,
    /// Some metal or layer is rough (GGX).
    pub microfacets: bool,
    pub emitters: bool,
    /// Some punctual light.
    pub lights: bool,
    /// An environment image instead of the constant background.
    pub environment: bool,
    /// Some material has a texture; some has a normal map; some lets rays
    /// through (alpha MASK or BLEND).
    pub textures: bool,
    pub normal_maps: bool,
    pub alpha: bool,
    /// The scene-relative part of the ray offset (see `offset_origin`).
    pub scene_eps: f32,
    /// The kernels count node visits and triangle tests (their statistics
    /// specialisation: `--stats`; `RenderStats::traversal`).
    pub traversal_stats: bool,
    /// How the vertex, shading and node arrays lie over their bindings
    /// (more than one for arrays larger than one binding).
    pub splits: [Split; 3],
}

impl SceneFeatures {
    /// Every override of a shading kernel (path_trace.wgsl).
    pub fn overrides(&self) -> Vec<(&'static str, f64)> {
        let b = |v: bool| if v { 1.0 } else { 0.0 };
        let mut o = vec![
            (HAS_MIRROR, b(self.mirror)),
            (HAS_GLASS, b(self.glass)),
            (HAS_COAT, b(self.coat)),
            (HAS_GGX, b(self.microfacets)),
            (HAS_EMITTERS, b(self.emitters)),
            (HAS_LIGHTS, b(self.lights)),
            (HAS_ENV, b(self.environment)),
            (HAS_TEXTURES, b(self.textures)),
            (HAS_NORMAL_MAPS, b(self.normal_maps)),
            (HAS_ALPHA, b(self.alpha)),
            (SCENE_EPS, self.scene_eps as f64),
        ];
        o.extend(self.layout_overrides());
        o
    }

    /// The overrides of shaders/lib/scene.wgsl and lib/bvh.wgsl alone:
    /// which arrays are split, and whether traversal is counted.
    pub fn layout_overrides(&self) -> Vec<(&'static str, f64)> {
        let mut o = vec![(BVH_STATS, if self.traversal_stats { 1.0 } else { 0.0 })];
        for ((_, names), split) in ARRAY_BINDINGS.iter().zip(self.splits) {
            o.push((names[0], split.parts as f64));
            o.extend(names[1..].iter().zip(split.starts).map(|(n, at)| (*n, at as f64)));
        }
        o
    }
}

/// The GGX alpha of glTF roughness `r` (0 for a smooth, delta lobe).
fn ggx_alpha(r: f32) -> f32 {
    if r > 0.0 {
        (r * r).max(ALPHA_MIN)
    } else {
        0.0
    }
}

/// An environment's sampling tables (`shaders/lib/environment.wgsl`): each
/// texel weighted by its luminance times sin(theta) at its row's centre
/// (its share of the sphere), an inclusive CDF over each row and one over
/// the rows' sums.
struct EnvironmentTables<'a> {
    env: &'a Environment,
    conditional: Vec<f32>,
    marginal: Vec<f32>,
    /// Luminance averaged over the sphere (strength included).
    mean_luminance: f64,
}

impl<'a> EnvironmentTables<'a> {
    fn new(env: &'a Environment) -> EnvironmentTables<'a> {
        let (w, h) = (env.image.width as usize, env.image.height as usize);
        let lum = Vec3::new(0.2126, 0.7152, 0.0722);
        let mut conditional = Vec::with_capacity(w * h);
        let mut rows = Vec::with_capacity(h);
        let mut sphere = 0.0f64;
        for y in 0..h {
            let theta = std::f64::consts::PI * (y as f64 + 0.5) / h as f64;
            let weights: Vec<f64> = env.image.pixels[y * w..(y + 1) * w]
                .iter()
                .map(|p| Vec3::from(*p).dot(lum).max(0.0) as f64 * theta.sin())
                .collect();
            let sum: f64 = weights.iter().sum();
            let mut acc = 0.0;
            for (x, wgt) in weights.iter().enumerate() {
                acc += wgt;
                conditional.push(if sum > 0.0 { (acc / sum) as f32 } else { (x + 1) as f32 / w as f32 });
            }
            conditional[y * w + w - 1] = 1.0;
            rows.push(sum);
            sphere += sum;
        }
        let mut marginal = Vec::with_capacity(h);
        let mut acc = 0.0;
        for (y, r) in rows.iter().enumerate() {
            acc += r;
            marginal.push(if sphere > 0.0 { (acc / sphere) as f32 } else { (y + 1) as f32 / h as f32 });
        }
        marginal[h - 1] = 1.0;
        // sum over texels of L sin(theta) dtheta dphi / (4 pi), dtheta dphi = 2 pi^2 / (w h).
        let mean_luminance = env.strength as f64 * sphere * 2.0 * std::f64::consts::PI.powi(2)
            / (w * h) as f64
            / (4.0 * std::f64::consts::PI);
        EnvironmentTables { env, conditional, marginal, mean_luminance }
    }

    /// `env_texels` (the texels times the strength) and `env_table` (its
    /// `EnvironmentHeader`, then the rows' CDFs, then the marginal).
    fn buffers(&self, select: f32) -> (Vec<[f32; 4]>, Vec<f32>) {
        let img = &self.env.image;
        let s = self.env.strength;
        let texels = img.pixels.iter().map(|p| [p[0] * s, p[1] * s, p[2] * s, 0.0]).collect();
        let header = EnvironmentHeader { width: img.width, height: img.height, rotation: self.env.rotation, select };
        let mut cdf = bytemuck::cast::<EnvironmentHeader, [f32; 4]>(header).to_vec();
        cdf.extend_from_slice(&self.conditional);
        cdf.extend_from_slice(&self.marginal);
        (texels, cdf)
    }
}

/// A buffer for a binding every tracing kernel declares: one zeroed element
/// when the scene has none (the kernels are then specialised never to read
/// it).
fn binding<T: bytemuck::Pod>(gpu: &Gpu, data: &[T], what: &str) -> Result<Buffer> {
    if data.is_empty() {
        gpu.buffer_with(&[T::zeroed()], what)
    } else {
        gpu.buffer_with(data, what)
    }
}

/// A material's textures as the kernels read them.
fn gpu_material_textures(m: &crate::scene::Material) -> MaterialTextures {
    let slot = |r: &Option<crate::scene::texture::TextureRef>| match r {
        Some(r) => {
            let t = r.transform;
            [[f32::from_bits(r.texture), f32::from_bits(r.texcoord), t[0], t[1]], [t[2], t[3], t[4], t[5]]]
        }
        None => [[f32::from_bits(NO_TEXTURE), 0.0, 0.0, 0.0], [0.0; 4]],
    };
    let (mode, cutoff) = match m.alpha_mode {
        AlphaMode::Opaque => (ALPHA_OPAQUE, 0.0),
        AlphaMode::Mask { cutoff } => (ALPHA_MASK, cutoff),
        AlphaMode::Blend => (ALPHA_BLEND, 0.0),
    };
    MaterialTextures {
        base_color: slot(&m.base_color_texture),
        metallic_roughness: slot(&m.metallic_roughness_texture),
        emissive: slot(&m.emissive_texture),
        normal: slot(&m.normal_texture),
        specular: slot(&m.specular_texture),
        specular_color: slot(&m.specular_color_texture),
        factors: [m.metallic, m.roughness, m.transmission, m.normal_scale],
        alpha: [f32::from_bits(if m.has_alpha() { mode } else { ALPHA_OPAQUE }), cutoff, m.alpha, 0.0],
    }
}

/// The scene's textures as `tex_texels` (RGBA8 words) and `tex_info`.
fn texture_buffers(scene: &Scene) -> (Vec<u32>, Vec<[u32; 4]>) {
    use crate::scene::texture::Wrap;
    let mut texels = Vec::new();
    let mut info = Vec::new();
    for t in &scene.textures {
        let wrap = |w: Wrap| match w {
            Wrap::Repeat => TEX_WRAP_REPEAT,
            Wrap::Clamp => TEX_WRAP_CLAMP,
            Wrap::Mirror => TEX_WRAP_MIRROR,
        };
        let flags = wrap(t.wrap[0]) | wrap(t.wrap[1]) << 2 | if t.nearest { TEX_NEAREST } else { 0 };
        info.push([texels.len() as u32, t.width, t.height, flags]);
        texels.extend(t.texels.iter().map(|p| u32::from_le_bytes(*p)));
    }
    (texels, info)
}

/// A material as the kernels read it.
pub fn gpu_material(m: &crate::scene::Material) -> Material {
    Material {
        base_color: [m.base_color.x, m.base_color.y, m.base_color.z, ggx_alpha(m.roughness)],
        emission: [m.emission.x, m.emission.y, m.emission.z, if m.double_sided { 1.0 } else { 0.0 }],
        lobes: [m.w_metal, m.w_glass, m.ior, if m.has_coat() { m.specular } else { 0.0 }],
        specular: m.specular_color.extend(0.0).into(),
    }
}

/// An array of vec4 entries in one buffer, or in up to `bindings` when it
/// is larger than `limit` bytes (one binding): the buffers, and how the
/// array lies over them. The bindings of parts not in use are bound to the
/// first buffer and never read (the kernels are specialised with *_PARTS).
fn split_upload(gpu: &Gpu, data: &[[f32; 4]], limit: u64, bindings: usize, what: &str) -> Result<(Vec<Buffer>, Split)> {
    let per_binding = (limit / 16).max(1) as usize;
    let parts = data.len().div_ceil(per_binding).max(1);
    if parts > bindings {
        bail!(
            "{what} need {} bytes, more than {bindings} bindings of this device's maxStorageBufferRange ({limit} bytes) hold",
            data.len() * 16
        );
    }
    let buffers = data.chunks(per_binding).map(|c| gpu.buffer_with(c, what)).collect::<Result<Vec<_>>>()?;
    let buffers = if buffers.is_empty() { vec![gpu.buffer_with(data, what)?] } else { buffers };
    let mut split = Split { parts: parts as u32, starts: [0; 3] };
    for k in 1..parts {
        split.starts[k - 1] = (k * per_binding) as u32;
    }
    Ok((buffers, split))
}

/// How a scene's arrays and hierarchy are laid out on the device.
#[derive(Clone, Copy, Debug)]
pub struct Layout {
    /// The most bytes one binding holds: arrays larger than this are split.
    pub binding_limit: u64,
    /// Children per BVH node (2 to `BVH_WIDTH`).
    pub bvh_width: usize,
}

pub struct GpuScene {
    /// The split arrays of shaders/lib/scene.wgsl, in `ARRAY_BINDINGS`
    /// order (vertices, shading, nodes), in one buffer or more each.
    arrays: [Vec<Buffer>; 3],
    materials: Buffer,
    emitters: Buffer,
    lights: Buffer,
    env_texels: Buffer,
    env_table: Buffer,
    tri_uvs: Buffer,
    tri_tangents: Buffer,
    tex_texels: Buffer,
    tex_info: Buffer,
    material_textures: Buffer,
    /// The traversal statistics' counters (`bvh_stats` in lib/bvh.wgsl).
    pub bvh_stats: Buffer,
    pub features: SceneFeatures,
    pub emitter_count: u32,
    /// `order[i]` is the scene triangle at GPU position `i`.
    pub order: Vec<u32>,
    pub triangles: usize,
    pub bvh_nodes: usize,
    pub bvh_depth: usize,
    pub bvh_seconds: f64,
    /// Bounds of the triangles (in the coordinates the GPU sees).
    pub bounds: (Vec3, Vec3),
    /// Total surface area and total triangle perimeter.
    pub area: f64,
    pub perimeter: f64,
}

impl GpuScene {
    /// The scene's buffers that `kernel` uses, by name (a kernel that
    /// traces rays but never shades reads only the triangles and nodes).
    pub fn bindings(&self, kernel: &Kernel) -> Vec<(&'static str, &Buffer)> {
        let mut all: Vec<(&'static str, &Buffer)> =
            vec![("materials", &self.materials), ("emitters", &self.emitters), ("lights", &self.lights)];
        all.extend([("env_texels", &self.env_texels), ("env_table", &self.env_table)]);
        all.extend([
            ("tri_uvs", &self.tri_uvs),
            ("tri_tangents", &self.tri_tangents),
            ("tex_texels", &self.tex_texels),
            ("tex_info", &self.tex_info),
            ("material_textures", &self.material_textures),
            ("bvh_stats", &self.bvh_stats),
        ]);
        for ((names, _), parts) in ARRAY_BINDINGS.iter().zip(&self.arrays) {
            all.extend(names.iter().enumerate().map(|(k, n)| (*n, parts.get(k).unwrap_or(&parts[0]))));
        }
        all.retain(|(name, _)| kernel.has_binding(name));
        all
    }

    pub fn upload(gpu: &Gpu, scene: &Scene) -> Result<GpuScene> {
        let layout = Layout { binding_limit: gpu.info.max_storage_buffer_range, bvh_width: BVH_WIDTH as usize };
        Self::upload_with(gpu, scene, &layout)
    }

    /// As `upload`, with the arrays and the hierarchy laid out as `layout`
    /// says (tests force small bindings and narrow nodes).
    pub fn upload_with(gpu: &Gpu, scene: &Scene, layout: &Layout) -> Result<GpuScene> {
        let limit = layout.binding_limit;
        if scene.triangles.len() > MAX_TRIANGLES {
            bail!("the scene has {} triangles; the BVH indexes at most {MAX_TRIANGLES}", scene.triangles.len());
        }
        let start = Instant::now();
        let binary = Bvh::build(&scene.triangles);
        let bvh = WideBvh::collapse(&binary, layout.bvh_width);
        let bvh_seconds = start.elapsed().as_secs_f64();
        if bvh.depth > BVH_STACK as usize + 1 {
            bail!("the scene's BVH is {} levels deep; the traversal's stack holds {BVH_STACK}", bvh.depth);
        }
        let (lo, hi) = scene.bounds();
        let extent = (hi - lo).max_element().max(lo.abs().max(hi.abs()).max_element() * 1e-3);
        let (verts, mut shading) = triangle_arrays(scene, &bvh);
        let env = scene.environment.as_ref().map(EnvironmentTables::new);
        let (mut emitters, lights, env_select) = emitter_table(scene, &binary, &bvh, env.as_ref(), &mut shading);
        // Without an environment the kernels never read its table, but its
        // binding holds at least the header and one entry.
        let (env_texels, env_table) =
            env.as_ref().map(|t| t.buffers(env_select)).unwrap_or_else(|| (vec![], vec![0.0; 5]));
        let materials: Vec<Material> = scene.materials.iter().map(gpu_material).collect();
        let material_textures: Vec<MaterialTextures> = scene.materials.iter().map(gpu_material_textures).collect();
        let (tex_texels, tex_info) = texture_buffers(scene);
        // Per triangle in GPU order, its corners' UV sets (with textures only).
        let mut tri_uvs: Vec<[f32; 4]> = Vec::new();
        let mut tri_tangents: Vec<[f32; 4]> = Vec::new();
        if !scene.uvs.is_empty() {
            for &t in &bvh.order {
                tri_uvs.extend_from_slice(&scene.uvs[t as usize]);
            }
        }
        if !scene.tangents.is_empty() {
            for &t in &bvh.order {
                tri_tangents.extend_from_slice(&scene.tangents[t as usize]);
            }
        }
        let used = |f: fn(&crate::scene::Material) -> bool| {
            scene.triangles.iter().any(|t| f(&scene.materials[t.material as usize]))
        };
        let nodes: &[[f32; 4]] = bytemuck::cast_slice(&bvh.nodes);
        let parts = |k: usize| ARRAY_BINDINGS[k].0.len();
        let (verts, verts_split) = split_upload(gpu, &verts, limit, parts(0), "the triangle vertices")?;
        let (shading, shading_split) = split_upload(gpu, &shading, limit, parts(1), "the triangle shading data")?;
        let (nodes, nodes_split) = split_upload(gpu, nodes, limit, parts(2), "the BVH nodes")?;
        let features = SceneFeatures {
            mirror: used(|m| m.w_metal > 0.0 && m.roughness == 0.0),
            glass: used(|m| m.w_glass > 0.0),
            coat: used(|m| m.has_coat()),
            microfacets: used(|m| m.has_microfacets()),
            emitters: !emitters.is_empty(),
            lights: !lights.is_empty(),
            environment: env.is_some(),
            textures: !tri_uvs.is_empty() && used(|m| m.has_textures()),
            normal_maps: !tri_uvs.is_empty() && !tri_tangents.is_empty() && used(|m| m.normal_texture.is_some()),
            alpha: used(|m| m.has_alpha()),
            splits: [verts_split, shading_split, nodes_split],
            scene_eps: extent * 1e-6,
            traversal_stats: false,
        };
        let emitter_count = emitters.len() as u32;
        if emitters.is_empty() {
            emitters.push(Emitter { tri: 0, cdf: 1.0 });
        }
        Ok(GpuScene {
            arrays: [verts, shading, nodes],
            materials: gpu.buffer_with(&materials, "the materials")?,
            emitters: gpu.buffer_with(&emitters, "the emitter table")?,
            lights: binding(gpu, &lights, "the punctual lights")?,
            env_texels: binding(gpu, &env_texels, "the environment image")?,
            env_table: binding(gpu, &env_table, "the environment's sampling tables")?,
            tri_uvs: binding(gpu, &tri_uvs, "the texture coordinates")?,
            tri_tangents: binding(gpu, &tri_tangents, "the tangents")?,
            tex_texels: binding(gpu, &tex_texels, "the textures")?,
            tex_info: binding(gpu, &tex_info, "the texture sizes")?,
            material_textures: gpu.buffer_with(&material_textures, "the materials' textures")?,
            bvh_stats: super::traversal::TraversalStats::buffer(gpu)?,
            features,
            emitter_count,
            triangles: bvh.order.len(),
            order: bvh.order,
            bvh_nodes: bvh.nodes.len(),
            bvh_depth: bvh.depth,
            bvh_seconds,
            bounds: (lo, hi),
            area: scene.triangles.iter().map(|t| t.area() as f64).sum(),
            perimeter: scene
                .triangles
                .iter()
                .map(|t| (0..3).map(|i| (t.p[(i + 1) % 3] - t.p[i]).length() as f64).sum::<f64>())
                .sum(),
        })
    }
}

/// Per triangle in GPU order, its vertices (p0, e1, e2, the flags in the
/// first w) and its shading data (the vertex normals, the material in the
/// first w; the emitter sampling density, set by `emitter_table`, in the
/// second).
fn triangle_arrays(scene: &Scene, bvh: &WideBvh) -> (Vec<[f32; 4]>, Vec<[f32; 4]>) {
    let mut verts: Vec<[f32; 4]> = Vec::with_capacity(3 * bvh.order.len());
    let mut shading: Vec<[f32; 4]> = Vec::with_capacity(3 * bvh.order.len());
    for &t in &bvh.order {
        let tri = &scene.triangles[t as usize];
        let m = &scene.materials[tri.material as usize];
        let [p0, p1, p2] = tri.p;
        let flags = f32::from_bits(if m.has_alpha() { TRI_ALPHA } else { 0 });
        for (p, w) in [(p0, flags), (p1 - p0, 0.0), (p2 - p0, 0.0)] {
            verts.push([p.x, p.y, p.z, w]);
        }
        let w = [f32::from_bits(tri.material), 0.0, 0.0];
        for (k, n) in tri.n.iter().enumerate() {
            shading.push([n.x, n.y, n.z, w[k]]);
        }
    }
    (verts, shading)
}

/// The emitter table (emissive triangles, punctual lights and the
/// environment, each chosen by its power, with its cumulative probability),
/// the lights, and the environment's selection probability; each emissive
/// triangle's sampling density goes into its shading data.
fn emitter_table(
    scene: &Scene,
    binary: &Bvh,
    bvh: &WideBvh,
    env: Option<&EnvironmentTables>,
    shading: &mut [[f32; 4]],
) -> (Vec<Emitter>, Vec<Light>, f32) {
    let mut emitters: Vec<Emitter> = Vec::new();
    let mut powers: Vec<f64> = Vec::new();
    let mut slot_of = vec![0u32; bvh.order.len()];
    for (slot, &t) in bvh.order.iter().enumerate() {
        slot_of[t as usize] = slot as u32;
    }
    let (lo, hi) = scene.bounds();
    // The emitter table in the binary hierarchy's order (the order it
    // had before the wide one: the same sums, so the same samples).
    for &t in &binary.order {
        let tri = &scene.triangles[t as usize];
        let m = &scene.materials[tri.material as usize];
        let slot = slot_of[t as usize];
        if m.is_emitter() {
            let sides = if m.double_sided { 2.0 } else { 1.0 };
            let lum = m.emission.dot(Vec3::new(0.2126, 0.7152, 0.0722)) as f64;
            powers.push(tri.area() as f64 * lum * sides);
            emitters.push(Emitter { tri: slot, cdf: 0.0 });
        }
    }
    // Punctual lights after the triangles, by flux / pi as the
    // triangles' entries (area x luminance x sides) are.
    let radius = 0.5 * (hi - lo).length() as f64;
    let mut lights: Vec<Light> = Vec::new();
    for l in &scene.lights {
        let lum = l.intensity.dot(Vec3::new(0.2126, 0.7152, 0.0722)) as f64;
        let (kind, power, cone) = match l.kind {
            LightKind::Point => (LIGHT_POINT, 4.0 * lum, [0.0; 2]),
            LightKind::Spot { inner, outer } => {
                let scale = 1.0 / (inner.cos() - outer.cos()).max(1e-3);
                let solid = 2.0 * (1.0 - (0.5 * (inner + outer) as f64).cos());
                (LIGHT_SPOT, solid * lum, [scale, -outer.cos() * scale])
            }
            LightKind::Directional => (LIGHT_DIRECTIONAL, radius * radius * lum, [0.0; 2]),
        };
        if power > 0.0 {
            powers.push(power);
            emitters.push(Emitter { tri: LIGHT_EMITTER | lights.len() as u32, cdf: 0.0 });
            lights.push(Light {
                position: l.position.extend(f32::from_bits(kind)).into(),
                direction: l.direction.extend(0.0).into(),
                intensity: l.intensity.extend(0.0).into(),
                cone: [cone[0], cone[1], 0.0, 0.0],
            });
        }
    }
    // The environment last, by the flux it sends into the scene's
    // bounding sphere over pi: 4 pi r^2 times its mean luminance.
    if let Some(env) = env.filter(|e| e.mean_luminance > 0.0) {
        powers.push(4.0 * std::f64::consts::PI * radius * radius * env.mean_luminance);
        emitters.push(Emitter { tri: ENV_EMITTER, cdf: 0.0 });
    }
    let mut env_select = 0.0;
    let total: f64 = powers.iter().sum();
    let mut acc = 0.0;
    for (e, p) in emitters.iter_mut().zip(&powers) {
        acc += p;
        e.cdf = (acc / total) as f32;
        if e.tri == ENV_EMITTER {
            env_select = (p / total) as f32;
        } else if e.tri & LIGHT_EMITTER != 0 {
            lights[(e.tri & !LIGHT_EMITTER) as usize].direction[3] = (p / total) as f32;
        } else {
            let area = scene.triangles[bvh.order[e.tri as usize] as usize].area() as f64;
            shading[3 * e.tri as usize + 1][3] = (p / total / area) as f32;
        }
    }
    if let Some(last) = emitters.last_mut() {
        last.cdf = 1.0;
    }
    (emitters, lights, env_select)
}
