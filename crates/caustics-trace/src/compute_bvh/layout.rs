//! The compute-bvh backend's GPU records and the flattening of obvhs BVH2s into them.
//!
//! Inputs: a mesh (its triangles) or the instances' world bounds. Outputs: 64-byte node
//! *pairs* (the two children of one inner node, 32 bytes each: bounds, a child or primitive
//! offset and a primitive count), triangles in BVH order (48 bytes: three corners, the mesh
//! triangle index in the first corner's `w`) and 64-byte instance records. The GLSL side is
//! `shaders/common/cb_layout.glsl`; the size asserts below guard the layout.
//!
//! Why pairs: a GPU thread fetches both children of a node in one 64-byte read and tests
//! them together, as Aila and Laine's layout does, and closest-first ordering needs both
//! entry distances anyway. The root has no box of its own: pair `root` holds the root's
//! children (or the root leaf and an empty box), so every traversal step is a pair.

use bytemuck::{Pod, Zeroable};
use caustics_core::mesh::Mesh;
use glam::{Affine3A, DVec3, Mat3A, Vec3A};
use obvhs::{BvhBuildParams, aabb::Aabb, bvh2::builder::build_bvh2};

/// One child of a pair: `count == 0` is an inner child whose children are pair `meta`;
/// otherwise a leaf of `count` primitives starting at `meta` (triangles in a mesh BVH, one
/// instance index in the instance BVH).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuNode {
    pub min: [f32; 3],
    pub meta: u32,
    pub max: [f32; 3],
    pub count: u32,
}

/// The two children of one inner node.
pub type GpuPair = [GpuNode; 2];

/// One triangle in BVH order: corners `a`, `b`, `c` (object space) with the triangle's index
/// in its mesh stored as the bits of `a[3]`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuTriangle {
    pub a: [f32; 4],
    pub b: [f32; 4],
    pub c: [f32; 4],
}

/// One instance: the columns of the world-to-object linear map, each with one component of
/// the object-to-world translation in `w` (the ray enters as `inverse * (origin - t)`, as in
/// the CPU oracle), the root pair of its mesh BVH and its mask.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuInstance {
    pub columns: [[f32; 4]; 3],
    pub blas_root: u32,
    pub mask: u32,
    pub pad: [u32; 2],
}

const _: () = assert!(std::mem::size_of::<GpuNode>() == 32);
const _: () = assert!(std::mem::size_of::<GpuPair>() == 64);
const _: () = assert!(std::mem::size_of::<GpuTriangle>() == 48);
const _: () = assert!(std::mem::size_of::<GpuInstance>() == 64);

impl GpuNode {
    /// A box no ray enters (min above max on every axis), filling the second slot of a
    /// pair whose root is a leaf.
    pub const EMPTY: GpuNode = GpuNode {
        min: [f32::MAX; 3],
        meta: 0,
        max: [-f32::MAX; 3],
        count: 0,
    };

    fn new(aabb: &Aabb, meta: u32, count: u32) -> Self {
        Self {
            min: aabb.min.to_array(),
            meta,
            max: aabb.max.to_array(),
            count,
        }
    }
}

/// A binary tree in obvhs' convention: node 0 is the root, an inner node (`count == 0`) has
/// its children at `first` and `first + 1`, a leaf holds primitives `first .. first + count`
/// of the BVH order.
#[derive(Clone, Copy, Debug)]
struct TreeNode {
    aabb: Aabb,
    first: u32,
    count: u32,
}

/// A built BVH: its nodes and the caller's primitive index at each BVH position.
struct Tree {
    nodes: Vec<TreeNode>,
    order: Vec<u32>,
}

impl Tree {
    /// Builds over `aabbs` (non-empty, finite) with obvhs.
    fn build(aabbs: &[Aabb], params: BvhBuildParams) -> Tree {
        let mut build_time = std::time::Duration::ZERO;
        let bvh2 = build_bvh2(aabbs, params, &mut build_time);
        Tree {
            nodes: bvh2
                .nodes
                .iter()
                .map(|n| TreeNode {
                    aabb: *n.aabb(),
                    first: n.first_index,
                    count: n.prim_count,
                })
                .collect(),
            order: bvh2.primitive_indices,
        }
    }

    /// Splits every leaf of more than one primitive into a balanced subtree of single
    /// primitives; `aabbs` are the primitives' boxes in the caller's order.
    fn split_leaves(&mut self, aabbs: &[Aabb]) {
        let mut i = 0;
        while i < self.nodes.len() {
            let n = self.nodes[i];
            if n.count > 1 {
                let half = n.count / 2;
                let first_child = self.nodes.len() as u32;
                for (first, count) in [(n.first, half), (n.first + half, n.count - half)] {
                    let mut aabb = Aabb::empty();
                    for k in first..first + count {
                        aabb = aabb.union(&aabbs[self.order[k as usize] as usize]);
                    }
                    self.nodes.push(TreeNode { aabb, first, count });
                }
                self.nodes[i] = TreeNode {
                    aabb: n.aabb,
                    first: first_child,
                    count: 0,
                };
            }
            i += 1;
        }
    }

    /// Appends the tree's pairs to `out`; leaf `meta` is `leaf_meta(first)`. Returns the
    /// root pair's index and the number of pair levels (which bounds the pushes one
    /// traversal of this tree makes).
    fn flatten(&self, out: &mut Vec<GpuPair>, leaf_meta: impl Fn(u32) -> u32) -> (u32, u32) {
        let root_pair = out.len() as u32;
        out.push([GpuNode::EMPTY; 2]);
        let root = &self.nodes[0];
        if root.count != 0 {
            out[root_pair as usize][0] =
                GpuNode::new(&root.aabb, leaf_meta(root.first), root.count);
            return (root_pair, 1);
        }
        let mut depth = 1;
        let mut work = vec![(root_pair, root.first, 1u32)];
        while let Some((slot, first, d)) = work.pop() {
            depth = depth.max(d);
            for k in 0..2 {
                let n = &self.nodes[first as usize + k];
                out[slot as usize][k] = if n.count == 0 {
                    let p = out.len() as u32;
                    out.push([GpuNode::EMPTY; 2]);
                    work.push((p, n.first, d + 1));
                    GpuNode::new(&n.aabb, p, 0)
                } else {
                    GpuNode::new(&n.aabb, leaf_meta(n.first), n.count)
                };
            }
        }
        (root_pair, depth)
    }
}

/// One mesh's BVH as appended to the shared node and triangle arrays.
#[derive(Clone, Copy, Debug)]
pub struct BlasInfo {
    /// Root pair index, or `None` when the mesh has no hittable (non-zero-area) triangle.
    pub root_pair: Option<u32>,
    /// Pair levels.
    pub depth: u32,
    /// Object-space bounds of the hittable triangles.
    pub bounds: Option<Aabb>,
}

/// Appends `mesh`'s BVH pairs to `pairs` and its triangles (BVH order) to `tris`. The BVH is
/// built exactly as the CPU oracle builds it (same candidates, same obvhs parameters), so
/// both visit triangles in the same order and break exact ties the same way; as there, a
/// `deformable` mesh keeps its zero-area triangles, which a later refit may give an area.
pub fn append_blas(
    mesh: &Mesh,
    deformable: bool,
    pairs: &mut Vec<GpuPair>,
    tris: &mut Vec<GpuTriangle>,
) -> BlasInfo {
    // Zero-area triangles can never hit; the f64 test is exact for f32 corners.
    let candidates: Vec<(u32, Aabb)> = (0..mesh.triangle_count())
        .filter_map(|t| {
            let [a, b, c] = mesh.triangle(t);
            let area = (b.as_dvec3() - a.as_dvec3()).cross(c.as_dvec3() - a.as_dvec3());
            (deformable || area != DVec3::ZERO).then(|| {
                (
                    t as u32,
                    Aabb::new(a.min(b).min(c).into(), a.max(b).max(c).into()),
                )
            })
        })
        .collect();
    if candidates.is_empty() {
        return BlasInfo {
            root_pair: None,
            depth: 0,
            bounds: None,
        };
    }
    let aabbs: Vec<Aabb> = candidates.iter().map(|&(_, b)| b).collect();
    let tree = Tree::build(&aabbs, BvhBuildParams::medium_build());
    let tri_base = tris.len() as u32;
    tris.extend(tree.order.iter().map(|&k| {
        let prim = candidates[k as usize].0;
        let [a, b, c] = mesh.triangle(prim as usize);
        GpuTriangle {
            a: a.extend(f32::from_bits(prim)).to_array(),
            b: b.extend(0.0).to_array(),
            c: c.extend(0.0).to_array(),
        }
    }));
    let (root_pair, depth) = tree.flatten(pairs, |first| tri_base + first);
    BlasInfo {
        root_pair: Some(root_pair),
        depth,
        bounds: Some(tree.nodes[0].aabb),
    }
}

/// Refits one mesh BVH in place after its vertices moved (same topology): `pairs` are the
/// mesh's pairs as [`append_blas`] appended them (root first, every pair before the pairs of
/// its children), whose indices start at `pair_base`; `tris` its triangles, from index
/// `tri_base`. The triangles take their corners from `positions` through the mesh's
/// `indices`, then every box becomes the exact union of its contents, bottom-up, as the CPU
/// oracle's refit does. Returns the new object-space bounds of the mesh.
pub fn refit_blas(
    positions: &[glam::Vec3],
    indices: &[u32],
    pairs: &mut [GpuPair],
    pair_base: u32,
    tris: &mut [GpuTriangle],
    tri_base: u32,
) -> Option<Aabb> {
    for tri in tris.iter_mut() {
        let prim = tri.a[3].to_bits() as usize;
        let [a, b, c] = [0, 1, 2].map(|k| positions[indices[3 * prim + k] as usize]);
        *tri = GpuTriangle {
            a: a.extend(tri.a[3]).to_array(),
            b: b.extend(0.0).to_array(),
            c: c.extend(0.0).to_array(),
        };
    }
    let node_box = |n: &GpuNode| Aabb::new(Vec3A::from(n.min), Vec3A::from(n.max));
    for p in (0..pairs.len()).rev() {
        for k in 0..2 {
            let n = pairs[p][k];
            if n == GpuNode::EMPTY {
                continue;
            }
            let aabb = if n.count == 0 {
                let children = &pairs[(n.meta - pair_base) as usize];
                node_box(&children[0]).union(&node_box(&children[1]))
            } else {
                let first = (n.meta - tri_base) as usize;
                let mut b = Aabb::empty();
                for t in &tris[first..first + n.count as usize] {
                    for c in [t.a, t.b, t.c] {
                        b.extend(Vec3A::new(c[0], c[1], c[2]));
                    }
                }
                b
            };
            pairs[p][k].min = aabb.min.to_array();
            pairs[p][k].max = aabb.max.to_array();
        }
    }
    let root = pairs.first()?;
    let mut bounds = node_box(&root[0]);
    if root[1] != GpuNode::EMPTY {
        bounds = bounds.union(&node_box(&root[1]));
    }
    Some(bounds)
}

/// An instance's GPU record and world bounds (`None`: never hit, because the transform is
/// not invertible or the mesh has nothing hittable). Mirrors `Placement::new` of the CPU
/// oracle, padding included, so the top levels cull identically.
pub fn place_instance(
    transform: Affine3A,
    mask: u32,
    blas: &BlasInfo,
) -> (GpuInstance, Option<Aabb>) {
    let det = transform.matrix3.determinant();
    let inverse: Mat3A = transform.matrix3.inverse();
    let invertible = transform.is_finite() && det != 0.0 && det.is_finite() && inverse.is_finite();
    let world = match (blas.bounds, blas.root_pair) {
        (Some(b), Some(_)) if invertible => {
            let mut w = Aabb::empty();
            for k in 0..8 {
                let corner = Vec3A::select(
                    glam::BVec3A::new(k & 1 != 0, k & 2 != 0, k & 4 != 0),
                    b.max,
                    b.min,
                );
                w.extend(transform.transform_point3a(corner));
            }
            let pad = w.min.abs().max(w.max.abs()).max_element() * 8e-6 + f32::MIN_POSITIVE;
            Some(Aabb::new(w.min - pad, w.max + pad))
        }
        _ => None,
    };
    let (inverse, t) = if world.is_some() {
        (inverse, transform.translation)
    } else {
        (Mat3A::ZERO, Vec3A::ZERO)
    };
    let record = GpuInstance {
        columns: [
            inverse.x_axis.extend(t.x).to_array(),
            inverse.y_axis.extend(t.y).to_array(),
            inverse.z_axis.extend(t.z).to_array(),
        ],
        blas_root: blas.root_pair.unwrap_or(0),
        mask,
        pad: [0; 2],
    };
    (record, world)
}

/// The instance level: its pairs (to be stored from pair index `base` on), its root pair and
/// its depth, or `None` when no instance can be hit.
pub struct Tlas {
    pub pairs: Vec<GpuPair>,
    pub root_pair: u32,
    pub depth: u32,
}

/// Builds the instance BVH over the hittable instances (`bounds[i]` of instance `i`), one
/// instance per leaf, with pair indices starting at `base`.
pub fn build_tlas(bounds: &[Option<Aabb>], base: u32) -> Option<Tlas> {
    let (ids, aabbs): (Vec<u32>, Vec<Aabb>) = bounds
        .iter()
        .enumerate()
        .filter_map(|(i, b)| b.map(|b| (i as u32, b)))
        .unzip();
    if aabbs.is_empty() {
        return None;
    }
    let params = BvhBuildParams {
        max_prims_per_leaf: 1,
        ..BvhBuildParams::fast_build()
    };
    let mut tree = Tree::build(&aabbs, params);
    tree.split_leaves(&aabbs);
    // Flatten into a local array, then shift the inner children's pair indices by `base`.
    let mut pairs = Vec::new();
    let (root, depth) = tree.flatten(&mut pairs, |first| ids[tree.order[first as usize] as usize]);
    for pair in &mut pairs {
        for n in pair.iter_mut() {
            if n.count == 0 && *n != GpuNode::EMPTY {
                n.meta += base;
            }
        }
    }
    Some(Tlas {
        pairs,
        root_pair: root + base,
        depth,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use caustics_core::scene::primitives::sphere;
    use glam::Vec3;

    /// Every triangle appears in exactly one leaf, leaves and inner children contain what
    /// they point at, and the depth bound holds.
    #[test]
    fn flattened_blas_covers_every_triangle_once() {
        let mesh = sphere(24);
        let mut pairs = vec![[GpuNode::EMPTY; 2]; 3];
        let mut tris = vec![GpuTriangle::zeroed(); 5];
        let info = append_blas(&mesh, false, &mut pairs, &mut tris);
        let root = info.root_pair.unwrap();
        assert_eq!(root, 3);
        let mut seen = vec![0u32; mesh.triangle_count()];
        let mut todo = vec![(root, 1u32)];
        let mut depth = 0;
        while let Some((p, d)) = todo.pop() {
            depth = depth.max(d);
            for n in &pairs[p as usize] {
                if *n == GpuNode::EMPTY {
                    continue;
                }
                let (lo, hi) = (Vec3::from(n.min), Vec3::from(n.max));
                if n.count == 0 {
                    for c in &pairs[n.meta as usize] {
                        assert!(
                            Vec3::from(c.min).cmpge(lo).all() && Vec3::from(c.max).cmple(hi).all()
                        );
                    }
                    todo.push((n.meta, d + 1));
                } else {
                    for t in n.meta..n.meta + n.count {
                        let tri = &tris[t as usize];
                        for c in [tri.a, tri.b, tri.c] {
                            let c = Vec3::new(c[0], c[1], c[2]);
                            assert!(c.cmpge(lo).all() && c.cmple(hi).all());
                        }
                        seen[tri.a[3].to_bits() as usize] += 1;
                    }
                }
            }
        }
        assert!(seen.iter().all(|&s| s == 1), "{seen:?}");
        assert_eq!(depth, info.depth);
        assert_eq!(tris.len(), 5 + mesh.triangle_count());
    }

    #[test]
    fn tlas_has_one_instance_per_leaf_and_skips_unhittable() {
        let boxes: Vec<Option<Aabb>> = (0..37)
            .map(|i| {
                (i % 5 != 3).then(|| {
                    let c = Vec3::new((i % 4) as f32, 0.0, (i / 8) as f32);
                    // Several identical boxes force leaves that obvhs may merge.
                    Aabb::new((c - 0.5).into(), (c + 0.5).into())
                })
            })
            .collect();
        let tlas = build_tlas(&boxes, 100).unwrap();
        assert_eq!(tlas.root_pair, 100);
        let mut seen = vec![0; boxes.len()];
        for pair in &tlas.pairs {
            for n in pair {
                if n.count != 0 {
                    assert_eq!(n.count, 1);
                    seen[n.meta as usize] += 1;
                } else if *n != GpuNode::EMPTY {
                    assert!((100..100 + tlas.pairs.len() as u32).contains(&n.meta));
                }
            }
        }
        for (i, s) in seen.iter().enumerate() {
            assert_eq!(*s, usize::from(boxes[i].is_some()), "instance {i}");
        }
        assert!(build_tlas(&[None, None], 0).is_none());
        let single = build_tlas(&[None, boxes[0]], 7).unwrap();
        assert_eq!(single.pairs.len(), 1);
        assert_eq!((single.pairs[0][0].meta, single.pairs[0][0].count), (1, 1));
        assert_eq!(single.pairs[0][1], GpuNode::EMPTY);
    }
}
