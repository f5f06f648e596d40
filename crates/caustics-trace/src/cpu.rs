//! The CPU trace backend: a two-level obvhs BVH with closest-hit and any-hit queries.
//!
//! Inputs: a list of [`InstanceDesc`] (a shared [`Mesh`], an object-to-world affine transform
//! and a visibility mask). Output: a [`CpuScene`] answering [`CpuScene::closest_hit`] and
//! [`CpuScene::any_hit`] for [`Ray`]s, with instance and primitive ids, barycentrics and
//! world-space normals in every [`Hit`].
//!
//! Structure: one bottom-level BVH per distinct mesh (instances that share an `Arc<Mesh>`
//! share it), built in parallel, with its triangles copied in BVH order; one top-level BVH
//! over the instances' world-space bounds, which [`CpuScene::update_transforms`] rebuilds
//! alone when objects move. A ray enters an instance by the inverse affine transform without
//! renormalising its direction, so `t` means the same thing in object and world space.
//!
//! Deforming meshes (water, cloth: same topology, vertices moving every frame): meshes listed
//! in [`SceneOptions::deformable_meshes`] take new positions through
//! [`CpuScene::update_mesh_positions`], which refits that mesh's BVH in place (same tree,
//! boxes recomputed bottom-up) and rebuilds the top level. A refit costs a fraction of a
//! rebuild (BENCHMARKS.md, "Deforming meshes") and keeps the triangle order, so every backend
//! that refits the same tree breaks exact ties as this one does; its price is that the tree
//! was chosen for the first shape, so a mesh that changes shape completely traces more slowly
//! than a fresh build would (build a new scene then). A deformable mesh's BVH also keeps its
//! zero-area triangles, which never hit but may grow an area in a later frame.
//!
//! Conventions, which the GPU backends must match:
//! * A hit counts when `t_min < t < t_max`: both ends are exclusive, so a ray leaving a
//!   surface at `t_min = 0` does not hit that surface at `t = 0`, and a shadow ray with
//!   `t_max` = distance to a light does not hit a surface exactly at the light.
//! * Triangles are double-sided. The geometric normal is that of the counter-clockwise
//!   winding, `(b - a) x (c - a)` carried by the inverse transpose, and it is *not* flipped
//!   toward the ray: `dot(ray.direction, geometric_normal) > 0` tells the caller the ray hit
//!   the back side (for example it is leaving water). Under a mirroring transform (negative
//!   determinant) the inverse transpose keeps the object-space side, so outward stays outward.
//! * The intersection test is watertight (see `watertight.rs`): rays through shared edges or
//!   vertices of a closed mesh never slip through. Zero-area triangles never hit.
//! * Rays with a non-finite origin, a zero or non-finite direction, a NaN bound or an empty
//!   interval miss. Instances whose transform is not invertible, or whose mesh has only
//!   zero-area triangles, are never hit.

mod bvh;
mod watertight;

#[cfg(test)]
mod tests;

use std::collections::HashMap;
use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::scene::Scene;
use glam::{Affine3A, DVec3, Mat3A, Vec2, Vec3, Vec3A};
use obvhs::{BvhBuildParams, aabb::Aabb};
use rayon::prelude::*;

use bvh::{Bvh, Flow};
use watertight::{RaySpace, TriCorners, corners};

/// One instance of a mesh in the scene.
#[derive(Clone, Debug)]
pub struct InstanceDesc {
    pub mesh: Arc<Mesh>,
    pub transform: Affine3A,
    /// Visibility mask: a ray sees this instance only when `ray.mask & mask != 0`
    /// (as Vulkan's cull mask).
    pub mask: u32,
}

/// The scene's objects at frame time `time` as instances: one per object part, in the order
/// of `scene.objects` and their parts, each with the object's (animated) transform times the
/// part's own and visibility mask `mask`. The water surface is not among them.
pub fn object_instances(scene: &Scene, time: f32, mask: u32) -> Vec<InstanceDesc> {
    scene
        .objects
        .iter()
        .flat_map(|object| {
            let world = object.world_transform(time);
            object.parts.iter().map(move |part| InstanceDesc {
                mesh: part.mesh.clone(),
                transform: world * part.local,
                mask,
            })
        })
        .collect()
}

/// A ray with its valid interval and cull mask.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: Vec3,
    /// Need not be normalised; `t` is measured in units of its length.
    pub direction: Vec3,
    /// Hits need `t > t_min` (exclusive).
    pub t_min: f32,
    /// Hits need `t < t_max` (exclusive); `f32::INFINITY` for an unbounded ray.
    pub t_max: f32,
    pub mask: u32,
}

impl Ray {
    /// An unbounded ray, `t` in `(0, inf)`, that sees every instance.
    pub fn new(origin: Vec3, direction: Vec3) -> Self {
        Self {
            origin,
            direction,
            t_min: 0.0,
            t_max: f32::INFINITY,
            mask: u32::MAX,
        }
    }

    /// Whether the query is meaningful; invalid rays miss everything.
    fn is_valid(&self) -> bool {
        self.origin.is_finite()
            && self.direction.is_finite()
            && self.direction != Vec3::ZERO
            && !self.t_min.is_nan()
            && !self.t_max.is_nan()
            && self.t_min < self.t_max
    }
}

/// The closest hit of a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    /// Index into the `InstanceDesc` slice the scene was built from.
    pub instance: u32,
    /// Triangle index within the instance's mesh.
    pub primitive: u32,
    /// Barycentrics (u, v): weights of the triangle's second and third corners.
    pub barycentrics: Vec2,
    /// `ray.origin + t * ray.direction`, in world space.
    pub position: Vec3,
    /// World-space geometric normal, unit, on the side the triangle winds counter-clockwise.
    /// Not flipped toward the ray.
    pub geometric_normal: Vec3,
    /// World-space interpolated vertex normal, unit. Not flipped toward the ray.
    pub shading_normal: Vec3,
}

/// How a scene is built, the same for every backend (CPU, compute BVH, GPU acceleration
/// structures), so that one description of a scene behaves alike on all of them.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SceneOptions {
    /// Distinct meshes whose vertices may move later (`update_mesh_positions`), by mesh
    /// index: the position of the mesh's first use among the instances, counting meshes
    /// shared by several instances (the same `Arc`) once, as [`mesh_indices`] returns it.
    /// Hardware acceleration structures of these meshes are built updatable, which costs
    /// some memory and trace speed on some drivers, so static meshes should not be listed.
    pub deformable_meshes: Vec<u32>,
}

impl SceneOptions {
    /// Options with the given meshes deformable.
    pub fn deformable(meshes: impl IntoIterator<Item = u32>) -> Self {
        Self {
            deformable_meshes: meshes.into_iter().collect(),
        }
    }
}

/// The distinct-mesh index of each instance: meshes are numbered by first use, and
/// instances sharing an `Arc<Mesh>` share an index. Every backend numbers meshes this way.
pub fn mesh_indices(instances: &[InstanceDesc]) -> Vec<u32> {
    distinct_meshes(instances).0
}

/// The distinct meshes (by `Arc` identity, in order of first use) and which one each
/// instance uses.
pub(crate) fn distinct_meshes(instances: &[InstanceDesc]) -> (Vec<u32>, Vec<&Arc<Mesh>>) {
    let mut unique: HashMap<*const Mesh, u32> = HashMap::new();
    let mut meshes: Vec<&Arc<Mesh>> = Vec::new();
    let instance_mesh = instances
        .iter()
        .map(|inst| {
            *unique.entry(Arc::as_ptr(&inst.mesh)).or_insert_with(|| {
                meshes.push(&inst.mesh);
                meshes.len() as u32 - 1
            })
        })
        .collect();
    (instance_mesh, meshes)
}

/// Which of `mesh_count` meshes the options make deformable, or the error for an index out
/// of range.
pub(crate) fn deformable_flags(
    options: &SceneOptions,
    mesh_count: usize,
) -> Result<Vec<bool>, TraceError> {
    let mut flags = vec![false; mesh_count];
    for &m in &options.deformable_meshes {
        match flags.get_mut(m as usize) {
            Some(f) => *f = true,
            None => {
                return Err(TraceError::DeformableIndex {
                    index: m as usize,
                    count: mesh_count,
                });
            }
        }
    }
    Ok(flags)
}

/// What an update of one distinct mesh is checked against.
#[derive(Clone, Copy, Debug)]
pub(crate) struct MeshSlot<'a> {
    pub name: &'a str,
    pub vertices: usize,
    pub deformable: bool,
}

/// Checks that `index` names a deformable mesh among `slots`.
pub(crate) fn check_deformable(index: usize, slots: &[MeshSlot<'_>]) -> Result<(), TraceError> {
    let Some(slot) = slots.get(index) else {
        return Err(TraceError::MeshIndex {
            index,
            count: slots.len(),
        });
    };
    if !slot.deformable {
        return Err(TraceError::NotDeformable {
            index,
            name: slot.name.to_string(),
        });
    }
    Ok(())
}

/// Checks an `update_mesh_positions` call: the index names a deformable mesh (see
/// [`check_deformable`]) and `positions` are finite, one per vertex.
pub(crate) fn check_positions(
    index: usize,
    slots: &[MeshSlot<'_>],
    positions: &[Vec3],
) -> Result<(), TraceError> {
    check_deformable(index, slots)?;
    let slot = &slots[index];
    if positions.len() != slot.vertices {
        return Err(TraceError::VertexCount {
            index,
            name: slot.name.to_string(),
            expected: slot.vertices,
            got: positions.len(),
        });
    }
    if let Some(vertex) = positions.iter().position(|p| !p.is_finite()) {
        return Err(TraceError::NonFinitePosition {
            index,
            name: slot.name.to_string(),
            vertex,
        });
    }
    Ok(())
}

/// Why a scene update was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TraceError {
    #[error(
        "update_transforms got {got} transforms for a scene of {expected} instances; pass \
         exactly one per instance, in the order the instances were given to CpuScene::new"
    )]
    TransformCount { expected: usize, got: usize },
    #[error(
        "SceneOptions::deformable_meshes names mesh {index}, but the scene has {count} \
         distinct meshes (numbered by first use, see caustics_trace::mesh_indices)"
    )]
    DeformableIndex { index: usize, count: usize },
    #[error(
        "update_mesh_positions got mesh index {index}, but the scene has {count} distinct \
         meshes (numbered by first use, see caustics_trace::mesh_indices)"
    )]
    MeshIndex { index: usize, count: usize },
    #[error(
        "mesh {index} `{name}` was not built deformable; list it in \
         SceneOptions::deformable_meshes when building the scene to update its positions"
    )]
    NotDeformable { index: usize, name: String },
    #[error(
        "update_mesh_positions got {got} positions for mesh {index} `{name}` of {expected} \
         vertices; a deforming mesh keeps its topology, so pass exactly one position per vertex"
    )]
    VertexCount {
        index: usize,
        name: String,
        expected: usize,
        got: usize,
    },
    #[error(
        "update_mesh_positions got a non-finite position for vertex {vertex} of mesh {index} \
         `{name}`; every position must be finite"
    )]
    NonFinitePosition {
        index: usize,
        name: String,
        vertex: usize,
    },
}

/// A bottom-level acceleration structure: one mesh's triangles in BVH order.
struct Blas {
    bvh: Bvh,
    tris: Vec<TriCorners>,
    /// The mesh triangle index of each entry of `tris`.
    prims: Vec<u32>,
}

/// Per-instance data the queries need, derived from the transform.
#[derive(Clone, Copy, Debug)]
struct Placement {
    /// The inverse of the linear part. The ray enters object space as
    /// `inverse_linear * (origin - translation)` rather than through a full inverse affine:
    /// the subtraction is exact for rays near the instance, so instances far from the world
    /// origin (1e4) keep their object-space precision.
    inverse_linear: Mat3A,
    translation: Vec3A,
    /// The inverse transpose of the linear part: carries normals to world space.
    normal_to_world: Mat3A,
    /// `None` when the transform is not invertible or the mesh has no hittable triangle.
    world_bounds: Option<Aabb>,
}

/// The CPU scene: a two-level BVH over instanced triangle meshes. Queries take `&self` and
/// are thread-safe; build once, then trace from as many threads as you like.
pub struct CpuScene {
    instances: Vec<InstanceDesc>,
    /// Which BLAS each instance uses.
    instance_blas: Vec<u32>,
    /// The current mesh of each BLAS (replaced by `update_mesh_positions`).
    meshes: Vec<Arc<Mesh>>,
    /// Whether each BLAS may be refitted.
    deformable: Vec<bool>,
    placements: Vec<Placement>,
    blases: Vec<Blas>,
    tlas: Bvh,
    /// The instance index of each TLAS primitive, in TLAS order.
    tlas_instances: Vec<u32>,
}

impl CpuScene {
    /// Builds the scene; meshes shared by several instances (same `Arc`) are built once.
    /// No mesh is deformable; see [`CpuScene::with_options`].
    pub fn new(instances: Vec<InstanceDesc>) -> CpuScene {
        Self::build(instances, Vec::new())
    }

    /// Builds the scene with options (deformable meshes). Errors: a deformable mesh index
    /// out of range.
    pub fn with_options(
        instances: Vec<InstanceDesc>,
        options: &SceneOptions,
    ) -> Result<CpuScene, TraceError> {
        let count = distinct_meshes(&instances).1.len();
        let deformable = deformable_flags(options, count)?;
        Ok(Self::build(instances, deformable))
    }

    fn build(instances: Vec<InstanceDesc>, deformable: Vec<bool>) -> CpuScene {
        let (instance_blas, meshes) = distinct_meshes(&instances);
        let meshes: Vec<Arc<Mesh>> = meshes.into_iter().cloned().collect();
        let deformable = if deformable.is_empty() {
            vec![false; meshes.len()]
        } else {
            deformable
        };
        let blases = meshes
            .par_iter()
            .zip(&deformable)
            .map(|(m, &d)| Blas::build(m, d))
            .collect();
        let mut scene = CpuScene {
            instances,
            instance_blas,
            meshes,
            deformable,
            placements: Vec::new(),
            blases,
            tlas: Bvh::default(),
            tlas_instances: Vec::new(),
        };
        scene.rebuild_top_level();
        scene
    }

    /// Moves the instances (one transform per instance, in order) and rebuilds only the top
    /// level; the meshes' BVHs are reused.
    pub fn update_transforms(&mut self, transforms: &[Affine3A]) -> Result<(), TraceError> {
        if transforms.len() != self.instances.len() {
            return Err(TraceError::TransformCount {
                expected: self.instances.len(),
                got: transforms.len(),
            });
        }
        for (inst, &t) in self.instances.iter_mut().zip(transforms) {
            inst.transform = t;
        }
        self.rebuild_top_level();
        Ok(())
    }

    /// Gives distinct mesh `mesh_index` (see [`mesh_indices`]) new vertex positions, one per
    /// vertex in its object space, and refits its BVH; the top level is rebuilt because the
    /// instances' bounds change. The mesh's topology stays; its shading normals are
    /// recomputed from the new positions (area-weighted, as `Mesh::new` does without
    /// normals). The instances then hold the new mesh.
    ///
    /// Errors (nothing changes): the index is out of range, the mesh was not listed in
    /// [`SceneOptions::deformable_meshes`], the vertex count differs, a position is not
    /// finite.
    pub fn update_mesh_positions(
        &mut self,
        mesh_index: usize,
        positions: &[Vec3],
    ) -> Result<(), TraceError> {
        let slots: Vec<MeshSlot<'_>> = self
            .meshes
            .iter()
            .zip(&self.deformable)
            .map(|(m, &deformable)| MeshSlot {
                name: &m.name,
                vertices: m.positions.len(),
                deformable,
            })
            .collect();
        check_positions(mesh_index, &slots, positions)?;
        let old = &self.meshes[mesh_index];
        let mesh = Arc::new(Mesh {
            name: old.name.clone(),
            positions: positions.to_vec(),
            normals: caustics_core::mesh::vertex_normals(positions, &old.indices),
            indices: old.indices.clone(),
        });
        self.blases[mesh_index].refit(&mesh);
        for (inst, &b) in self.instances.iter_mut().zip(&self.instance_blas) {
            if b as usize == mesh_index {
                inst.mesh = mesh.clone();
            }
        }
        self.meshes[mesh_index] = mesh;
        self.rebuild_top_level();
        Ok(())
    }

    pub fn instance_count(&self) -> usize {
        self.instances.len()
    }

    /// Number of distinct meshes (one BVH each).
    pub fn mesh_count(&self) -> usize {
        self.meshes.len()
    }

    /// Which distinct mesh each instance uses (see [`mesh_indices`]).
    pub fn instance_meshes(&self) -> &[u32] {
        &self.instance_blas
    }

    /// The instances, with their current transforms.
    pub fn instances(&self) -> &[InstanceDesc] {
        &self.instances
    }

    /// World-space bounds (min, max) of everything hittable, `None` for an empty scene.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        self.tlas.bounds().map(|(lo, hi)| (lo.into(), hi.into()))
    }

    fn rebuild_top_level(&mut self) {
        self.placements = self
            .instances
            .iter()
            .zip(&self.instance_blas)
            .map(|(inst, &b)| Placement::new(inst.transform, &self.blases[b as usize]))
            .collect();
        let (ids, aabbs): (Vec<u32>, Vec<Aabb>) = self
            .placements
            .iter()
            .enumerate()
            .filter_map(|(i, p)| p.world_bounds.map(|b| (i as u32, b)))
            .unzip();
        self.tlas = Bvh::build(&aabbs, BvhBuildParams::fast_build());
        self.tlas_instances = self.tlas.order.iter().map(|&k| ids[k as usize]).collect();
    }

    /// The closest hit with `ray.t_min < t < ray.t_max` among instances the mask lets
    /// through, or `None`.
    pub fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        if !ray.is_valid() {
            return None;
        }
        let world = RaySpace::new(ray.origin.into(), ray.direction.into(), ray.t_min);
        let mut t_max = ray.t_max;
        // (instance, BVH slot, u, v) of the closest hit so far; `t_max` holds its t.
        let mut best: Option<(u32, u32, f32, f32)> = None;
        self.tlas
            .traverse(&world, &mut t_max, |first, count, t_max| {
                let range = first as usize..(first + count) as usize;
                for &inst in &self.tlas_instances[range] {
                    let Some((local, blas)) = self.enter(ray, inst) else {
                        continue;
                    };
                    blas.bvh.traverse(&local, t_max, |first, count, t_max| {
                        for slot in first..first + count {
                            if let Some((t, u, v)) =
                                local.intersect(&blas.tris[slot as usize], *t_max)
                            {
                                *t_max = t;
                                best = Some((inst, slot, u, v));
                            }
                        }
                        Flow::Continue
                    });
                }
                Flow::Continue
            });
        best.map(|(inst, slot, u, v)| self.make_hit(ray, t_max, inst, slot, u, v))
    }

    /// Whether anything the mask lets through lies at `ray.t_min < t < ray.t_max`. Stops at
    /// the first hit found, so it is cheaper than [`CpuScene::closest_hit`].
    pub fn any_hit(&self, ray: &Ray) -> bool {
        if !ray.is_valid() {
            return false;
        }
        let world = RaySpace::new(ray.origin.into(), ray.direction.into(), ray.t_min);
        let mut t_max = ray.t_max;
        let mut found = false;
        self.tlas
            .traverse(&world, &mut t_max, |first, count, t_max| {
                let range = first as usize..(first + count) as usize;
                for &inst in &self.tlas_instances[range] {
                    let Some((local, blas)) = self.enter(ray, inst) else {
                        continue;
                    };
                    blas.bvh.traverse(&local, t_max, |first, count, t_max| {
                        let tris = &blas.tris[first as usize..(first + count) as usize];
                        found = tris
                            .iter()
                            .any(|tri| local.intersect(tri, *t_max).is_some());
                        if found { Flow::Stop } else { Flow::Continue }
                    });
                    if found {
                        return Flow::Stop;
                    }
                }
                Flow::Continue
            });
        found
    }

    /// [`CpuScene::closest_hit`] for many rays, in parallel over the rayon pool.
    pub fn closest_hits(&self, rays: &[Ray]) -> Vec<Option<Hit>> {
        rays.par_iter()
            .with_min_len(256)
            .map(|r| self.closest_hit(r))
            .collect()
    }

    /// [`CpuScene::any_hit`] for many rays, in parallel over the rayon pool.
    pub fn any_hits(&self, rays: &[Ray]) -> Vec<bool> {
        rays.par_iter()
            .with_min_len(256)
            .map(|r| self.any_hit(r))
            .collect()
    }

    /// The ray in instance `inst`'s object space, if the mask lets it in.
    #[inline(always)]
    fn enter(&self, ray: &Ray, inst: u32) -> Option<(RaySpace, &Blas)> {
        if self.instances[inst as usize].mask & ray.mask == 0 {
            return None;
        }
        let p = &self.placements[inst as usize];
        let origin = p.inverse_linear * (Vec3A::from(ray.origin) - p.translation);
        let direction = p.inverse_linear * Vec3A::from(ray.direction);
        // An extreme transform can underflow or overflow the direction; such a ray cannot
        // be traced meaningfully in this instance.
        if direction == Vec3A::ZERO || !direction.is_finite() || !origin.is_finite() {
            return None;
        }
        let blas = &self.blases[self.instance_blas[inst as usize] as usize];
        Some((RaySpace::new(origin, direction, ray.t_min), blas))
    }

    fn make_hit(&self, ray: &Ray, t: f32, inst: u32, slot: u32, u: f32, v: f32) -> Hit {
        let p = &self.placements[inst as usize];
        let blas = &self.blases[self.instance_blas[inst as usize] as usize];
        let primitive = blas.prims[slot as usize];
        let [a, b, c] =
            blas.tris[slot as usize].map(|k| DVec3::new(k[0].into(), k[1].into(), k[2].into()));
        // f64 so that tiny (but non-zero, hence hittable) triangles still get a direction.
        let n_object = (b - a).cross(c - a).normalize_or_zero().as_vec3();
        let geometric_normal = (p.normal_to_world * Vec3A::from(n_object)).normalize_or(Vec3A::Y);
        let mesh = &self.instances[inst as usize].mesh;
        let shading = mesh.shading_normal(primitive as usize, u, v);
        let shading_normal =
            (p.normal_to_world * Vec3A::from(shading)).normalize_or(geometric_normal);
        Hit {
            t,
            instance: inst,
            primitive,
            barycentrics: Vec2::new(u, v),
            position: ray.origin + t * ray.direction,
            geometric_normal: geometric_normal.into(),
            shading_normal: shading_normal.into(),
        }
    }
}

impl Blas {
    /// `deformable`: keep zero-area triangles too, since a later refit may give them an area.
    fn build(mesh: &Mesh, deformable: bool) -> Blas {
        // Zero-area triangles can never be hit, so they stay out of a static mesh's BVH; the
        // test in f64 is exact for f32 inputs of similar magnitude, so no real sliver is
        // dropped.
        let candidates: Vec<(u32, Aabb)> = (0..mesh.triangle_count())
            .into_par_iter()
            .with_min_len(4096)
            .filter_map(|t| {
                let [a, b, c] = mesh.triangle(t);
                let area = (b.as_dvec3() - a.as_dvec3()).cross(c.as_dvec3() - a.as_dvec3());
                (deformable || area != DVec3::ZERO).then(|| {
                    let lo = a.min(b).min(c);
                    let hi = a.max(b).max(c);
                    (t as u32, Aabb::new(lo.into(), hi.into()))
                })
            })
            .collect();
        let aabbs: Vec<Aabb> = candidates.iter().map(|&(_, b)| b).collect();
        let bvh = Bvh::build(&aabbs, BvhBuildParams::medium_build());
        let prims: Vec<u32> = bvh
            .order
            .iter()
            .map(|&k| candidates[k as usize].0)
            .collect();
        let tris = prims
            .iter()
            .map(|&t| {
                let [a, b, c] = mesh.triangle(t as usize);
                corners(a, b, c)
            })
            .collect();
        Blas { bvh, tris, prims }
    }

    /// Takes the triangles' corners from `mesh` (same topology) and refits the boxes.
    fn refit(&mut self, mesh: &Mesh) {
        self.tris
            .par_iter_mut()
            .zip(&self.prims)
            .with_min_len(4096)
            .for_each(|(tri, &t)| {
                let [a, b, c] = mesh.triangle(t as usize);
                *tri = corners(a, b, c);
            });
        let tris = &self.tris;
        self.bvh.refit(|first, count| {
            let mut lo = Vec3A::splat(f32::INFINITY);
            let mut hi = Vec3A::splat(f32::NEG_INFINITY);
            for tri in &tris[first as usize..(first + count) as usize] {
                for c in tri {
                    let p = Vec3A::new(c[0], c[1], c[2]);
                    lo = lo.min(p);
                    hi = hi.max(p);
                }
            }
            (lo, hi)
        });
    }
}

impl Placement {
    fn new(transform: Affine3A, blas: &Blas) -> Placement {
        let det = transform.matrix3.determinant();
        let inverse_linear = transform.matrix3.inverse();
        let invertible =
            transform.is_finite() && det != 0.0 && det.is_finite() && inverse_linear.is_finite();
        let world_bounds = blas.bvh.bounds().filter(|_| invertible).map(|(lo, hi)| {
            let mut b = Aabb::empty();
            for k in 0..8 {
                let corner = Vec3A::select(
                    glam::BVec3A::new(k & 1 != 0, k & 2 != 0, k & 4 != 0),
                    hi,
                    lo,
                );
                b.extend(transform.transform_point3a(corner));
            }
            // The ray is carried to object space with rounding error; padding the world box
            // by a few ulps of its coordinates keeps the top level from culling a ray the
            // bottom level would hit.
            let pad = b.min.abs().max(b.max.abs()).max_element() * 8e-6 + f32::MIN_POSITIVE;
            Aabb::new(b.min - pad, b.max + pad)
        });
        Placement {
            inverse_linear,
            translation: transform.translation,
            normal_to_world: inverse_linear.transpose(),
            world_bounds,
        }
    }
}
