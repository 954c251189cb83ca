//! Binned SAH bounding volume hierarchy, built on the CPU and flattened in
//! depth-first order: a node's first child is the next node, and its "miss"
//! link is the next subtree in depth-first order (so the first child's miss
//! link is its sibling). `super::wide_bvh` collapses it into the wide nodes
//! the GPU traverses.

use super::Triangle;
use glam::Vec3;

const BINS: usize = 16;
/// Largest leaf (the count has `BVH_LEAF_SHIFT` bits in `BvhNode::leaf`).
pub const MAX_LEAF: usize = 4;
/// Cost of visiting a node relative to one triangle test (SAH).
const TRAVERSAL_COST: f32 = 1.0;
/// Past this depth splits halve by count, which bounds the builder's recursion.
const SAH_DEPTH: usize = 64;
/// Largest triangle index a leaf can address (28 bits).
pub const MAX_TRIANGLES: usize = 1 << (32 - BVH_LEAF_SHIFT);

/// The miss link past the last subtree.
pub const BVH_END: u32 = u32::MAX;
/// A leaf word is `first_triangle << BVH_LEAF_SHIFT | count`.
pub const BVH_LEAF_SHIFT: u32 = 4;
pub const BVH_LEAF_COUNT_MASK: u32 = (1 << BVH_LEAF_SHIFT) - 1;

/// One node (32 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct BvhNode {
    pub lo: [f32; 3],
    /// The next subtree in depth-first order; `BVH_END` past the last.
    pub miss: u32,
    pub hi: [f32; 3],
    /// 0 for an interior node; else `first_triangle << BVH_LEAF_SHIFT | count`.
    pub leaf: u32,
}

impl BvhNode {
    pub fn is_leaf(&self) -> bool {
        self.leaf != 0
    }
}

/// A built hierarchy: nodes, and the triangle order its leaves index.
pub struct Bvh {
    pub nodes: Vec<BvhNode>,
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

/// Builds the subtree over `order` (the triangles at positions `base..` of
/// the final order); node indices are local until merged into the parent.
struct Builder<'a> {
    boxes: &'a [Aabb],
    centroids: &'a [Vec3],
    order: &'a mut [u32],
    base: usize,
    nodes: Vec<BvhNode>,
    /// Second child of each interior node (0 for leaves), for linking.
    second: Vec<u32>,
    depth: usize,
    /// Levels at which the two children may still be built on two threads.
    parallel_levels: u32,
}

/// Subtrees smaller than this are built on the calling thread.
const PARALLEL_MIN: usize = 1 << 16;

impl Bvh {
    /// Builds the hierarchy on every core; `triangles.len()` must not
    /// exceed `MAX_TRIANGLES`.
    pub fn build(triangles: &[Triangle]) -> Bvh {
        Self::build_on(triangles, std::thread::available_parallelism().map_or(1, |n| n.get()))
    }

    /// Builds the hierarchy on up to `threads` threads (the tree does not
    /// depend on how many).
    pub fn build_on(triangles: &[Triangle], threads: usize) -> Bvh {
        assert!(triangles.len() <= MAX_TRIANGLES, "too many triangles for the BVH");
        let boxes: Vec<Aabb> = triangles
            .iter()
            .map(|t| {
                let mut b = Aabb::EMPTY;
                t.p.iter().for_each(|&p| b.grow_point(p));
                b
            })
            .collect();
        let centroids: Vec<Vec3> = boxes.iter().map(|b| 0.5 * (b.lo + b.hi)).collect();
        let mut order: Vec<u32> = (0..triangles.len() as u32).collect();
        let mut builder = Builder::new(&boxes, &centroids, &mut order, 0, threads.max(1).ilog2());
        if !triangles.is_empty() {
            builder.node(0, triangles.len(), 1);
            builder.link();
        }
        let (nodes, depth) = (builder.nodes, builder.depth);
        Bvh { nodes, order, depth }
    }
}

impl<'a> Builder<'a> {
    fn new(
        boxes: &'a [Aabb],
        centroids: &'a [Vec3],
        order: &'a mut [u32],
        base: usize,
        parallel_levels: u32,
    ) -> Builder<'a> {
        let capacity = 2 * order.len().div_ceil(2);
        Builder {
            boxes,
            centroids,
            order,
            base,
            nodes: Vec::with_capacity(capacity),
            second: Vec::with_capacity(capacity),
            depth: 0,
            parallel_levels,
        }
    }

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
        let n = end - start;
        let leaf = ((self.base + start) as u32) << BVH_LEAF_SHIFT | n as u32;
        self.nodes.push(BvhNode { lo: bounds.lo.into(), miss: BVH_END, hi: bounds.hi.into(), leaf });
        self.second.push(0);
        if n == 1 {
            return;
        }
        let split = if depth < SAH_DEPTH { self.best_split(start, end, &bounds, &cbounds) } else { None };
        let mid = match split {
            Some(s) => s,
            None if n <= MAX_LEAF => return,
            None => {
                // No bin boundary separates the centroids (or the tree is
                // already deep): halve by count along the widest axis.
                let axis = (cbounds.hi - cbounds.lo).max_position();
                let centroids = self.centroids;
                self.order[start..end].select_nth_unstable_by(n / 2, |&a, &b| {
                    centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
                });
                start + n / 2
            }
        };
        let second = if self.parallel_levels > 0 && n >= PARALLEL_MIN {
            self.children_in_parallel(start, mid, end, depth)
        } else {
            self.node(start, mid, depth + 1);
            let second = self.nodes.len() as u32;
            self.node(mid, end, depth + 1);
            second
        };
        self.nodes[index].leaf = 0;
        self.second[index] = second;
    }

    /// Builds the children over [start, mid) and [mid, end) on two threads
    /// and appends them (the same tree as building them in turn); returns
    /// the index of the second child.
    fn children_in_parallel(&mut self, start: usize, mid: usize, end: usize, depth: usize) -> u32 {
        let (boxes, centroids, levels) = (self.boxes, self.centroids, self.parallel_levels - 1);
        let (left, right) = self.order[start..end].split_at_mut(mid - start);
        let (base_l, base_r) = (self.base + start, self.base + mid);
        let build = |order: &mut [u32], base: usize| {
            let len = order.len();
            let mut b = Builder::new(boxes, centroids, order, base, levels);
            b.node(0, len, depth + 1);
            (b.nodes, b.second, b.depth)
        };
        let (l, r) = std::thread::scope(|scope| {
            let l = scope.spawn(|| build(left, base_l));
            let r = build(right, base_r);
            (l.join().expect("BVH builder thread"), r)
        });
        let mut second = 0;
        for (k, (nodes, seconds, child_depth)) in [l, r].into_iter().enumerate() {
            let offset = self.nodes.len() as u32;
            if k == 1 {
                second = offset;
            }
            self.nodes.extend(nodes);
            self.second.extend(seconds.into_iter().map(|s| if s == 0 { 0 } else { s + offset }));
            self.depth = self.depth.max(child_depth);
        }
        second
    }

    /// Sets every miss link: a first child misses to its sibling, a second
    /// child to its parent's miss target.
    fn link(&mut self) {
        let mut todo = vec![(0u32, BVH_END)];
        while let Some((i, miss)) = todo.pop() {
            self.nodes[i as usize].miss = miss;
            if !self.nodes[i as usize].is_leaf() {
                let second = self.second[i as usize];
                todo.push((i + 1, second));
                todo.push((second, miss));
            }
        }
    }

    /// The partition point of the cheapest binned SAH split, or None when
    /// a leaf is cheaper (and allowed) or no bin boundary separates anything.
    fn best_split(&mut self, start: usize, end: usize, bounds: &Aabb, cbounds: &Aabb) -> Option<usize> {
        let n = end - start;
        let extent = cbounds.hi - cbounds.lo;
        let mut best: Option<(f32, usize, usize)> = None;
        for axis in 0..3 {
            if extent[axis] <= 0.0 || extent[axis].is_nan() {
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
        // SAH in units of one triangle test: a split costs a node visit
        // (TRAVERSAL_COST) plus its children's tests, weighted by area.
        let leaf_cost = bounds.half_area() * n as f32;
        let split_cost = bounds.half_area() * TRAVERSAL_COST + cost;
        if n <= MAX_LEAF && split_cost >= leaf_cost {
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
        Some(start + mid)
    }
}
