//! Binned SAH bounding volume hierarchy, built on the CPU and flattened in
//! depth-first order for `shaders/lib/bvh.wgsl` (first child next to its
//! parent, second child by index).

use super::Triangle;
use bytemuck::{Pod, Zeroable};
use glam::Vec3;

const BINS: usize = 16;
/// Largest leaf the SAH may choose; deeper than `MAX_DEPTH` a leaf takes all.
const MAX_LEAF: usize = 8;
/// Must stay below the traversal stack (`BVH_STACK` in bvh.wgsl).
pub const MAX_DEPTH: usize = 60;
/// Marks an interior node in `GpuNode::b`.
const INTERIOR: u32 = 0x8000_0000;

/// One node as the GPU reads it (32 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuNode {
    pub lo: [f32; 3],
    /// Interior: index of the second child. Leaf: first triangle.
    pub a: u32,
    pub hi: [f32; 3],
    /// Interior: `INTERIOR | axis`. Leaf: triangle count.
    pub b: u32,
}

impl GpuNode {
    pub fn is_leaf(&self) -> bool {
        self.b & INTERIOR == 0
    }
}

/// A built hierarchy: nodes, and the triangle order its leaves index.
pub struct Bvh {
    pub nodes: Vec<GpuNode>,
    /// `order[i]` is the scene triangle stored at GPU position `i`.
    pub order: Vec<u32>,
    pub depth: usize,
}

#[derive(Clone, Copy)]
struct Aabb {
    lo: Vec3,
    hi: Vec3,
}

impl Aabb {
    const EMPTY: Aabb = Aabb { lo: Vec3::splat(f32::INFINITY), hi: Vec3::splat(f32::NEG_INFINITY) };

    fn grow(&mut self, b: &Aabb) {
        self.lo = self.lo.min(b.lo);
        self.hi = self.hi.max(b.hi);
    }

    fn grow_point(&mut self, p: Vec3) {
        self.lo = self.lo.min(p);
        self.hi = self.hi.max(p);
    }

    fn half_area(&self) -> f32 {
        let d = (self.hi - self.lo).max(Vec3::ZERO);
        d.x * d.y + d.y * d.z + d.z * d.x
    }
}

struct Builder<'a> {
    boxes: &'a [Aabb],
    centroids: &'a [Vec3],
    order: Vec<u32>,
    nodes: Vec<GpuNode>,
    depth: usize,
}

impl Bvh {
    pub fn build(triangles: &[Triangle]) -> Bvh {
        let boxes: Vec<Aabb> = triangles
            .iter()
            .map(|t| {
                let mut b = Aabb::EMPTY;
                t.p.iter().for_each(|&p| b.grow_point(p));
                b
            })
            .collect();
        let centroids: Vec<Vec3> = boxes.iter().map(|b| 0.5 * (b.lo + b.hi)).collect();
        let mut builder = Builder {
            boxes: &boxes,
            centroids: &centroids,
            order: (0..triangles.len() as u32).collect(),
            nodes: Vec::with_capacity(2 * triangles.len().div_ceil(2)),
            depth: 0,
        };
        if !triangles.is_empty() {
            builder.node(0, triangles.len(), 1);
        }
        Bvh { nodes: builder.nodes, order: builder.order, depth: builder.depth }
    }
}

impl Builder<'_> {
    fn node(&mut self, start: usize, end: usize, depth: usize) {
        self.depth = self.depth.max(depth);
        let items = &self.order[start..end];
        let mut bounds = Aabb::EMPTY;
        let mut cbounds = Aabb::EMPTY;
        for &i in items {
            bounds.grow(&self.boxes[i as usize]);
            cbounds.grow_point(self.centroids[i as usize]);
        }
        let index = self.nodes.len();
        self.nodes.push(GpuNode { lo: bounds.lo.into(), a: start as u32, hi: bounds.hi.into(), b: (end - start) as u32 });
        let n = end - start;
        if n == 1 || depth >= MAX_DEPTH {
            return;
        }
        let split = self.best_split(start, end, &bounds, &cbounds);
        let (axis, mid) = match split {
            Some(s) => s,
            None if n <= MAX_LEAF => return,
            None => {
                // No spatial split separates the centroids: halve by count.
                let axis = (cbounds.hi - cbounds.lo).max_position();
                (axis, start + n / 2)
            }
        };
        self.node(start, mid, depth + 1);
        let second = self.nodes.len() as u32;
        self.node(mid, end, depth + 1);
        self.nodes[index].a = second;
        self.nodes[index].b = INTERIOR | axis as u32;
    }

    /// The cheapest binned SAH split as (axis, partition point), or None when
    /// a leaf is cheaper (and allowed) or no bin boundary separates anything.
    fn best_split(&mut self, start: usize, end: usize, bounds: &Aabb, cbounds: &Aabb) -> Option<(usize, usize)> {
        let n = end - start;
        let extent = cbounds.hi - cbounds.lo;
        let mut best: Option<(f32, usize, usize)> = None;
        for axis in 0..3 {
            if !(extent[axis] > 0.0) {
                continue;
            }
            let scale = BINS as f32 / extent[axis];
            let bin_of = |c: Vec3| (((c[axis] - cbounds.lo[axis]) * scale) as usize).min(BINS - 1);
            let mut counts = [0usize; BINS];
            let mut boxes = [Aabb::EMPTY; BINS];
            for &i in &self.order[start..end] {
                let b = bin_of(self.centroids[i as usize]);
                counts[b] += 1;
                boxes[b].grow(&self.boxes[i as usize]);
            }
            let mut right_area = [0.0f32; BINS];
            let mut acc = Aabb::EMPTY;
            for b in (1..BINS).rev() {
                acc.grow(&boxes[b]);
                right_area[b] = acc.half_area();
            }
            let mut left = Aabb::EMPTY;
            let mut left_n = 0;
            for b in 0..BINS - 1 {
                left.grow(&boxes[b]);
                left_n += counts[b];
                let right_n = n - left_n;
                if left_n == 0 || right_n == 0 {
                    continue;
                }
                let cost = left.half_area() * left_n as f32 + right_area[b + 1] * right_n as f32;
                if best.is_none_or(|x| cost < x.0) {
                    best = Some((cost, axis, b));
                }
            }
        }
        let (cost, axis, bin) = best?;
        let leaf_cost = bounds.half_area() * n as f32;
        if n <= MAX_LEAF && cost >= leaf_cost {
            return None;
        }
        let scale = BINS as f32 / extent[axis];
        let lo = cbounds.lo[axis];
        let centroids = self.centroids;
        let items = &mut self.order[start..end];
        let mut mid = 0;
        for i in 0..items.len() {
            let b = (((centroids[items[i] as usize][axis] - lo) * scale) as usize).min(BINS - 1);
            if b <= bin {
                items.swap(i, mid);
                mid += 1;
            }
        }
        Some((axis, start + mid))
    }
}
