//! pipecast: headless GPU-compute global illumination on Vulkan.
//!
//! Layers, bottom up: `gpu` (the only code that speaks Vulkan), `scene`
//! (glTF loading, materials, camera, BVH), `render` (the algorithms),
//! `image` (film, files, error metrics) and `app` (the commands).

pub mod app;
pub mod bench;
pub mod gpu;
pub mod image;
pub mod render;
pub mod scene;

/// The bundled default scene, so `pipecast render` works from any directory.
pub const DEFAULT_SCENE: &[u8] = include_bytes!("../scenes/cornell-box.gltf");
pub const DEFAULT_SCENE_NAME: &str = "cornell-box.gltf (built in)";
