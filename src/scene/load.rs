//! glTF 2.0 (`.gltf`, `.glb`) to `Scene`.
//!
//! World positions are computed in f64 and stored relative to the centre of
//! the scene's bounds, so a scene placed far from the origin by its node
//! transforms keeps the precision of its vertex data.
//!
//! Accessors are read by this module, not by the gltf crate's readers, so
//! that every offset, stride and index is checked against the buffer it
//! points into: a malformed file is an error naming the file, never a panic.
//! What the node graph instances, the procedural meshes and the decoded
//! images are counted against the load budget (`budget.rs`) before any of
//! them is allocated, so no allocation is larger than the file's own data
//! or the budget justifies.
//!
//! Material mapping (the README carries the same table; docs/materials.md
//! the BRDF):
//! - emission = `emissiveFactor` x `KHR_materials_emissive_strength`, from the
//!   front face, both faces when `doubleSided`;
//! - w_metal = `metallicFactor`: Schlick's Fresnel from `baseColorFactor`
//!   with GGX of roughness `roughnessFactor`, a perfect mirror of
//!   reflectance `baseColorFactor` at roughness 0;
//! - w_glass = (1 - metallic) x `KHR_materials_transmission`, smooth, IOR from
//!   `KHR_materials_ior` (1.5 by default), transmission tinted by `baseColorFactor`;
//! - w_dielectric = the rest: Lambertian of albedo `baseColorFactor` under
//!   the specification's Fresnel mix with a specular layer (the same
//!   roughness; F0 from the IOR) of weight `KHR_materials_specular`'s
//!   `specularFactor` (1 by default, 0 leaves pure Lambert).

use super::budget::{self, LoadBudget};
use super::texture::{self, Texture, TextureRef, Wrap};
use super::{AlphaMode, Camera, Light, LightKind, Material, Scene, Triangle};
use anyhow::{anyhow, bail, Result};
use glam::{DMat4, DVec3, Vec3};
use gltf::accessor::{DataType, Dimensions};
use std::collections::BTreeSet;
use std::path::Path;

/// Extensions that pipecast models (or whose default meaning it models).
const MODELLED: &[&str] = &[
    "KHR_materials_emissive_strength",
    "KHR_materials_transmission",
    "KHR_materials_ior",
    "KHR_materials_specular",
    "KHR_lights_punctual",
    "KHR_texture_transform",
];

/// Loads a scene file within the default budget. `camera` picks the N-th
/// camera (in scene traversal order) instead of the first.
pub fn load_file(path: &Path, camera: Option<usize>) -> Result<Scene> {
    load_file_within(path, camera, &LoadBudget::default())
}

/// Loads a scene file within `budget`.
pub fn load_file_within(path: &Path, camera: Option<usize>, budget: &LoadBudget) -> Result<Scene> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| anyhow!("{name}: cannot read the file: {e}"))?;
    let base = path.parent().map(|p| if p.as_os_str().is_empty() { Path::new(".") } else { p });
    load_slice_within(&bytes, &name, base, camera, budget)
}

/// Loads a scene from memory within the default budget; external buffers
/// resolve against `base`.
pub fn load_slice(bytes: &[u8], name: &str, base: Option<&Path>, camera: Option<usize>) -> Result<Scene> {
    load_slice_within(bytes, name, base, camera, &LoadBudget::default())
}

/// Loads a scene from memory within `budget`.
pub fn load_slice_within(
    bytes: &[u8],
    name: &str,
    base: Option<&Path>,
    camera: Option<usize>,
    budget: &LoadBudget,
) -> Result<Scene> {
    let gltf = gltf::Gltf::from_slice_without_validation(bytes)
        .map_err(|e| anyhow!("{name}: not a valid glTF 2.0 file: {e}"))?;
    validate(&gltf.document, name)?;
    let doc = gltf.document;
    let buffers = load_buffers(&doc, base, gltf.blob, name)?;
    let buffers: Vec<&[u8]> = buffers.iter().map(|b| &b[..]).collect();
    let mut loader = Loader {
        name,
        doc: &doc,
        buffers,
        warnings: BTreeSet::new(),
        cameras: Vec::new(),
        lights: Vec::new(),
        base,
        budget: *budget,
        refused: None,
        textures: Vec::new(),
        texture_slots: Default::default(),
        textured: false,
        normal_maps: Vec::new(),
        triangles: Vec::new(),
    };
    loader.check_extensions();
    let materials = loader.materials();
    if let Some(e) = loader.refused.take() {
        return Err(e);
    }
    loader.textured = materials.iter().any(Material::has_textures);
    loader.normal_maps = materials.iter().map(|m| m.normal_texture.map(|t| t.texcoord)).collect();
    let default_material = materials.len() as u32;
    let scene = doc.default_scene().or_else(|| doc.scenes().next());
    let roots: Vec<gltf::Node> = match &scene {
        Some(s) => s.nodes().collect(),
        None => doc.nodes().collect(),
    };
    let procedural = match scene.as_ref().and_then(|s| s.extras().as_ref()) {
        Some(extras) => loader.procedural_meshes(extras.get())?,
        None => Vec::new(),
    };
    loader.check_budget(&roots, &procedural)?;
    for node in roots {
        loader.visit(node, DMat4::IDENTITY, default_material)?;
    }
    loader.procedural(procedural, default_material)?;
    let mut materials = materials;
    materials.push(Material::diffuse("(default)", Vec3::splat(0.8)));
    let center = loader.center();
    let (triangles, uvs, tangents) = loader.rebase(center)?;
    let (cameras, lights) = loader.rebase_cameras_and_lights(center);
    let mut scene = Scene {
        triangles,
        materials,
        camera: Camera::framing(Vec3::ZERO, Vec3::ONE),
        lights,
        environment: None,
        textures: std::mem::take(&mut loader.textures),
        uvs,
        tangents,
        warnings: Vec::new(),
    };
    let (lo, hi) = scene.bounds();
    scene.camera = match camera {
        Some(i) => *cameras.get(i).ok_or_else(|| {
            anyhow!("{name}: --camera {i} asked for, but the scene has {} perspective camera(s)", cameras.len())
        })?,
        None => cameras.first().copied().unwrap_or_else(|| Camera::framing(lo, hi)),
    };
    if scene.triangles.is_empty() {
        bail!("{name}: the scene has no triangles to render");
    }
    if !scene.has_emitters() {
        loader.warnings.insert("the scene has no emissive surfaces or lights: only the background lights it".into());
    }
    scene.warnings = loader.warnings.into_iter().map(|w| format!("{name}: {w}")).collect();
    Ok(scene)
}

/// Every buffer of the document: the GLB's BIN chunk, a base64 data URI,
/// or a file relative to `base`, at least as long as it declares.
fn load_buffers(
    doc: &gltf::Document,
    base: Option<&Path>,
    mut blob: Option<Vec<u8>>,
    name: &str,
) -> Result<Vec<Vec<u8>>> {
    let mut out = Vec::new();
    for buffer in doc.buffers() {
        let i = buffer.index();
        let data = match buffer.source() {
            gltf::buffer::Source::Bin => blob
                .take()
                .ok_or_else(|| anyhow!("{name}: buffer {i} refers to a GLB BIN chunk the file does not have"))?,
            gltf::buffer::Source::Uri(uri) => {
                read_uri(uri, base, &format!("buffer {i}")).map_err(|e| anyhow!("{name}: {e}"))?
            }
        };
        if data.len() < buffer.length() {
            bail!("{name}: buffer {i} holds {} bytes but declares {}", data.len(), buffer.length());
        }
        out.push(data);
    }
    Ok(out)
}

/// The bytes a buffer's or an image's URI names: a base64 data URI, or a
/// file relative to `base`; errors begin with `what` (the buffer or image).
fn read_uri(uri: &str, base: Option<&Path>, what: &str) -> Result<Vec<u8>> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, payload) =
            rest.split_once(";base64,").ok_or_else(|| anyhow!("{what}: only base64 data URIs are supported"))?;
        use base64::Engine as _;
        return base64::engine::general_purpose::STANDARD
            .decode(payload)
            .map_err(|e| anyhow!("{what}: invalid base64 data: {e}"));
    }
    let relative = percent_decode(uri.strip_prefix("file://").or(uri.strip_prefix("file:")).unwrap_or(uri))
        .ok_or_else(|| anyhow!("{what}: malformed URI '{uri}'"))?;
    let base = base.ok_or_else(|| {
        anyhow!("{what} refers to the external file '{relative}', which an embedded scene cannot have")
    })?;
    let path = base.join(&relative);
    std::fs::read(&path).map_err(|e| anyhow!("{what}: cannot read {}: {e}", path.display()))
}

/// Decodes %XX escapes of a URI path; None when malformed or not UTF-8.
fn percent_decode(uri: &str) -> Option<String> {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// The gltf crate's validation (index ranges, required fields), except that
/// POSITION accessors may lack min/max: pipecast computes bounds itself.
fn validate(doc: &gltf::Document, name: &str) -> Result<()> {
    use gltf::json::validation::{Error, Validate};
    let root = doc.as_json();
    // gltf-json's own validation indexes the POSITION accessor unchecked
    // (and panics when it is out of range), so check attribute indices first.
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let indices = prim.attributes.values().chain(prim.indices.iter());
            if let Some(bad) = indices.map(|a| a.value()).find(|&a| a >= root.accessors.len()) {
                bail!("{name}: not a valid glTF 2.0 file: meshes[{m}].primitives[{p}] names accessor {bad}, which does not exist");
            }
        }
    }
    let mut errors = Vec::new();
    root.validate(root, gltf::json::Path::new, &mut |path, error| {
        let p = path().to_string();
        let bounds = p.ends_with(".min") || p.ends_with(".max");
        if !(bounds && matches!(error, Error::Missing)) {
            errors.push(format!("{p}: {error}"));
        }
    });
    match errors.first() {
        None => Ok(()),
        Some(first) => bail!(
            "{name}: not a valid glTF 2.0 file: {first}{}",
            if errors.len() > 1 { format!(" (and {} more problems)", errors.len() - 1) } else { String::new() }
        ),
    }
}

/// The little-endian f32 at byte `o` (`accessor_bytes` has checked that
/// the accessor's elements lie within `b`).
fn f32_at(b: &[u8], o: usize) -> f32 {
    f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}

/// A triangle as loaded: world-space corners in f64, unit vertex normals,
/// material, the corners' (TEXCOORD_0, TEXCOORD_1) when the scene is
/// textured, and their tangents (`Scene::tangents`) when it is normal-mapped.
/// Three corners' vec4s (UV sets, tangents).
type PerCorner = [[f32; 4]; 3];

/// `KHR_texture_transform`: offset, rotation, scale, the TEXCOORD set it
/// overrides with.
type UvTransform = ([f32; 2], f32, [f32; 2], Option<u32>);

struct LoadedTriangle {
    p: [DVec3; 3],
    n: [Vec3; 3],
    material: u32,
    uv: [[f32; 4]; 3],
    tangent: [[f32; 4]; 3],
}

struct Loader<'a> {
    name: &'a str,
    doc: &'a gltf::Document,
    buffers: Vec<&'a [u8]>,
    warnings: BTreeSet<String>,
    /// Each camera with its world-space origin in f64.
    cameras: Vec<(Camera, DVec3)>,
    /// Each punctual light with its world-space position in f64.
    lights: Vec<(Light, DVec3)>,
    /// Where external images resolve.
    base: Option<&'a Path>,
    budget: LoadBudget,
    /// The first image that passed the budget (materials are read before
    /// the file is refused).
    refused: Option<anyhow::Error>,
    /// Decoded textures, and the slot of each glTF texture decoded so far
    /// (None: it could not be, and was warned about).
    textures: Vec<Texture>,
    texture_slots: std::collections::HashMap<usize, Option<u32>>,
    /// Some material has a texture: triangles carry their UV sets; and
    /// per material, the TEXCOORD set of its normal map, if it has one.
    textured: bool,
    normal_maps: Vec<Option<u32>>,
    triangles: Vec<LoadedTriangle>,
}

/// A mesh the scene's `extras` asks pipecast to generate (scene/procedural.rs).
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ProceduralMesh {
    mesh: String,
    triangles: u64,
    material: Option<usize>,
    center: [f64; 3],
    radius: f64,
}

impl<'a> Loader<'a> {
    /// The meshes listed under `pipecast_procedural` in the scene's extras
    /// (JSON text); other extras are ignored.
    fn procedural_meshes(&self, extras: &str) -> Result<Vec<ProceduralMesh>> {
        let name = self.name;
        let value: serde_json::Value =
            serde_json::from_str(extras).map_err(|e| anyhow!("{name}: the scene's extras are not JSON: {e}"))?;
        let Some(list) = value.get("pipecast_procedural") else { return Ok(Vec::new()) };
        serde_json::from_value(list.clone()).map_err(|e| anyhow!("{name}: extras.pipecast_procedural: {e}"))
    }

    /// Refuses a file whose node graph and procedural meshes instance more
    /// than the budget allows, counted before any of them is built.
    fn check_budget(&mut self, roots: &[gltf::Node<'a>], procedural: &[ProceduralMesh]) -> Result<()> {
        let mut counts = budget::count(self.name, roots.iter().cloned())?;
        for m in procedural {
            counts.triangles = counts.triangles.saturating_add(super::procedural::torus_knot_triangles(m.triangles));
        }
        let normal_mapped = self.normal_maps.iter().any(Option::is_some);
        self.budget.check(self.name, &counts, self.textured, normal_mapped)?;
        for mesh in self.doc.meshes() {
            for (p, prim) in mesh.primitives().enumerate() {
                let corners = prim.indices().or_else(|| prim.get(&gltf::Semantic::Positions)).map_or(0, |a| a.count());
                if prim.mode() == gltf::mesh::Mode::Triangles && corners % 3 != 0 {
                    self.warnings.insert(format!(
                        "mesh {}: primitive {p} has {corners} corners, not a multiple of 3: the last {} are ignored",
                        mesh.name().map(|n| format!("'{n}'")).unwrap_or_else(|| mesh.index().to_string()),
                        corners % 3
                    ));
                }
            }
        }
        Ok(())
    }

    /// Adds the procedural meshes.
    fn procedural(&mut self, meshes: Vec<ProceduralMesh>, default_material: u32) -> Result<()> {
        let name = self.name;
        for m in meshes {
            if m.mesh != "torus-knot" {
                bail!(
                    "{name}: extras.pipecast_procedural: unknown mesh '{}' (pipecast generates 'torus-knot')",
                    m.mesh
                );
            }
            let material = match m.material {
                Some(i) if i < self.doc.materials().len() => i as u32,
                Some(i) => bail!("{name}: extras.pipecast_procedural: material {i} does not exist"),
                None => default_material,
            };
            let tris = super::procedural::torus_knot(DVec3::from(m.center), m.radius, m.triangles)
                .map_err(|e| anyhow!("{name}: extras.pipecast_procedural: {e}"))?;
            self.triangles.extend(tris.into_iter().map(|(p, n)| LoadedTriangle {
                p,
                n: n.map(|v| v.as_vec3()),
                material,
                uv: [[0.0; 4]; 3],
                tangent: [[1.0, 0.0, 0.0, 1.0]; 3],
            }));
        }
        Ok(())
    }

    /// The centre of the triangles' bounds.
    fn center(&self) -> DVec3 {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for t in &self.triangles {
            for q in &t.p {
                lo = lo.min(*q);
                hi = hi.max(*q);
            }
        }
        if self.triangles.is_empty() {
            DVec3::ZERO
        } else {
            0.5 * (lo + hi)
        }
    }

    /// The triangles in f32, relative to `center`, with their UV sets and
    /// tangents where the scene needs them; those whose area vanishes in
    /// single precision are dropped with a warning.
    fn rebase(&mut self, center: DVec3) -> Result<(Vec<Triangle>, Vec<PerCorner>, Vec<PerCorner>)> {
        let mut out = Vec::with_capacity(self.triangles.len());
        let (mut uvs, mut tangents) = (Vec::new(), Vec::new());
        let normal_mapped = self.normal_maps.iter().any(Option::is_some);
        let mut collapsed = 0usize;
        for t in &self.triangles {
            let p = t.p.map(|q| (q - center).as_vec3());
            if !p.iter().all(|q| q.is_finite()) {
                bail!(
                    "{}: the scene spans more than single precision holds ({:?} from its centre)",
                    self.name,
                    t.p[0] - center
                );
            }
            if (p[1] - p[0]).cross(p[2] - p[0]).length_squared() > 0.0 {
                out.push(Triangle { p, n: t.n, material: t.material });
                if self.textured {
                    uvs.push(t.uv);
                }
                if normal_mapped {
                    tangents.push(t.tangent);
                }
            } else {
                collapsed += 1;
            }
        }
        if collapsed > 0 {
            self.warnings.insert(format!("{collapsed} triangle(s) have zero area in single precision and are skipped"));
        }
        Ok((out, uvs, tangents))
    }

    /// The cameras and lights relative to `center` in single precision;
    /// one that lies beyond it is skipped with a warning.
    fn rebase_cameras_and_lights(&mut self, center: DVec3) -> (Vec<Camera>, Vec<Light>) {
        let mut cameras = Vec::new();
        for (cam, origin) in &self.cameras {
            let origin = (*origin - center).as_vec3();
            if origin.is_finite() {
                cameras.push(Camera { origin, ..*cam });
            } else {
                self.warnings.insert("a camera lies beyond single precision from the scene and is skipped".into());
            }
        }
        let mut lights = Vec::new();
        for (light, position) in &self.lights {
            let position = (*position - center).as_vec3();
            if position.is_finite() {
                lights.push(Light { position, ..*light });
            } else {
                self.warnings.insert("a light lies beyond single precision from the scene and is skipped".into());
            }
        }
        (cameras, lights)
    }

    fn check_extensions(&mut self) {
        for ext in self.doc.extensions_used() {
            if !MODELLED.contains(&ext) {
                self.warnings.insert(format!("extension {ext} is not modelled and is ignored"));
            }
        }
    }

    /// The texture a material names for `slot` (its glTF name), decoded
    /// once: None, with a warning naming the image, where the image is
    /// missing or undecodable or the TEXCOORD set is not 0 or 1; the
    /// material then uses its factor alone.
    fn texture_ref(&mut self, info: &gltf::texture::Info, material: &str, slot: &str) -> Option<TextureRef> {
        let transform = info.texture_transform().map(|t| (t.offset(), t.rotation(), t.scale(), t.tex_coord()));
        self.texture_use(info.texture(), info.tex_coord(), transform, material, slot)
    }

    /// As `texture_ref` for a normal map, whose `KHR_texture_transform`
    /// the glTF crate leaves as JSON.
    fn normal_texture_ref(&mut self, info: &gltf::material::NormalTexture, material: &str) -> Option<TextureRef> {
        #[derive(serde::Deserialize)]
        #[serde(rename_all = "camelCase")]
        struct Transform {
            #[serde(default)]
            offset: [f32; 2],
            #[serde(default)]
            rotation: f32,
            #[serde(default = "unit_scale")]
            scale: [f32; 2],
            tex_coord: Option<u32>,
        }
        fn unit_scale() -> [f32; 2] {
            [1.0; 2]
        }
        let mut transform = None;
        if let Some(v) = info.extension_value("KHR_texture_transform") {
            match serde_json::from_value::<Transform>(v.clone()) {
                Ok(t) => transform = Some((t.offset, t.rotation, t.scale, t.tex_coord)),
                Err(e) => {
                    self.warnings.insert(format!(
                        "material '{material}': normalTexture's KHR_texture_transform is malformed ({e}): ignored"
                    ));
                }
            }
        }
        self.texture_use(info.texture(), info.tex_coord(), transform, material, "normalTexture")
    }

    /// A texture with its TEXCOORD set and KHR_texture_transform (offset,
    /// rotation, scale, the set it overrides with).
    fn texture_use(
        &mut self,
        t: gltf::texture::Texture,
        tex_coord: u32,
        transform: Option<UvTransform>,
        material: &str,
        slot: &str,
    ) -> Option<TextureRef> {
        let (offset, rotation, scale, texcoord) = match transform {
            Some((o, r, s, set)) => (o, r, s, set.unwrap_or(tex_coord)),
            None => ([0.0; 2], 0.0, [1.0; 2], tex_coord),
        };
        if texcoord > 1 {
            self.warnings.insert(format!(
                "material '{material}': {slot} reads TEXCOORD_{texcoord}; only TEXCOORD_0 and TEXCOORD_1 are read: the factor alone is used"
            ));
            return None;
        }
        let transform = TextureRef::transform(offset, rotation, scale);
        if !transform.iter().all(|v| v.is_finite()) {
            self.warnings.insert(format!("material '{material}': {slot}'s texture transform is not finite: ignored"));
            return None;
        }
        let slot_index = match self.texture_slots.get(&t.index()) {
            Some(cached) => *cached,
            None => {
                let decoded = self.decode_texture(&t);
                let index = decoded.map(|tex| {
                    self.textures.push(tex);
                    self.textures.len() as u32 - 1
                });
                self.texture_slots.insert(t.index(), index);
                index
            }
        };
        slot_index.map(|texture| TextureRef { texture, texcoord, transform })
    }

    /// Bytes of the textures decoded so far.
    fn texture_bytes(&self) -> u64 {
        self.textures.iter().map(|t| t.texels.len() as u64 * 4).sum()
    }

    /// A glTF texture's image decoded, with its sampler; None after a
    /// warning, or where it passes the budget (`refused` then says so).
    fn decode_texture(&mut self, t: &gltf::texture::Texture) -> Option<Texture> {
        let image = t.source();
        let label = match (image.name(), &image.source()) {
            (Some(n), _) => format!("image '{n}'"),
            (None, gltf::image::Source::Uri { uri, .. }) if !uri.starts_with("data:") => format!("image '{uri}'"),
            (None, _) => format!("image {}", image.index()),
        };
        let bytes: Result<Vec<u8>> = match image.source() {
            gltf::image::Source::View { view, .. } => {
                let buffer = self.buffers[view.buffer().index()];
                view.offset()
                    .checked_add(view.length())
                    .filter(|&end| end <= buffer.len())
                    .map(|end| buffer[view.offset()..end].to_vec())
                    .ok_or_else(|| anyhow!("its buffer view lies outside its buffer"))
            }
            gltf::image::Source::Uri { uri, .. } => read_uri(uri, self.base, "the image"),
        };
        let what = format!("{}: texture {} ({label})", self.name, t.index());
        let (budget, used) = (self.budget, self.texture_bytes());
        let mut over_budget = false;
        let mut check = |w: u32, h: u32| {
            let result = budget.check_image(&what, w as u64, h as u64, w as u64 * h as u64 * 4, used);
            over_budget = result.is_err();
            result
        };
        let decoded = bytes.and_then(|b| texture::decode(&b, &mut check));
        if over_budget {
            if let Err(e) = decoded {
                self.refused.get_or_insert(e);
            }
            return None;
        }
        match decoded {
            Ok((width, height, texels)) => {
                let sampler = t.sampler();
                let wrap = |m: gltf::texture::WrappingMode| match m {
                    gltf::texture::WrappingMode::ClampToEdge => Wrap::Clamp,
                    gltf::texture::WrappingMode::MirroredRepeat => Wrap::Mirror,
                    gltf::texture::WrappingMode::Repeat => Wrap::Repeat,
                };
                let nearest = sampler.mag_filter() == Some(gltf::texture::MagFilter::Nearest);
                Some(Texture {
                    name: label,
                    width,
                    height,
                    texels,
                    wrap: [wrap(sampler.wrap_s()), wrap(sampler.wrap_t())],
                    nearest,
                })
            }
            Err(e) => {
                self.warnings
                    .insert(format!("texture {} ({label}): {e:#}; its materials use their factors", t.index()));
                None
            }
        }
    }

    /// A `KHR_lights_punctual` light at its node; one that cannot shine (a
    /// non-finite or negative intensity, a degenerate direction) is skipped
    /// with a warning, spot cones are clamped to the specification's range.
    fn light(&mut self, light: &gltf::khr_lights_punctual::Light, world: DMat4, node: usize) {
        use gltf::khr_lights_punctual::Kind;
        let position = world.transform_point3(DVec3::ZERO);
        let direction = world.transform_vector3(-DVec3::Z).normalize_or_zero().as_vec3();
        let intensity = Vec3::from(light.color()) * light.intensity();
        let name = light.name().map_or_else(|| format!("light {}", light.index()), |n| format!("light '{n}'"));
        if !(intensity.is_finite() && intensity.min_element() >= 0.0) || direction == Vec3::ZERO {
            self.warnings.insert(format!(
                "{name} (node {node}) has a negative, non-finite or degenerate intensity or direction and is skipped"
            ));
            return;
        }
        if light.range().is_some() {
            self.warnings.insert(format!(
                "{name}: range is not modelled: the light falls off as the inverse square at every distance"
            ));
        }
        let kind = match light.kind() {
            Kind::Point => LightKind::Point,
            Kind::Directional => LightKind::Directional,
            Kind::Spot { inner_cone_angle, outer_cone_angle } => {
                let half_pi = std::f32::consts::FRAC_PI_2;
                let outer = if outer_cone_angle.is_finite() { outer_cone_angle.clamp(1e-4, half_pi) } else { half_pi };
                let inner = if inner_cone_angle.is_finite() { inner_cone_angle.clamp(0.0, outer) } else { 0.0 };
                if (inner, outer) != (inner_cone_angle, outer_cone_angle) || inner >= outer {
                    self.warnings.insert(format!(
                        "{name}: cone angles {inner_cone_angle}, {outer_cone_angle} are outside 0 <= inner < outer <= pi/2; clamped"
                    ));
                }
                LightKind::Spot { inner: inner.min(outer * 0.999), outer }
            }
        };
        self.lights.push((Light { kind, position: Vec3::ZERO, direction, intensity }, position));
    }

    fn materials(&mut self) -> Vec<Material> {
        let mut out = Vec::new();
        for m in self.doc.materials() {
            let name = m.name().map(String::from).unwrap_or_else(|| format!("material {}", m.index().unwrap_or(0)));
            let pbr = m.pbr_metallic_roughness();
            let c = pbr.base_color_factor();
            let metallic = pbr.metallic_factor().clamp(0.0, 1.0);
            let transmission = m.transmission().map_or(0.0, |t| t.transmission_factor()).clamp(0.0, 1.0);
            let strength = m.emissive_strength().unwrap_or(1.0).max(0.0);
            let emission = Vec3::from(m.emissive_factor()).max(Vec3::ZERO) * strength;
            let w_metal = metallic;
            let w_glass = (1.0 - metallic) * transmission;
            let roughness = pbr.roughness_factor();
            let roughness = if roughness.is_finite() { roughness.clamp(0.0, 1.0) } else { 1.0 };
            let mut specular = 1.0;
            let mut specular_color = Vec3::ONE;
            let (mut specular_texture, mut specular_color_texture) = (None, None);
            if let Some(s) = m.specular() {
                let f = s.specular_factor();
                specular = if f.is_finite() { f.clamp(0.0, 1.0) } else { 1.0 };
                let c = Vec3::from(s.specular_color_factor());
                if c.is_finite() && c.min_element() >= 0.0 {
                    specular_color = c;
                } else {
                    self.warnings.insert(format!(
                        "material '{name}': specularColorFactor {c} is not finite and non-negative; using white"
                    ));
                }
                specular_texture = s.specular_texture().and_then(|i| self.texture_ref(&i, &name, "specularTexture"));
                specular_color_texture =
                    s.specular_color_texture().and_then(|i| self.texture_ref(&i, &name, "specularColorTexture"));
            }
            let mut ior = m.ior().unwrap_or(1.5);
            if !(ior.is_finite() && ior >= 1.0) {
                self.warnings.insert(format!("material '{name}': IOR {ior} is out of range; using 1.5"));
                ior = 1.5;
            }
            let base_color_texture =
                pbr.base_color_texture().and_then(|i| self.texture_ref(&i, &name, "baseColorTexture"));
            let metallic_roughness_texture =
                pbr.metallic_roughness_texture().and_then(|i| self.texture_ref(&i, &name, "metallicRoughnessTexture"));
            let emissive_texture = m.emissive_texture().and_then(|i| self.texture_ref(&i, &name, "emissiveTexture"));
            let normal_texture = m.normal_texture().and_then(|i| self.normal_texture_ref(&i, &name));
            let normal_scale = m.normal_texture().map_or(1.0, |i| i.scale());
            let normal_scale = if normal_scale.is_finite() { normal_scale } else { 1.0 };
            if m.occlusion_texture().is_some() {
                self.warnings.insert(format!(
                    "material '{name}': the occlusion texture is not modelled (a path tracer computes occlusion)"
                ));
            }
            let alpha = if c[3].is_finite() { c[3].clamp(0.0, 1.0) } else { 1.0 };
            let alpha_mode = match m.alpha_mode() {
                gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
                gltf::material::AlphaMode::Mask => {
                    let cutoff = m.alpha_cutoff().unwrap_or(0.5);
                    AlphaMode::Mask { cutoff: if cutoff.is_finite() { cutoff.max(0.0) } else { 0.5 } }
                }
                gltf::material::AlphaMode::Blend => AlphaMode::Blend,
            };
            let base_color = Vec3::new(c[0], c[1], c[2]);
            let base_color =
                if base_color.is_finite() { base_color.clamp(Vec3::ZERO, Vec3::ONE) } else { Vec3::splat(0.8) };
            out.push(Material {
                name,
                base_color,
                emission: if emission.is_finite() { emission } else { Vec3::ZERO },
                double_sided: m.double_sided(),
                w_dielectric: (1.0 - w_metal - w_glass).max(0.0),
                w_metal,
                w_glass,
                ior,
                roughness,
                specular,
                metallic,
                transmission,
                base_color_texture,
                metallic_roughness_texture,
                emissive_texture,
                normal_texture,
                normal_scale,
                specular_color,
                specular_texture,
                specular_color_texture,
                alpha_mode,
                alpha,
            });
        }
        out
    }

    /// Adds a node and its subtree (`check_budget` has walked the graph:
    /// it is acyclic, at most MAX_NODE_DEPTH deep, within the budget).
    fn visit(&mut self, node: gltf::Node<'a>, parent: DMat4, default_material: u32) -> Result<()> {
        let local = DMat4::from_cols_array_2d(&node.transform().matrix().map(|c| c.map(f64::from)));
        let world = parent * local;
        if !world.is_finite() {
            bail!("{}: node {} has a non-finite transform", self.name, node.index());
        }
        if let Some(cam) = node.camera() {
            match cam.projection() {
                gltf::camera::Projection::Perspective(p) => {
                    let origin = world.transform_point3(DVec3::ZERO);
                    let forward = world.transform_vector3(-DVec3::Z).normalize_or_zero().as_vec3();
                    let up_raw = world.transform_vector3(DVec3::Y).as_vec3();
                    let up = (up_raw - forward * up_raw.dot(forward)).normalize_or_zero();
                    let yfov = p.yfov();
                    if forward == Vec3::ZERO || up == Vec3::ZERO || !(yfov > 0.0 && yfov < std::f32::consts::PI) {
                        self.warnings.insert(format!("camera node {} is degenerate and is skipped", node.index()));
                    } else {
                        let aspect = p.aspect_ratio().filter(|a| a.is_finite() && *a > 0.0);
                        self.cameras.push((Camera { origin: Vec3::ZERO, forward, up, yfov, aspect }, origin));
                    }
                }
                gltf::camera::Projection::Orthographic(_) => {
                    self.warnings.insert("orthographic cameras are not supported and are skipped".into());
                }
            }
        }
        if let Some(light) = node.light() {
            self.light(&light, world, node.index());
        }
        if let Some(mesh) = node.mesh() {
            self.mesh(&mesh, world, default_material)?;
        }
        for child in node.children() {
            self.visit(child, world, default_material)?;
        }
        Ok(())
    }

    fn mesh(&mut self, mesh: &gltf::Mesh, world: DMat4, default_material: u32) -> Result<()> {
        let mesh_name = mesh.name().map(|n| format!("'{n}'")).unwrap_or_else(|| format!("{}", mesh.index()));
        let linear = glam::DMat3::from_mat4(world);
        let normal_matrix = linear.inverse().transpose().as_mat3();
        let flip = linear.determinant() < 0.0;
        for prim in mesh.primitives() {
            use gltf::mesh::Mode;
            let mode = prim.mode();
            if matches!(mode, Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip) {
                self.warnings.insert(format!("mesh {mesh_name}: {mode:?} primitives are not rendered"));
                continue;
            }
            let what = format!("mesh {mesh_name} positions");
            let pos_acc = prim
                .get(&gltf::Semantic::Positions)
                .ok_or_else(|| anyhow!("{}: mesh {mesh_name} has a primitive without POSITION", self.name))?;
            let positions = self.read_vec3(&pos_acc, &what)?;
            let normals = match prim.get(&gltf::Semantic::Normals) {
                Some(a) => {
                    let n = self.read_vec3(&a, &format!("mesh {mesh_name} normals"))?;
                    if n.len() != positions.len() {
                        bail!("{}: mesh {mesh_name}: NORMAL and POSITION counts differ", self.name);
                    }
                    Some(n)
                }
                None => None,
            };
            let mut sets: [Option<Vec<[f32; 2]>>; 2] = [None, None];
            if self.textured {
                for (k, set) in sets.iter_mut().enumerate() {
                    if let Some(a) = prim.get(&gltf::Semantic::TexCoords(k as u32)) {
                        let uv = self.read_uv(&a, &format!("mesh {mesh_name} TEXCOORD_{k}"))?;
                        if uv.len() != positions.len() {
                            bail!("{}: mesh {mesh_name}: TEXCOORD_{k} and POSITION counts differ", self.name);
                        }
                        *set = Some(uv);
                    }
                }
            }
            let indices: Vec<u32> = match prim.indices() {
                Some(a) => self.read_indices(&a, &format!("mesh {mesh_name} indices"))?,
                None => (0..positions.len() as u32).collect(),
            };
            if let Some(&bad) = indices.iter().find(|&&i| i as usize >= positions.len()) {
                bail!("{}: mesh {mesh_name}: index {bad} is out of range ({} vertices)", self.name, positions.len());
            }
            let corners: Vec<[u32; 3]> = match mode {
                Mode::Triangles => indices.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
                Mode::TriangleStrip => (2..indices.len())
                    .map(|i| {
                        if i % 2 == 0 {
                            [indices[i - 2], indices[i - 1], indices[i]]
                        } else {
                            [indices[i - 1], indices[i - 2], indices[i]]
                        }
                    })
                    .collect(),
                _ => (2..indices.len()).map(|i| [indices[0], indices[i - 1], indices[i]]).collect(),
            };
            let material = prim.material().index().map_or(default_material, |i| i as u32);
            let world_pos: Vec<DVec3> = positions.iter().map(|&p| world.transform_point3(p.as_dvec3())).collect();
            if world_pos.iter().any(|p| !p.is_finite()) {
                bail!("{}: mesh {mesh_name} has non-finite (NaN or infinite) vertex positions", self.name);
            }
            // Per corner, the object-space tangent of a normal-mapped material.
            let mut tangents: Option<Vec<[[f32; 4]; 3]>> = None;
            if let Some(Some(set)) = self.normal_maps.get(material as usize) {
                tangents = Some(match prim.get(&gltf::Semantic::Tangents) {
                    Some(a) => {
                        let t = self.read_floats::<4>(&a, Dimensions::Vec4, &format!("mesh {mesh_name} tangents"))?;
                        if t.len() != positions.len() {
                            bail!("{}: mesh {mesh_name}: TANGENT and POSITION counts differ", self.name);
                        }
                        corners.iter().map(|c| c.map(|i| t[i as usize])).collect()
                    }
                    None => {
                        let uv = sets[*set as usize].as_deref();
                        if uv.is_none() {
                            self.warnings.insert(format!(
                                "mesh {mesh_name}: its normal map reads TEXCOORD_{set}, which the mesh lacks: the map is read at (0, 0)"
                            ));
                        }
                        super::tangents::generate(&positions, normals.as_deref(), uv, &corners)
                    }
                });
            }
            let mut degenerate = 0usize;
            for (f, c) in corners.into_iter().enumerate() {
                let mut p = c.map(|i| world_pos[i as usize]);
                let face = (p[1] - p[0]).cross(p[2] - p[0]);
                if face.length_squared() <= 0.0 || !face.is_finite() {
                    degenerate += 1;
                    continue;
                }
                // The front face's normal: a mirroring transform reverses
                // the winding (glTF), so the corners are swapped below.
                let face_n = if flip { -face } else { face }.normalize().as_vec3();
                let mut n = match &normals {
                    Some(ns) => c.map(|i| {
                        let v = (normal_matrix * ns[i as usize]).normalize_or_zero();
                        if v.is_finite() && v != Vec3::ZERO {
                            v
                        } else {
                            face_n
                        }
                    }),
                    None => [face_n; 3],
                };
                let mut uv = c.map(|i| {
                    let at = |set: &Option<Vec<[f32; 2]>>| set.as_ref().map_or([0.0; 2], |s| s[i as usize]);
                    let (a, b) = (at(&sets[0]), at(&sets[1]));
                    [a[0], a[1], b[0], b[1]]
                });
                // Tangents are surface directions (the linear map, not the
                // normals' inverse transpose); a mirroring transform turns
                // the bitangent cross(n, t) around, so its sign flips.
                let mut tangent = [[1.0, 0.0, 0.0, 1.0]; 3];
                if let Some(t) = &tangents {
                    tangent = std::array::from_fn(|k| {
                        let [x, y, z, w] = t[f][k];
                        let v = (linear.as_mat3() * Vec3::new(x, y, z)).normalize_or_zero();
                        let sign = if (w < 0.0) != flip { -1.0 } else { 1.0 };
                        [v.x, v.y, v.z, sign]
                    });
                }
                if flip {
                    p.swap(1, 2);
                    n.swap(1, 2);
                    uv.swap(1, 2);
                    tangent.swap(1, 2);
                }
                self.triangles.push(LoadedTriangle { p, n, material, uv, tangent });
            }
            if degenerate > 0 {
                self.warnings.insert(format!("mesh {mesh_name}: {degenerate} zero-area triangle(s) skipped"));
            }
        }
        Ok(())
    }

    /// The bytes of an accessor: (data, stride, element size, count), checked
    /// against its buffer view and buffer.
    fn accessor_bytes(&self, acc: &gltf::Accessor, what: &str) -> Result<(&'a [u8], usize, usize, usize)> {
        if acc.sparse().is_some() {
            bail!("{}: {what}: sparse accessors are not supported", self.name);
        }
        let view = acc.view().ok_or_else(|| anyhow!("{}: {what}: accessor has no buffer view", self.name))?;
        let buffer = self.buffers[view.buffer().index()];
        let elem = acc.size();
        let stride = view.stride().unwrap_or(elem);
        let count = acc.count();
        let view_end = view.offset().checked_add(view.length());
        let view_bytes = match view_end {
            Some(end) if end <= buffer.len() => &buffer[view.offset()..end],
            _ => bail!("{}: {what}: buffer view {} lies outside its buffer", self.name, view.index()),
        };
        if count == 0 {
            return Ok((&view_bytes[..0], stride, elem, 0));
        }
        let need =
            (count - 1).checked_mul(stride).and_then(|x| x.checked_add(elem)).and_then(|x| x.checked_add(acc.offset()));
        match need {
            Some(n) if n <= view_bytes.len() && stride >= elem => {
                Ok((&view_bytes[acc.offset()..], stride, elem, count))
            }
            _ => bail!(
                "{}: {what}: accessor {} (count {count}, stride {stride}) overruns its buffer view",
                self.name,
                acc.index()
            ),
        }
    }

    fn read_vec3(&self, acc: &gltf::Accessor, what: &str) -> Result<Vec<Vec3>> {
        Ok(self.read_floats::<3>(acc, Dimensions::Vec3, what)?.into_iter().map(Vec3::from).collect())
    }

    /// A float accessor of N components (`dims`).
    fn read_floats<const N: usize>(&self, acc: &gltf::Accessor, dims: Dimensions, what: &str) -> Result<Vec<[f32; N]>> {
        if acc.data_type() != DataType::F32 || acc.dimensions() != dims {
            bail!("{}: {what}: expected float {dims:?}, found {:?} {:?}", self.name, acc.data_type(), acc.dimensions());
        }
        let (data, stride, _, count) = self.accessor_bytes(acc, what)?;
        Ok((0..count)
            .map(|i| {
                let o = i * stride;
                std::array::from_fn(|k| f32_at(data, o + 4 * k))
            })
            .collect())
    }

    /// TEXCOORD_n: float, or normalised unsigned byte or short, VEC2;
    /// non-finite values read as 0.
    fn read_uv(&self, acc: &gltf::Accessor, what: &str) -> Result<Vec<[f32; 2]>> {
        if acc.dimensions() != Dimensions::Vec2 {
            bail!("{}: {what}: expected VEC2, found {:?}", self.name, acc.dimensions());
        }
        let (data, stride, _, count) = self.accessor_bytes(acc, what)?;
        let read: fn(&[u8], usize) -> f32 = match (acc.data_type(), acc.normalized()) {
            (DataType::F32, _) => |b, k| f32_at(b, 4 * k),
            (DataType::U8, true) => |b, k| b[k] as f32 / 255.0,
            (DataType::U16, true) => |b, k| u16::from_le_bytes([b[2 * k], b[2 * k + 1]]) as f32 / 65535.0,
            (t, n) => bail!("{}: {what}: component type {t:?} (normalized {n}) is not allowed", self.name),
        };
        Ok((0..count)
            .map(|i| {
                let b = &data[i * stride..];
                [read(b, 0), read(b, 1)].map(|v| if v.is_finite() { v } else { 0.0 })
            })
            .collect())
    }

    fn read_indices(&self, acc: &gltf::Accessor, what: &str) -> Result<Vec<u32>> {
        if acc.dimensions() != Dimensions::Scalar {
            bail!("{}: {what}: expected SCALAR indices, found {:?}", self.name, acc.dimensions());
        }
        let (data, stride, _, count) = self.accessor_bytes(acc, what)?;
        let read: fn(&[u8]) -> u32 = match acc.data_type() {
            DataType::U8 => |b| b[0] as u32,
            DataType::U16 => |b| u16::from_le_bytes([b[0], b[1]]) as u32,
            DataType::U32 => |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            t => bail!("{}: {what}: index type {t:?} is not allowed", self.name),
        };
        Ok((0..count).map(|i| read(&data[i * stride..])).collect())
    }
}
