//! The load budget: what a scene file may make pipecast allocate, checked
//! before anything is allocated. A glTF file's size says little of what it
//! asks for: nodes may share subtrees (a chain of 60 nodes each listing the
//! next twice instances its leaf 2^59 times), many nodes may instance one
//! large mesh, a procedural mesh is a number in the scene's extras, and an
//! image's header states its size before its data. So the loader first
//! counts what the node graph instances, through a walk that visits each
//! node once and remembers its subtree's counts (`count`), and refuses a
//! file whose counts pass the budget; images are measured by their
//! headers, before they are decoded.
//!
//! The budget is the device memory a render stays within (which pipe
//! casting's graph shares): a triangle takes `bytes_per_triangle`
//! of it on the device, and the loader holds about three times that on the
//! host while it builds the scene and its BVH (measured: the 819,200
//! triangles of suite scene 9 take 86 MiB on the device and peak at 342 MiB
//! resident, device memory included, on lavapipe).

use anyhow::{bail, Result};
use std::collections::HashMap;

/// An error of a file that asks for more than the budget (the command
/// line adds the flags that set it).
#[derive(Debug)]
pub struct OverBudget(pub String);

impl std::fmt::Display for OverBudget {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for OverBudget {}

macro_rules! over_budget {
    ($($arg:tt)*) => { return Err(OverBudget(format!($($arg)*)).into()) };
}

/// The device memory a render stays within unless told otherwise.
pub const DEFAULT_MEMORY: u64 = 1 << 30;

/// Device bytes a triangle takes: its corners and normals (96 bytes) and
/// its share of the wide BVH (14 bytes on suite scene 9), then 48 bytes
/// more for its UV sets in a textured scene and 48 for its tangents in a
/// normal-mapped one.
const TRIANGLE_BYTES: u64 = 112;
const UV_BYTES: u64 = 48;
const TANGENT_BYTES: u64 = 48;

/// Nodes the graph may instance per byte of the budget (a node instance
/// costs a transform and, for a camera or light, a record on the host).
const BYTES_PER_NODE: u64 = 256;

/// Vertices and indices read per instanced triangle at most: a triangle
/// list without indices reads 3 a triangle, an indexed one about 3.5.
const READS_PER_TRIANGLE: u64 = 4;

/// Deepest node hierarchy accepted; deeper is taken as a malformed file.
pub const MAX_NODE_DEPTH: usize = 256;

/// What a file may make the loader allocate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LoadBudget {
    /// Device bytes for the scene (the render's memory budget).
    pub bytes: u64,
    /// Most triangles, overriding the ones `bytes` allows.
    pub max_triangles: Option<u64>,
}

impl Default for LoadBudget {
    fn default() -> LoadBudget {
        LoadBudget { bytes: DEFAULT_MEMORY, max_triangles: None }
    }
}

impl LoadBudget {
    /// Device bytes a triangle of a scene takes.
    pub fn bytes_per_triangle(textured: bool, normal_mapped: bool) -> u64 {
        TRIANGLE_BYTES + UV_BYTES * textured as u64 + TANGENT_BYTES * normal_mapped as u64
    }

    /// The most triangles a scene may instance (at most what the BVH
    /// indexes).
    pub fn triangles(&self, textured: bool, normal_mapped: bool) -> u64 {
        let t = self.max_triangles.unwrap_or(self.bytes / Self::bytes_per_triangle(textured, normal_mapped));
        t.min(super::bvh::MAX_TRIANGLES as u64)
    }

    /// The most node instances.
    pub fn nodes(&self) -> u64 {
        (self.bytes / BYTES_PER_NODE).max(4096)
    }

    /// What the budget allows, for errors.
    fn describe(&self, textured: bool, normal_mapped: bool) -> String {
        match self.max_triangles {
            Some(t) => format!("the limit of {}", t.min(super::bvh::MAX_TRIANGLES as u64)),
            None => format!(
                "the {} that the memory budget of {} MiB holds at {} bytes a triangle",
                self.triangles(textured, normal_mapped),
                self.bytes >> 20,
                Self::bytes_per_triangle(textured, normal_mapped)
            ),
        }
    }

    /// Refuses `triangles` instanced triangles, `reads` vertices and
    /// indices read through their instances, and `nodes` node instances
    /// above the budget; `name` names the file.
    pub fn check(&self, name: &str, counts: &Instanced, textured: bool, normal_mapped: bool) -> Result<()> {
        let limit = self.triangles(textured, normal_mapped);
        if counts.triangles > limit {
            over_budget!(
                "{name}: the scene instances {} triangles, more than {}",
                counts.triangles,
                self.describe(textured, normal_mapped)
            );
        }
        if counts.reads > READS_PER_TRIANGLE * limit.max(1 << 16) {
            over_budget!(
                "{name}: the scene reads {} vertices and indices through its node instances, more than {READS_PER_TRIANGLE} a triangle of {}",
                counts.reads,
                self.describe(textured, normal_mapped)
            );
        }
        if counts.nodes > self.nodes() {
            over_budget!(
                "{name}: the node graph instances {} nodes, more than the {} that the memory budget of {} MiB allows",
                counts.nodes,
                self.nodes(),
                self.bytes >> 20
            );
        }
        Ok(())
    }

    /// Refuses an image of `bytes` decoded bytes when `used` are already
    /// taken; `what` names it (with its file).
    pub fn check_image(&self, what: &str, width: u64, height: u64, bytes: u64, used: u64) -> Result<()> {
        if used.saturating_add(bytes) > self.bytes {
            over_budget!(
                "{what} is {width}x{height} ({} MiB decoded), more than the {} MiB left of the memory budget of {} MiB",
                bytes.div_ceil(1 << 20),
                self.bytes.saturating_sub(used) >> 20,
                self.bytes >> 20
            );
        }
        Ok(())
    }
}

/// What a node graph instances: each node's counts times the number of
/// paths that reach it from the scene's roots.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Instanced {
    pub triangles: u64,
    /// Vertices and indices the loader reads.
    pub reads: u64,
    pub nodes: u64,
}

impl Instanced {
    fn add(self, o: Instanced) -> Instanced {
        Instanced {
            triangles: self.triangles.saturating_add(o.triangles),
            reads: self.reads.saturating_add(o.reads),
            nodes: self.nodes.saturating_add(o.nodes),
        }
    }
}

/// A mesh's own counts: triangles, and vertices plus indices read.
fn mesh_counts(mesh: &gltf::Mesh) -> Instanced {
    use gltf::mesh::Mode;
    let mut c = Instanced::default();
    for prim in mesh.primitives() {
        let vertices = prim.get(&gltf::Semantic::Positions).map_or(0, |a| a.count() as u64);
        let corners = prim.indices().map_or(vertices, |a| a.count() as u64);
        let triangles = match prim.mode() {
            Mode::Triangles => corners / 3,
            Mode::TriangleStrip | Mode::TriangleFan => corners.saturating_sub(2),
            _ => continue,
        };
        c.triangles = c.triangles.saturating_add(triangles);
        c.reads = c.reads.saturating_add(vertices).saturating_add(corners);
    }
    c
}

/// Counts what the scene's `roots` instance: each node is walked once and
/// its subtree's counts remembered, so a graph of shared subtrees costs its
/// size, not its expansion. A cycle or a hierarchy deeper than
/// MAX_NODE_DEPTH is an error naming the file.
pub fn count<'a>(name: &str, roots: impl Iterator<Item = gltf::Node<'a>>) -> Result<Instanced> {
    let mut walk = Walk { name, done: HashMap::new(), meshes: HashMap::new(), open: Vec::new() };
    let mut total = Instanced::default();
    for root in roots {
        total = total.add(walk.subtree(root)?);
    }
    Ok(total)
}

struct Walk<'n> {
    name: &'n str,
    /// Each node's subtree counts, once known.
    done: HashMap<usize, Instanced>,
    meshes: HashMap<usize, Instanced>,
    /// The nodes on the path from the root being walked.
    open: Vec<usize>,
}

impl Walk<'_> {
    fn subtree(&mut self, node: gltf::Node) -> Result<Instanced> {
        if let Some(c) = self.done.get(&node.index()) {
            return Ok(*c);
        }
        if self.open.contains(&node.index()) || self.open.len() >= MAX_NODE_DEPTH {
            bail!(
                "{}: the node hierarchy is cyclic or deeper than {MAX_NODE_DEPTH} (node {})",
                self.name,
                node.index()
            );
        }
        let mut c = Instanced { nodes: 1, ..Instanced::default() };
        if let Some(mesh) = node.mesh() {
            c = c.add(*self.meshes.entry(mesh.index()).or_insert_with(|| mesh_counts(&mesh)));
        }
        self.open.push(node.index());
        for child in node.children() {
            c = c.add(self.subtree(child)?);
        }
        self.open.pop();
        self.done.insert(node.index(), c);
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_budget_scales_with_memory_and_the_scene_s_arrays() {
        let b = LoadBudget { bytes: 112 << 20, max_triangles: None };
        assert_eq!(b.triangles(false, false), 1 << 20);
        assert_eq!(b.triangles(true, true), (112 << 20) / 208);
        assert_eq!(LoadBudget { max_triangles: Some(7), ..b }.triangles(true, false), 7);
        assert_eq!(LoadBudget { bytes: 1 << 20, max_triangles: None }.nodes(), 4096);
        let over = Instanced { triangles: (1 << 20) + 1, reads: 0, nodes: 1 };
        let e = b.check("x.gltf", &over, false, false).unwrap_err().to_string();
        assert!(e.starts_with("x.gltf: the scene instances 1048577 triangles, more than the 1048576"), "{e}");
        assert!(b.check("x.gltf", &Instanced { triangles: 1 << 20, ..over }, false, false).is_ok());
        assert!(b.check_image("texture 0", 16384, 16384, 1 << 30, 0).is_err());
        assert!(b.check_image("texture 0", 1024, 1024, 4 << 20, 100 << 20).is_ok());
        assert!(b.check_image("texture 1", 1024, 1024, 4 << 20, 110 << 20).is_err());
    }
}
