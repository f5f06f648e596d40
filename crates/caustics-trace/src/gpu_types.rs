//! The ray and hit records every GPU trace backend reads and writes, laid out for std430
//! storage buffers, and the CPU oracle's answer in the same form so backends can be compared
//! record by record.
//!
//! Declared with `caustics_core::gpu_layout`, whose checks keep them std430; [`GLSL`] is
//! their GLSL, `shaders/common/generated/trace_records.glsl` (included by
//! `shaders/common/trace_records.glsl`).

use caustics_core::gpu_layout::{ConstGroup, GlslConst, GpuStruct, Header, Item};
use rayon::prelude::*;

use crate::cpu::{CpuScene, Ray};

caustics_core::gpu_consts! {
    /// `GpuRay::flags` bits.
    pub const RAY_FLAGS = [
        /// `GpuRay::flags`: stop at the first hit found (occlusion), reporting only hit or
        /// miss.
        pub const RAY_FLAG_ANY_HIT: u32 = 1;
    ];
}

/// `GpuHit::instance` of a ray that hit nothing.
pub const MISS: u32 = u32::MAX;

/// [`MISS`] as the shaders name it.
const MISS_GLSL: ConstGroup = ConstGroup {
    source: file!(),
    doc: &["GpuHit::instance and ::primitive of a ray that hit nothing (gpu_types::MISS)."],
    consts: &[GlslConst::uint("TRACE_MISS", MISS)],
};

caustics_core::gpu_struct! {
    /// One ray: 48 bytes, std430. Every backend ignores `pad0` and `pad1`, so the caller may
    /// keep per-ray data there (the workloads keep a status and a Fresnel term).
    #[derive(Debug, Default, PartialEq)]
    pub struct GpuRay {
        pub origin: [f32; 3],
        pub t_min: f32,
        pub direction: [f32; 3],
        pub t_max: f32,
        pub mask: u32,
        pub flags: u32,
        pub pad0: u32,
        pub pad1: u32,
    }
}

caustics_core::gpu_struct! {
    /// One result: 32 bytes, std430. A miss has `instance == MISS`; an any-hit ray that hit
    /// reports `instance` and `t` of some hit, not necessarily the closest.
    #[derive(Debug, Default, PartialEq)]
    pub struct GpuHit {
        pub t: f32,
        pub instance: u32,
        pub primitive: u32,
        pub pad: u32,
        pub barycentrics: [f32; 2],
        pub pad2: [f32; 2],
    }
}

/// The GLSL of the records and their constants,
/// `shaders/common/generated/trace_records.glsl`.
pub const GLSL: Header = Header {
    name: "trace_records",
    doc: "The ray and hit records every GPU trace backend reads and writes (std430).",
    items: &[
        Item::Consts(&RAY_FLAGS),
        Item::Consts(&MISS_GLSL),
        Item::Struct(&GpuRay::LAYOUT),
        Item::Struct(&GpuHit::LAYOUT),
    ],
};

impl GpuRay {
    pub fn closest(ray: &Ray) -> Self {
        Self {
            origin: ray.origin.to_array(),
            t_min: ray.t_min,
            direction: ray.direction.to_array(),
            t_max: ray.t_max,
            mask: ray.mask,
            flags: 0,
            pad0: 0,
            pad1: 0,
        }
    }

    pub fn any(ray: &Ray) -> Self {
        Self {
            flags: RAY_FLAG_ANY_HIT,
            ..Self::closest(ray)
        }
    }

    pub fn ray(&self) -> Ray {
        Ray {
            origin: self.origin.into(),
            direction: self.direction.into(),
            t_min: self.t_min,
            t_max: self.t_max,
            mask: self.mask,
        }
    }
}

impl GpuHit {
    pub const MISS: GpuHit = GpuHit {
        t: f32::INFINITY,
        instance: MISS,
        primitive: MISS,
        pad: 0,
        barycentrics: [0.0; 2],
        pad2: [0.0; 2],
    };

    pub fn is_miss(&self) -> bool {
        self.instance == MISS
    }
}

/// The CPU oracle's answers to `rays`, in GPU form (any-hit rays report hit or miss with
/// `t` of the closest hit).
pub fn trace_cpu(scene: &CpuScene, rays: &[GpuRay]) -> Vec<GpuHit> {
    rays.par_iter()
        .map(|r| {
            let ray = r.ray();
            if r.flags & RAY_FLAG_ANY_HIT != 0 && !scene.any_hit(&ray) {
                return GpuHit::MISS;
            }
            match scene.closest_hit(&ray) {
                None => GpuHit::MISS,
                Some(h) => GpuHit {
                    t: h.t,
                    instance: h.instance,
                    primitive: h.primitive,
                    pad: 0,
                    barycentrics: h.barycentrics.to_array(),
                    pad2: [0.0; 2],
                },
            }
        })
        .collect()
}

/// How two backends' answers to the same rays compare.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Agreement {
    pub rays: usize,
    /// Both hit the same instance and primitive (or both missed).
    pub same_ids: usize,
    /// One hit and the other missed.
    pub hit_miss_mismatches: usize,
    /// Largest relative difference of `t` where both hit the same primitive.
    pub max_t_relative_error: f32,
}

impl Agreement {
    pub fn fraction_same_ids(&self) -> f64 {
        self.same_ids as f64 / self.rays.max(1) as f64
    }
}

/// Compares `got` with the oracle's `want`, record by record. For any-hit rays only hit
/// versus miss is compared.
pub fn compare(rays: &[GpuRay], got: &[GpuHit], want: &[GpuHit]) -> Agreement {
    let mut a = Agreement {
        rays: rays.len(),
        ..Agreement::default()
    };
    for ((ray, g), w) in rays.iter().zip(got).zip(want) {
        if g.is_miss() != w.is_miss() {
            a.hit_miss_mismatches += 1;
            continue;
        }
        if ray.flags & RAY_FLAG_ANY_HIT != 0 || g.is_miss() {
            a.same_ids += 1;
            continue;
        }
        if g.instance == w.instance && g.primitive == w.primitive {
            a.same_ids += 1;
            let rel = (g.t - w.t).abs() / w.t.abs().max(1e-6);
            a.max_t_relative_error = a.max_t_relative_error.max(rel);
        }
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use caustics_core::mesh::Mesh;
    use glam::{Affine3A, Vec3};
    use std::sync::Arc;

    #[test]
    fn oracle_in_gpu_form() {
        let quad = Mesh::new(
            "quad",
            vec![
                Vec3::new(-1.0, 0.0, -1.0),
                Vec3::new(1.0, 0.0, -1.0),
                Vec3::new(1.0, 0.0, 1.0),
                Vec3::new(-1.0, 0.0, 1.0),
            ],
            None,
            Some(vec![0, 2, 1, 0, 3, 2]),
        )
        .unwrap();
        let scene = CpuScene::new(vec![crate::InstanceDesc {
            mesh: Arc::new(quad),
            transform: Affine3A::from_translation(Vec3::new(0.0, -1.0, 0.0)),
            mask: 1,
        }]);
        let down = Ray::new(Vec3::new(0.2, 1.0, 0.1), Vec3::NEG_Y);
        let up = Ray::new(Vec3::new(0.2, 1.0, 0.1), Vec3::Y);
        let rays = [
            GpuRay::closest(&down),
            GpuRay::closest(&up),
            GpuRay::any(&down),
        ];
        let hits = trace_cpu(&scene, &rays);
        assert_eq!(hits[0].instance, 0);
        assert!((hits[0].t - 2.0).abs() < 1e-6);
        assert!(hits[1].is_miss());
        assert!(!hits[2].is_miss());
        let agreement = compare(&rays, &hits, &hits);
        assert_eq!(agreement.same_ids, 3);
        let mut wrong = hits.clone();
        wrong[0].primitive ^= 1;
        wrong[1] = hits[0];
        let a = compare(&rays, &wrong, &hits);
        assert_eq!((a.same_ids, a.hit_miss_mismatches), (1, 1));
    }
}
