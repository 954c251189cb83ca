//! The scene as the renderers see it: world-space triangles with shading
//! normals and a material each, the materials, a camera, and the punctual
//! lights.

pub mod budget;
pub mod bvh;
pub mod load;
pub mod procedural;
mod tangents;
pub mod texture;
pub mod wide_bvh;

use crate::image::Image;
use glam::Vec3;

/// A material as pipecast models it: glTF's metallic-roughness BRDF with
/// transmission (docs/materials.md), a mixture of a metal (a perfect
/// mirror at roughness 0, else GGX with Schlick's Fresnel from the base
/// colour), a glass (smooth at roughness 0, else GGX reflection and
/// transmission), and the rest a dielectric (a Lambertian base
/// under a specular layer of weight `specular`, smooth or GGX, whose
/// Fresnel has F0 = ((ior - 1) / (ior + 1))^2), plus emission.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    pub base_color: Vec3,
    /// Emitted radiance (linear RGB).
    pub emission: Vec3,
    /// Emits from the back face too.
    pub double_sided: bool,
    pub w_dielectric: f32,
    pub w_metal: f32,
    pub w_glass: f32,
    pub ior: f32,
    /// glTF's perceptual roughness in [0, 1] (GGX alpha = roughness^2) of
    /// the metal, the glass and the dielectric's specular layer.
    pub roughness: f32,
    /// Weight in [0, 1] of the dielectric's specular layer
    /// (`KHR_materials_specular`'s factor, 1 by default); 0 leaves a pure
    /// Lambertian dielectric.
    pub specular: f32,
    /// `KHR_materials_specular`'s specularColorFactor (white by default):
    /// the layer's F0 is min(F0(ior) x this, 1) per channel.
    pub specular_color: Vec3,
    /// glTF's `metallicFactor` and transmission factor (w_metal and w_glass
    /// follow from them; a metallic-roughness texture scales the first).
    pub metallic: f32,
    pub transmission: f32,
    /// Textures scaling `base_color` (sRGB), metallic (blue) and roughness
    /// (green), and `emission` (sRGB).
    pub base_color_texture: Option<texture::TextureRef>,
    pub metallic_roughness_texture: Option<texture::TextureRef>,
    pub emissive_texture: Option<texture::TextureRef>,
    /// A tangent-space normal map (glTF's `normalTexture`) and its `scale`
    /// (x and y of the texel's normal are multiplied by it).
    pub normal_texture: Option<texture::TextureRef>,
    pub normal_scale: f32,
    /// `KHR_materials_specular`'s specularTexture (alpha: the layer's
    /// weight) and specularColorTexture (sRGB: its colour).
    pub specular_texture: Option<texture::TextureRef>,
    pub specular_color_texture: Option<texture::TextureRef>,
    /// glTF's `alphaMode` with the alpha of `baseColorFactor` (times the
    /// base colour texture's alpha where there is one).
    pub alpha_mode: AlphaMode,
    pub alpha: f32,
}

/// How a material's alpha cuts it out (glTF's `alphaMode`): `Mask` leaves
/// the surface where alpha >= the cutoff and removes it elsewhere; `Blend`
/// keeps it with probability alpha (stochastic transparency: a ray passes
/// through it otherwise).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AlphaMode {
    Opaque,
    Mask { cutoff: f32 },
    Blend,
}

impl Material {
    /// A Lambertian material: a dielectric without a specular layer.
    pub fn diffuse(name: &str, albedo: Vec3) -> Material {
        Material {
            name: name.into(),
            base_color: albedo,
            emission: Vec3::ZERO,
            double_sided: false,
            w_dielectric: 1.0,
            w_metal: 0.0,
            w_glass: 0.0,
            ior: 1.5,
            roughness: 1.0,
            specular: 0.0,
            specular_color: Vec3::ONE,
            metallic: 0.0,
            transmission: 0.0,
            base_color_texture: None,
            metallic_roughness_texture: None,
            emissive_texture: None,
            normal_texture: None,
            normal_scale: 1.0,
            specular_texture: None,
            specular_color_texture: None,
            alpha_mode: AlphaMode::Opaque,
            alpha: 1.0,
        }
    }

    /// The dielectric part has a specular layer (also where a texture makes
    /// a metal partly dielectric).
    pub fn has_coat(&self) -> bool {
        (self.w_dielectric > 0.0 || self.metallic_roughness_texture.is_some()) && self.specular > 0.0
    }

    /// Some texture modulates the material (or bends its normals).
    pub fn has_textures(&self) -> bool {
        self.base_color_texture.is_some()
            || self.metallic_roughness_texture.is_some()
            || self.emissive_texture.is_some()
            || self.normal_texture.is_some()
            || self.specular_texture.is_some()
            || self.specular_color_texture.is_some()
    }

    /// Rays may pass through the surface somewhere.
    pub fn has_alpha(&self) -> bool {
        match self.alpha_mode {
            AlphaMode::Opaque => false,
            AlphaMode::Mask { cutoff } => self.base_color_texture.is_some() || self.alpha < cutoff,
            AlphaMode::Blend => self.base_color_texture.is_some() || self.alpha < 1.0,
        }
    }

    /// Some lobe is a GGX microfacet lobe (a rough metal, layer or glass;
    /// glass at IOR 1 is no interface, rough or not).
    pub fn has_microfacets(&self) -> bool {
        self.roughness > 0.0 && (self.w_metal > 0.0 || self.has_coat() || (self.w_glass > 0.0 && self.ior != 1.0))
    }

    pub fn is_emitter(&self) -> bool {
        self.emission.max_element() > 0.0
    }
}

/// A punctual light (`KHR_lights_punctual`) in world space. glTF's units
/// (candela, lux) are taken as the renderer's radiometric units, as
/// emission's are: a point or spot light's intensity is radiant intensity
/// (irradiance I cos / r^2 at distance r), a directional light's is the
/// irradiance on a surface facing it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    pub kind: LightKind,
    pub position: Vec3,
    /// Unit direction the light shines along (its node's -z).
    pub direction: Vec3,
    /// `color` x `intensity`, linear RGB.
    pub intensity: Vec3,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    Point,
    /// Cone half-angles in radians, 0 <= inner < outer <= pi / 2.
    Spot {
        inner: f32,
        outer: f32,
    },
    Directional,
}

/// Radiance arriving from every direction the scene leaves open: an
/// equirectangular image (`docs/materials.md`, Mitsuba's mapping: its
/// edges look along -z, its centre along +z, its top along +y), turned about
/// +y by `rotation` radians (the right-hand rule: -z towards -x) and scaled
/// by `strength`.
#[derive(Clone, Debug, PartialEq)]
pub struct Environment {
    pub image: Image,
    pub rotation: f32,
    pub strength: f32,
}

/// One triangle in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    pub p: [Vec3; 3],
    /// Unit vertex normals (the face normal when the mesh has none).
    pub n: [Vec3; 3],
    pub material: u32,
}

impl Triangle {
    pub fn area(&self) -> f32 {
        0.5 * (self.p[1] - self.p[0]).cross(self.p[2] - self.p[0]).length()
    }

    pub fn centroid(&self) -> Vec3 {
        (self.p[0] + self.p[1] + self.p[2]) / 3.0
    }
}

/// A pinhole camera: `forward` is the unit view direction, `up` the unit up
/// vector orthogonal to it, `yfov` the vertical field of view in radians.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub origin: Vec3,
    pub forward: Vec3,
    pub up: Vec3,
    pub yfov: f32,
    /// Width / height, when the scene says.
    pub aspect: Option<f32>,
}

impl Camera {
    /// A camera looking down -z at the whole of `bounds`, used when the scene has none.
    pub fn framing(lo: Vec3, hi: Vec3) -> Camera {
        let center = 0.5 * (lo + hi);
        let radius = (0.5 * (hi - lo).length()).max(f32::MIN_POSITIVE);
        let yfov = 45f32.to_radians();
        let distance = radius / (0.5 * yfov).sin();
        Camera { origin: center + Vec3::Z * distance, forward: -Vec3::Z, up: Vec3::Y, yfov, aspect: None }
    }
}

/// Everything a renderer needs from a scene file.
#[derive(Clone, Debug)]
pub struct Scene {
    pub triangles: Vec<Triangle>,
    pub materials: Vec<Material>,
    pub camera: Camera,
    pub lights: Vec<Light>,
    /// The environment (`--env`), which replaces the constant background.
    pub environment: Option<Environment>,
    /// The materials' textures, and per triangle (when any material has
    /// one) its corners' TEXCOORD_0 and TEXCOORD_1 as (u0, v0, u1, v1).
    pub textures: Vec<texture::Texture>,
    pub uvs: Vec<[[f32; 4]; 3]>,
    /// Per triangle (when any material has a normal map) its corners' unit
    /// tangents (xyz) and bitangent signs (w): the bitangent is
    /// w cross(normal, tangent), as glTF's TANGENT defines it.
    pub tangents: Vec<[[f32; 4]; 3]>,
    /// Messages about content that is ignored or approximated.
    pub warnings: Vec<String>,
}

impl Scene {
    /// A scene of `triangles` and `materials` seen by `camera`, with no
    /// lights, environment or textures (what a test or a generator builds).
    pub fn new(triangles: Vec<Triangle>, materials: Vec<Material>, camera: Camera) -> Scene {
        Scene {
            triangles,
            materials,
            camera,
            lights: Vec::new(),
            environment: None,
            textures: Vec::new(),
            uvs: Vec::new(),
            tangents: Vec::new(),
            warnings: Vec::new(),
        }
    }

    /// Axis-aligned bounds of every triangle.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for t in &self.triangles {
            for p in t.p {
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        if self.triangles.is_empty() {
            (Vec3::ZERO, Vec3::ZERO)
        } else {
            (lo, hi)
        }
    }

    /// Some triangle emits or some light shines.
    pub fn has_emitters(&self) -> bool {
        self.lights.iter().any(|l| l.intensity.max_element() > 0.0)
            || self.environment.as_ref().is_some_and(|e| e.strength > 0.0)
            || self.triangles.iter().any(|t| self.materials[t.material as usize].is_emitter())
    }
}
