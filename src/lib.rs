//! pipecast: headless GPU-compute global illumination on Vulkan.
//!
//! Layers, bottom up: `wgsl` (the Rust–WGSL contract's machinery), `gpu`
//! (the only code that speaks Vulkan: devices, buffers, kernels reflected by
//! naga, recorded submissions), `scene` (glTF loading, materials, camera,
//! BVH), `render` (the algorithms behind one `Renderer`), `image` (EXR, PNG,
//! error metrics), `bench` (the benchmark harness), `app` (the commands),
//! `piece` (a render in pieces and their merge) and `cli` (the flags).

pub mod app;
pub mod bench;
pub mod cli;
pub mod gpu;
pub mod image;
pub mod piece;
pub mod render;
pub mod scene;
pub mod wgsl;

/// The bundled default scene, so `pipecast render` works from any directory.
pub const DEFAULT_SCENE: &[u8] = include_bytes!("../scenes/cornell-box.gltf");
pub const DEFAULT_SCENE_NAME: &str = "cornell-box.gltf (built in)";

/// FNV-1a over `parts`, each closed by a separator: names a thing by what
/// made it (a cached reference, the render that pieces belong to).
pub fn fingerprint(parts: &[&[u8]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for part in parts {
        for &b in *part {
            h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
        h = (h ^ 0xff).wrapping_mul(0x100_0000_01b3);
    }
    h
}

/// What built this binary, as `build.rs` found it.
pub mod build {
    /// The commit ("unknown" outside a git checkout).
    pub const COMMIT: &str = env!("PIPECAST_COMMIT");
    /// "true" where the renderer's sources differed from the commit.
    pub const DIRTY: &str = env!("PIPECAST_DIRTY");
    /// A hash of the renderer's sources (Rust, kernels, lock file).
    pub const SOURCE_HASH: &str = env!("PIPECAST_SOURCE_HASH");
    /// The cargo profile ("release", "debug").
    pub const PROFILE: &str = env!("PIPECAST_PROFILE");

    /// One line of the above.
    pub fn describe() -> String {
        let dirty = match DIRTY {
            "true" => " with uncommitted changes",
            "false" => "",
            _ => " (whether changed unknown)",
        };
        format!("commit {COMMIT}{dirty}, sources {SOURCE_HASH}, {PROFILE} profile")
    }
}
