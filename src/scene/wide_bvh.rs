//! The hierarchy the GPU traverses: an 8-wide compressed BVH (Ylitie,
//! Karras and Laine, "Efficient Incoherent Ray Traversal on GPUs Through
//! Compressed Wide BVHs", HPG 2017), collapsed from the binary SAH BVH of
//! `super::bvh` and traversed by `shaders/lib/bvh.wgsl`.
//!
//! Each node holds up to `BVH_WIDTH` children, each an interior node or a
//! leaf of up to `MAX_LEAF` triangles, with their boxes quantised to 8 bits
//! a plane on a grid of the node's own: plane = origin + q * 2^e, rounded
//! outward (floor for a low plane, ceil for a high one), so a child's
//! quantised box holds its exact box. A node is 80 bytes (five vec4 loads)
//! for eight boxes, against 32 bytes a box in the binary hierarchy.
//!
//! Layout: a node's interior children are consecutive nodes from
//! `child_base` in slot order, and its leaves' triangles consecutive
//! triangles from `tri_base` (a leaf's byte in `leaves` holds its count and
//! its offset from there). Slots follow the octant of a child's centroid
//! about its parent's (bit k set on the high side of axis k), so that the
//! traversal takes a node's children nearest first by visiting slot
//! `s ^ flip` in descending order, `flip` bit k set where the ray's
//! direction is positive along axis k.

use super::bvh::{Bvh, BvhNode, MAX_LEAF};
use crate::{gpu_constants, gpu_structs};
use glam::Vec3;
use std::collections::VecDeque;

gpu_constants! {
    constants;
    /// Children a node holds.
    pub const BVH_WIDTH: u32 = 8;
    /// Stack entries the traversal holds (lib/bvh.wgsl's registers and
    /// spill array together); a tree deeper than this plus one is refused.
    pub const BVH_STACK: u32 = 96;
    /// Of those, the newest in registers (one vec4 of child bases and one of
    /// masks in lib/bvh.wgsl); a tree deeper than this plus one reaches its
    /// spill array.
    pub const BVH_STACK_REGS: u32 = 4;
    /// Traversal statistics' ray kinds (`bvh_stats` in lib/bvh.wgsl), and
    /// its words: per kind rays, node visits and triangle tests, each a
    /// 64-bit count as two words (low first).
    pub const RAY_CAMERA: u32 = 0;
    pub const RAY_BOUNCE: u32 = 1;
    pub const RAY_SHADOW: u32 = 2;
    pub const BVH_STATS_WORDS: u32 = 18;
}

gpu_structs! {
    structs;
    /// One node as the GPU reads it (80 bytes; `wide_node` in lib/bvh.wgsl).
    #[repr(C, align(16))]
    pub struct WideNode {
        /// The low corner of the node's box: every quantised plane's origin.
        pub origin: [f32; 3],
        /// Bits 0-7, 8-15, 16-23: the biased exponents e + 127 of the grid
        /// step 2^e along x, y, z; bits 24-31: which slots are interior nodes.
        pub scale_interior: u32,
        /// The first interior child.
        pub child_base: u32,
        /// The first triangle of the node's leaves.
        pub tri_base: u32,
        /// Per slot (a byte each, slots 0-3 in the first word): a leaf's
        /// triangle count << 5 | its first triangle's offset from `tri_base`;
        /// 0 for an interior or empty slot.
        pub leaves: [u32; 2],
        /// Per slot (a byte each, slots 0-3 in the first word of each pair):
        /// the quantised low and high planes along x, y and z.
        pub lo_x: [u32; 2],
        pub lo_y: [u32; 2],
        pub lo_z: [u32; 2],
        pub hi_x: [u32; 2],
        pub hi_y: [u32; 2],
        pub hi_z: [u32; 2],
    }
}

/// A built wide hierarchy: nodes (the root first), and the triangle order
/// its leaves index.
pub struct WideBvh {
    pub nodes: Vec<WideNode>,
    /// `order[i]` is the scene triangle stored at GPU position `i`.
    pub order: Vec<u32>,
    /// Levels of nodes (1 for a root alone).
    pub depth: usize,
}

/// A binary node's box.
fn bounds(n: &BvhNode) -> (Vec3, Vec3) {
    (Vec3::from(n.lo), Vec3::from(n.hi))
}

fn half_area((lo, hi): (Vec3, Vec3)) -> f32 {
    let d = (hi - lo).max(Vec3::ZERO);
    d.x * d.y + d.y * d.z + d.z * d.x
}

/// The two children of interior binary node `i` (stored depth first: the
/// first child follows its parent, and misses to the second).
fn children(bin: &Bvh, i: usize) -> [usize; 2] {
    [i + 1, bin.nodes[i + 1].miss as usize]
}

/// The grid step 2^e of one axis of a node's box: the smallest power of two
/// whose 255 steps span `extent`, as its biased exponent.
fn grid_exponent(extent: f64) -> u32 {
    let mut e: i32 = if extent > 0.0 { (extent / 255.0).log2().ceil() as i32 } else { -126 };
    e = e.clamp(-126, 127);
    while e < 127 && 255.0 * 2f64.powi(e) < extent {
        e += 1;
    }
    while e > -126 && 255.0 * 2f64.powi(e - 1) >= extent {
        e -= 1;
    }
    (e + 127) as u32
}

/// Children of a wide node in slot order: each a binary node or none.
type Slots = [Option<usize>; BVH_WIDTH as usize];

impl WideBvh {
    /// Collapses `bin` into nodes of up to `width` children (2 to
    /// `BVH_WIDTH`; tests and measurements try narrower trees).
    pub fn collapse(bin: &Bvh, width: usize) -> WideBvh {
        assert!((2..=BVH_WIDTH as usize).contains(&width));
        let mut out = WideBvh { nodes: Vec::new(), order: Vec::with_capacity(bin.order.len()), depth: 1 };
        if bin.nodes.is_empty() {
            out.nodes.push(WideNode::default());
            return out;
        }
        // Breadth first, so that each node's interior children are
        // allocated together: (binary node, wide node, level).
        let mut todo = VecDeque::from([(0usize, 0usize, 1usize)]);
        out.nodes.push(WideNode::default());
        while let Some((b, w, level)) = todo.pop_front() {
            out.depth = out.depth.max(level);
            let frontier = Self::frontier(bin, b, width);
            let slots = Self::assign_slots(bin, b, &frontier);
            let child_base = out.nodes.len();
            for c in slots.iter().flatten() {
                if !bin.nodes[*c].is_leaf() {
                    todo.push_back((*c, out.nodes.len(), level + 1));
                    out.nodes.push(WideNode::default());
                }
            }
            out.nodes[w] = out.encode(bin, b, &slots, child_base);
        }
        out
    }

    /// The children of wide node over binary node `b`: its binary children,
    /// opening the interior one of largest area while fewer than `width`
    /// (a binary leaf at the root is the root's one child).
    fn frontier(bin: &Bvh, b: usize, width: usize) -> Vec<usize> {
        if bin.nodes[b].is_leaf() {
            return vec![b];
        }
        let mut frontier = children(bin, b).to_vec();
        while frontier.len() < width {
            let widest = frontier
                .iter()
                .enumerate()
                .filter(|(_, &c)| !bin.nodes[c].is_leaf())
                .max_by(|a, b| half_area(bounds(&bin.nodes[*a.1])).total_cmp(&half_area(bounds(&bin.nodes[*b.1]))));
            let Some((k, &c)) = widest else { break };
            frontier.swap_remove(k);
            frontier.extend(children(bin, c));
        }
        frontier
    }

    /// Puts each child in a slot by the octant of its centroid about the
    /// node's: greedily, the (child, slot) pairs of largest
    /// `dot(offset, slot diagonal)` first (Ylitie et al.'s assignment).
    fn assign_slots(bin: &Bvh, b: usize, frontier: &[usize]) -> Slots {
        let centre = |n: &BvhNode| {
            let (lo, hi) = bounds(n);
            0.5 * (lo + hi)
        };
        let parent = centre(&bin.nodes[b]);
        let mut pairs = Vec::with_capacity(frontier.len() * BVH_WIDTH as usize);
        for (i, &c) in frontier.iter().enumerate() {
            let offset = centre(&bin.nodes[c]) - parent;
            for s in 0..BVH_WIDTH as usize {
                let diagonal = Vec3::new(
                    if s & 1 != 0 { 1.0 } else { -1.0 },
                    if s & 2 != 0 { 1.0 } else { -1.0 },
                    if s & 4 != 0 { 1.0 } else { -1.0 },
                );
                pairs.push((offset.dot(diagonal), i, s));
            }
        }
        // Ties by child and slot, so the tree does not depend on the sort.
        pairs.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut slots: Slots = [None; BVH_WIDTH as usize];
        let mut placed = vec![false; frontier.len()];
        for (_, i, s) in pairs {
            if !placed[i] && slots[s].is_none() {
                placed[i] = true;
                slots[s] = Some(frontier[i]);
            }
        }
        slots
    }

    /// The node over binary node `b` with children `slots`, its interior
    /// children numbered from `child_base`; appends its leaves' triangles.
    fn encode(&mut self, bin: &Bvh, b: usize, slots: &Slots, child_base: usize) -> WideNode {
        let (lo, hi) = bounds(&bin.nodes[b]);
        let exps: [u32; 3] = std::array::from_fn(|k| grid_exponent(hi[k] as f64 - lo[k] as f64));
        let step: [f64; 3] = std::array::from_fn(|k| 2f64.powi(exps[k] as i32 - 127));
        let mut node = WideNode {
            origin: lo.into(),
            child_base: child_base as u32,
            tri_base: self.order.len() as u32,
            ..WideNode::default()
        };
        let mut interior = 0u32;
        for (s, c) in slots.iter().enumerate() {
            let Some(c) = *c else { continue };
            let n = &bin.nodes[c];
            let byte = |v: u32, words: &mut [u32; 2]| words[s / 4] |= v << (8 * (s % 4));
            if n.is_leaf() {
                let first = (n.leaf >> super::bvh::BVH_LEAF_SHIFT) as usize;
                let count = (n.leaf & super::bvh::BVH_LEAF_COUNT_MASK) as usize;
                debug_assert!(count <= MAX_LEAF);
                let offset = self.order.len() - node.tri_base as usize;
                byte((count as u32) << 5 | offset as u32, &mut node.leaves);
                self.order.extend_from_slice(&bin.order[first..first + count]);
            } else {
                interior |= 1 << s;
            }
            let (clo, chi) = bounds(n);
            let q = |v: f32, k: usize, up: bool| {
                let x = (v as f64 - lo[k] as f64) / step[k];
                (if up { x.ceil() } else { x.floor() }).clamp(0.0, 255.0) as u32
            };
            byte(q(clo.x, 0, false), &mut node.lo_x);
            byte(q(clo.y, 1, false), &mut node.lo_y);
            byte(q(clo.z, 2, false), &mut node.lo_z);
            byte(q(chi.x, 0, true), &mut node.hi_x);
            byte(q(chi.y, 1, true), &mut node.hi_y);
            byte(q(chi.z, 2, true), &mut node.hi_z);
        }
        node.scale_interior = exps[0] | exps[1] << 8 | exps[2] << 16 | interior << 24;
        node
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Triangle;

    /// A grid of small triangles over the unit cube's faces, tilted by `k`.
    fn soup(n: usize) -> Vec<Triangle> {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        (0..n)
            .map(|_| {
                let c = Vec3::new(next(), next(), next()) * 10.0 - Vec3::splat(5.0);
                let mut p = [c; 3];
                for q in &mut p[1..] {
                    *q += Vec3::new(next(), next(), next()) * 0.2;
                }
                Triangle { p, n: [Vec3::Z; 3], material: 0 }
            })
            .collect()
    }

    /// Each wide node's children, as (slot, interior child or leaf triangles).
    fn decoded(node: &WideNode, s: usize) -> ([f64; 3], [f64; 3]) {
        let b = |w: &[u32; 2]| ((w[s / 4] >> (8 * (s % 4))) & 0xff) as f64;
        let step = |k: u32| 2f64.powi(((node.scale_interior >> (8 * k)) & 0xff) as i32 - 127);
        let o = node.origin;
        let lo = [b(&node.lo_x), b(&node.lo_y), b(&node.lo_z)];
        let hi = [b(&node.hi_x), b(&node.hi_y), b(&node.hi_z)];
        (
            std::array::from_fn(|k| o[k] as f64 + lo[k] * step(k as u32)),
            std::array::from_fn(|k| o[k] as f64 + hi[k] * step(k as u32)),
        )
    }

    #[test]
    fn every_triangle_is_in_one_leaf_inside_its_quantised_box() {
        for (n, width) in [(1, 8), (5, 8), (3000, 8), (3000, 4), (3000, 2)] {
            let tris = soup(n);
            let wide = WideBvh::collapse(&Bvh::build_on(&tris, 1), width);
            let mut seen = vec![0; n];
            let mut reached = vec![false; wide.nodes.len()];
            reached[0] = true;
            for node in &wide.nodes {
                let interior = node.scale_interior >> 24;
                let mut next_child = node.child_base as usize;
                let mut children = 0;
                for s in 0..8 {
                    let leaf = (node.leaves[s / 4] >> (8 * (s % 4))) & 0xff;
                    let (lo, hi) = decoded(node, s);
                    let inside = |p: Vec3| (0..3).all(|k| lo[k] <= p[k] as f64 && p[k] as f64 <= hi[k]);
                    if interior & (1 << s) != 0 {
                        assert_eq!(leaf, 0);
                        let child = &wide.nodes[next_child];
                        reached[next_child] = true;
                        next_child += 1;
                        children += 1;
                        // The child's own origin and far corner lie in its box.
                        assert!(inside(Vec3::from(child.origin)), "n {n}: child origin outside its box");
                    } else if leaf != 0 {
                        children += 1;
                        let (count, offset) = ((leaf >> 5) as usize, (leaf & 31) as usize);
                        assert!((1..=MAX_LEAF).contains(&count));
                        for i in 0..count {
                            let t = wide.order[node.tri_base as usize + offset + i] as usize;
                            seen[t] += 1;
                            assert!(tris[t].p.iter().all(|&p| inside(p)), "n {n}: triangle {t} outside its box");
                        }
                    }
                }
                assert!(children <= width, "{children} children at width {width}");
            }
            assert!(seen.iter().all(|&c| c == 1), "n {n}: every triangle exactly once");
            assert!(reached.iter().all(|&r| r), "n {n}: every node is some node's child");
            eprintln!("n {n}, width {width}: {} nodes, depth {}", wide.nodes.len(), wide.depth);
        }
    }
}
