//! A compact binary BVH built by obvhs and traversed here.
//!
//! Inputs: per-primitive AABBs. Output: a [`Bvh`] whose nodes are 32 bytes (obvhs' own node
//! is 48) and whose leaves index a contiguous range of the caller's primitives in BVH order
//! (the caller reorders its primitives by [`Bvh::order`] so that traversal never goes through
//! an index indirection).
//!
//! Traversal is closest-first with a fixed-size stack of (node, entry t) pairs, so popped
//! subtrees that now lie beyond the closest hit are skipped. The box test is the robust one
//! of Ize ("Robust BVH Ray Traversal", JCGT 2013): the exit distance is enlarged by
//! 2 gamma(3) so that rounding never culls a box the ray really touches, and rays parallel to
//! a slab (infinite reciprocal direction) never produce NaN-driven misses.

use std::time::Duration;

use glam::{Vec3A, Vec4};
use obvhs::{BvhBuildParams, aabb::Aabb, bvh2::builder::build_bvh2};

use super::watertight::RaySpace;

/// 2 gamma(3) for f32 (Pharr et al., PBRT 3.9): the relative slack on a slab exit distance.
const EXIT_SLACK: f32 = 2.0 * (3.0 * f32::EPSILON * 0.5) / (1.0 - 3.0 * f32::EPSILON * 0.5);

/// Traversal stacks up to this depth live on the call stack; deeper trees (pathological
/// inputs only) fall back to one heap allocation per query.
const INLINE_STACK: usize = 64;

/// A node: `lo = (min, first)`, `hi = (max, count)` with `first` and `count` stored as f32
/// bit patterns. `count == 0` marks an inner node whose children are `first` and `first + 1`;
/// otherwise the leaf holds primitives `first .. first + count` in BVH order.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
struct Node {
    lo: Vec4,
    hi: Vec4,
}

impl Node {
    fn new(aabb: &Aabb, first: u32, count: u32) -> Self {
        Self {
            lo: aabb.min.extend(f32::from_bits(first)),
            hi: aabb.max.extend(f32::from_bits(count)),
        }
    }
    #[inline(always)]
    fn first(&self) -> u32 {
        self.lo.w.to_bits()
    }
    #[inline(always)]
    fn count(&self) -> u32 {
        self.hi.w.to_bits()
    }
    fn min(&self) -> Vec3A {
        Vec3A::from_vec4(self.lo)
    }
    fn max(&self) -> Vec3A {
        Vec3A::from_vec4(self.hi)
    }

    /// Entry distance when the ray's `[t_min, t_max]` overlaps the box, else `None`.
    #[inline(always)]
    fn hit(&self, ray: &RaySpace, t_max: f32) -> Option<f32> {
        let lo = Vec3A::from_vec4(self.lo);
        let hi = Vec3A::from_vec4(self.hi);
        let near = Vec3A::select(ray.neg, hi, lo);
        let far = Vec3A::select(ray.neg, lo, hi);
        let t_near = (near - ray.origin) * ray.inv_dir;
        let t_far = (far - ray.origin) * ray.inv_dir;
        // Enlarging by a factor (not `+ |t| * slack`, which turns -inf into NaN) moves every
        // exit later, whatever its sign.
        let grow = Vec3A::select(
            t_far.cmpgt(Vec3A::ZERO),
            Vec3A::splat(1.0 + EXIT_SLACK),
            Vec3A::splat(1.0 - EXIT_SLACK),
        );
        let t_far = t_far * grow;
        // A NaN lane (origin exactly on a slab plane of a parallel ray: 0 * inf) fails the
        // comparison and takes the ray's own bound, which treats the slab as containing the
        // ray, the right answer for closed boxes.
        let t_min_v = Vec3A::splat(ray.t_min);
        let t_max_v = Vec3A::splat(t_max);
        let entry = Vec3A::select(t_near.cmpgt(t_min_v), t_near, t_min_v).max_element();
        let exit = Vec3A::select(t_far.cmplt(t_max_v), t_far, t_max_v).min_element();
        #[cfg(test)]
        BOX_TESTS.with(|c| c.set(c.get() + 1));
        // An infinite entry means a parallel ray outside a slab (`(lo - o) * inf`): it never
        // reaches the box, even though `inf <= inf` for an unbounded ray.
        (entry <= exit && entry < f32::INFINITY).then_some(entry)
    }
}

#[cfg(test)]
thread_local! {
    /// Box tests done by this thread, so tests can check that traversal culls.
    pub(crate) static BOX_TESTS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

/// What a leaf callback tells the traversal.
pub(crate) enum Flow {
    Continue,
    Stop,
}

/// A binary BVH over some primitives (triangles or instances).
#[derive(Clone, Debug, Default)]
pub(crate) struct Bvh {
    nodes: Vec<Node>,
    /// `order[i]` is the caller's index of the primitive at BVH position `i`.
    pub order: Vec<u32>,
    depth: usize,
}

impl Bvh {
    /// Builds over `aabbs` (all finite); an empty slice gives a BVH that nothing hits.
    pub fn build(aabbs: &[Aabb], params: BvhBuildParams) -> Self {
        if aabbs.is_empty() {
            return Self::default();
        }
        let mut build_time = Duration::ZERO;
        let bvh2 = build_bvh2(aabbs, params, &mut build_time);
        let nodes: Vec<Node> = bvh2
            .nodes
            .iter()
            .map(|n| Node::new(n.aabb(), n.first_index, n.prim_count))
            .collect();
        let mut this = Self {
            nodes,
            order: bvh2.primitive_indices,
            depth: 0,
        };
        this.depth = this.measure_depth();
        this
    }

    /// The root's bounds, or `None` for an empty BVH.
    pub fn bounds(&self) -> Option<(Vec3A, Vec3A)> {
        self.nodes.first().map(|n| (n.min(), n.max()))
    }

    /// Refits every box to its contents after the primitives moved, keeping the tree:
    /// `leaf_bounds(first, count)` gives the bounds of the primitives `first .. first + count`
    /// (BVH order), and inner boxes become the union of their children. The boxes are exact
    /// unions, as a fresh build's are, so traversal stays conservative; only the tree's
    /// quality (how well it splits the primitives) can degrade when they move far.
    pub fn refit(&mut self, leaf_bounds: impl Fn(u32, u32) -> (Vec3A, Vec3A)) {
        if self.nodes.is_empty() {
            return;
        }
        // obvhs' reinsertion leaves children anywhere in the array, so the bottom-up order
        // is the reverse of a depth-first (parents before children) order.
        let mut order = Vec::with_capacity(self.nodes.len());
        let mut todo = vec![0u32];
        while let Some(i) = todo.pop() {
            order.push(i);
            let n = &self.nodes[i as usize];
            if n.count() == 0 {
                todo.push(n.first());
                todo.push(n.first() + 1);
            }
        }
        for &i in order.iter().rev() {
            let n = self.nodes[i as usize];
            let (lo, hi) = if n.count() != 0 {
                leaf_bounds(n.first(), n.count())
            } else {
                let (a, b) = (
                    &self.nodes[n.first() as usize],
                    &self.nodes[n.first() as usize + 1],
                );
                (a.min().min(b.min()), a.max().max(b.max()))
            };
            self.nodes[i as usize] = Node {
                lo: lo.extend(n.lo.w),
                hi: hi.extend(n.hi.w),
            };
        }
    }

    /// The number of levels below the root, which bounds the traversal stack.
    fn measure_depth(&self) -> usize {
        let mut depth = 0;
        let mut todo = vec![(0u32, 0usize)];
        while let Some((i, d)) = todo.pop() {
            depth = depth.max(d);
            let n = &self.nodes[i as usize];
            if n.count() == 0 {
                todo.push((n.first(), d + 1));
                todo.push((n.first() + 1, d + 1));
            }
        }
        depth
    }

    /// Visits every leaf whose box the ray enters within `(ray.t_min, *t_max)`, nearest box
    /// first. `leaf(first, count, t_max)` tests the leaf's primitives and may shrink `t_max`
    /// (closest hit) or stop the traversal (any hit).
    #[inline(always)]
    pub fn traverse(
        &self,
        ray: &RaySpace,
        t_max: &mut f32,
        mut leaf: impl FnMut(u32, u32, &mut f32) -> Flow,
    ) {
        if self.depth < INLINE_STACK {
            let mut stack = [(0u32, 0f32); INLINE_STACK];
            self.traverse_with(&mut stack, ray, t_max, &mut leaf);
        } else {
            let mut stack = vec![(0u32, 0f32); self.depth + 1];
            self.traverse_with(&mut stack, ray, t_max, &mut leaf);
        }
    }

    #[inline(always)]
    fn traverse_with(
        &self,
        stack: &mut [(u32, f32)],
        ray: &RaySpace,
        t_max: &mut f32,
        leaf: &mut impl FnMut(u32, u32, &mut f32) -> Flow,
    ) {
        let Some(root) = self.nodes.first() else {
            return;
        };
        if root.hit(ray, *t_max).is_none() {
            return;
        }
        if root.count() != 0 {
            leaf(root.first(), root.count(), t_max);
            return;
        }
        let mut sp = 0usize;
        let mut pair = root.first() as usize;
        loop {
            let (mut near, mut far) = (&self.nodes[pair], &self.nodes[pair + 1]);
            let mut t_near = near.hit(ray, *t_max);
            let mut t_far = far.hit(ray, *t_max);
            if t_far.unwrap_or(f32::INFINITY) < t_near.unwrap_or(f32::INFINITY) {
                std::mem::swap(&mut near, &mut far);
                std::mem::swap(&mut t_near, &mut t_far);
            }
            // Leaves are tested at once (nearest first); inner nodes are descended into.
            let mut next = None;
            if t_near.is_some() {
                if near.count() != 0 {
                    if let Flow::Stop = leaf(near.first(), near.count(), t_max) {
                        return;
                    }
                } else {
                    next = Some(near.first());
                }
            }
            if let Some(tf) = t_far {
                if far.count() != 0 {
                    // The near leaf may have moved t_max in front of this box.
                    if tf <= *t_max && matches!(leaf(far.first(), far.count(), t_max), Flow::Stop) {
                        return;
                    }
                } else if next.is_none() {
                    next = Some(far.first());
                } else {
                    stack[sp] = (far.first(), tf);
                    sp += 1;
                }
            }
            pair = match next {
                Some(n) => n as usize,
                None => loop {
                    if sp == 0 {
                        return;
                    }
                    sp -= 1;
                    let (n, t) = stack[sp];
                    if t <= *t_max {
                        break n as usize;
                    }
                },
            };
        }
    }
}
