//! `#[repr(C)]` structs shared with the shaders of the trace workloads (steps 1 and 3 of the
//! method) and the passes that read their outputs: the water vertex, the light, the refracted
//! water-mesh vertex and the caustics-map hit, with the status codes they carry.
//!
//! Inputs and outputs are plain data; nothing here knows of Vulkan. Every struct is declared
//! with [`gpu_struct!`](crate::gpu_struct), which checks it against std430 at compile time,
//! and [`GLSL`] is their GLSL: `cargo xtask codegen` writes it to
//! `shaders/common/generated/shader_types.glsl`, which the shaders include.

use glam::Vec3;

use crate::gpu_layout::{ConstGroup, GlslConst, GpuStruct, Header, Item};
use crate::scene::Light;

crate::gpu_consts! {
    /// `LightDesc::kind`.
    pub const LIGHT_KINDS = [
        /// [`LightDesc::kind`] of the sun: parallel light along `direction`.
        pub const LIGHT_DIRECTIONAL: u32 = 0;
        /// [`LightDesc::kind`] of a spot: light from `position` outward.
        pub const LIGHT_SPOT: u32 = 1;
    ];
}

crate::gpu_consts! {
    /// Ids of records without a hit.
    pub const RECORD_IDS = [
        /// `instance` and `primitive` of a record that hit nothing.
        pub const NO_HIT: u32 = u32::MAX;
    ];
}

/// Why a record holds what it holds: the `status` of [`RefractedVertex`] and
/// [`CausticsMapHit`]. Only [`Status::Hit`] records carry a hit; every other status has
/// `instance == primitive == NO_HIT`.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Status {
    /// The ray hit the scene: position, distance, ids (and normal) are valid.
    Hit = 0,
    /// The ray was traced and hit nothing.
    Miss = 1,
    /// Total internal reflection at the water: no refracted ray exists.
    TotalInternalReflection = 2,
    /// The light meets the surface from below (or grazing, or has no direction there, as at
    /// a spot's own position): no light enters the water here.
    FromBelow = 3,
    /// No water here: an invalid caustics-map texel (w = 0) or a non-finite vertex.
    NoWater = 4,
    /// Shadow culling found geometry between the water point and the light.
    Shadowed = 5,
    /// A one-bounce record whose refracted ray hit nothing, so there was nothing to bounce.
    NoBounce = 6,
}

impl Status {
    pub const ALL: [Status; 7] = [
        Status::Hit,
        Status::Miss,
        Status::TotalInternalReflection,
        Status::FromBelow,
        Status::NoWater,
        Status::Shadowed,
        Status::NoBounce,
    ];

    /// The status of a record's raw `status` field; `None` for a value no shader writes.
    pub fn from_raw(raw: u32) -> Option<Status> {
        Status::ALL.into_iter().find(|s| *s as u32 == raw)
    }

    /// The statuses' GLSL names and values.
    pub const GLSL: ConstGroup = ConstGroup {
        source: file!(),
        doc: &["Record status (caustics_core::shader_types::Status)."],
        consts: &[
            GlslConst::uint("STATUS_HIT", Status::Hit as u32),
            GlslConst::uint("STATUS_MISS", Status::Miss as u32),
            GlslConst::uint("STATUS_TIR", Status::TotalInternalReflection as u32),
            GlslConst::uint("STATUS_FROM_BELOW", Status::FromBelow as u32),
            GlslConst::uint("STATUS_NO_WATER", Status::NoWater as u32),
            GlslConst::uint("STATUS_SHADOWED", Status::Shadowed as u32),
            GlslConst::uint("STATUS_NO_BOUNCE", Status::NoBounce as u32),
        ],
    };
}

/// One vertex of the water mesh as the trace workloads read it. This is the one
/// [`crate::water::WaterVertex`] (32 bytes, std430: `vec4 position` with w = 1, `vec4 normal`
/// with w = 0) that the raster passes read too, re-exported here beside the other shared
/// records and declared in [`GLSL`] with them.
pub use crate::water::WaterVertex;

/// The GLSL of this module's records and constants,
/// `shaders/common/generated/shader_types.glsl`.
pub const GLSL: Header = Header {
    name: "shader_types",
    doc: "The records the trace workloads share with the passes that read their outputs (std430).",
    items: &[
        Item::Consts(&LIGHT_KINDS),
        Item::Consts(&RECORD_IDS),
        Item::Consts(&Status::GLSL),
        Item::Struct(&WaterVertex::LAYOUT),
        Item::Struct(&LightDesc::LAYOUT),
        Item::Struct(&RefractedVertex::LAYOUT),
        Item::Struct(&CausticsMapHit::LAYOUT),
    ],
};

crate::gpu_struct! {
    /// The light as the shaders see it. 32 bytes, std430.
    ///
    /// `kind` is [`LIGHT_DIRECTIONAL`] (the sun; `direction` is the unit direction its light
    /// travels, `position` unused) or [`LIGHT_SPOT`] (`position` is the spot, light travels from
    /// it to each point; `direction` is the unit cone axis, which bounds the caustics map's
    /// frustum and which the traces do not use: what lies outside the cone is simply absent
    /// from the map).
    #[derive(Debug, Default, PartialEq)]
    pub struct LightDesc {
        /// The sun: the unit direction its light travels; a spot: the unit cone axis.
        pub direction: [f32; 3],
        /// `LIGHT_DIRECTIONAL` or `LIGHT_SPOT`.
        pub kind: u32,
        /// The spot's position (unused for the sun).
        pub position: [f32; 3],
        pub pad: f32,
    }
}

impl LightDesc {
    /// The sun, its light travelling along `direction` (normalised here).
    pub fn directional(direction: Vec3) -> LightDesc {
        LightDesc {
            direction: direction.normalize_or_zero().to_array(),
            kind: LIGHT_DIRECTIONAL,
            position: [0.0; 3],
            pad: 0.0,
        }
    }

    /// A spot at `position` with cone axis `axis` (normalised here).
    pub fn spot(position: Vec3, axis: Vec3) -> LightDesc {
        LightDesc {
            direction: axis.normalize_or_zero().to_array(),
            kind: LIGHT_SPOT,
            position: position.to_array(),
            pad: 0.0,
        }
    }

    /// The scene's light in this form.
    pub fn from_light(light: &Light) -> LightDesc {
        match *light {
            Light::Directional { direction, .. } => LightDesc::directional(direction),
            Light::Spot {
                position,
                direction,
                ..
            } => LightDesc::spot(position, direction),
        }
    }

    pub fn direction(&self) -> Vec3 {
        Vec3::from(self.direction)
    }

    pub fn position(&self) -> Vec3 {
        Vec3::from(self.position)
    }

    /// The unit direction the light travels when it arrives at `p`; zero for a spot at `p`
    /// itself. The shaders' `light_incident` is the same formula.
    pub fn incident(&self, p: Vec3) -> Vec3 {
        if self.kind == LIGHT_SPOT {
            (p - self.position()).normalize_or_zero()
        } else {
            self.direction()
        }
    }

    /// The direction whose perpendicular plane measures a water triangle's share of the
    /// light in [`crate::beam::compression_ratio`]: the sun's direction, or for a spot the
    /// direction from the spot to the triangle's centroid.
    pub fn area_direction(&self, triangle: [Vec3; 3]) -> Vec3 {
        if self.kind == LIGHT_SPOT {
            let centroid = (triangle[0] + triangle[1] + triangle[2]) / 3.0;
            (centroid - self.position()).normalize_or_zero()
        } else {
            self.direction()
        }
    }
}

crate::gpu_struct! {
    /// One vertex of the refracted water mesh (step 1): the refracted ray from water vertex `i`
    /// and where it landed. 32 bytes, std430.
    ///
    /// `direction` is the unit refracted direction (zero when there is none: total internal
    /// reflection, light from below, no water); `distance` the distance from the water vertex to
    /// the hit (0 unless `status` is [`Status::Hit`]); `instance` and `primitive` the hit's ids
    /// ([`NO_HIT`] otherwise); `transmittance` the Fresnel transmittance `1 - R` of the light
    /// entering the water there (0 where no light enters).
    #[derive(Debug, Default, PartialEq)]
    pub struct RefractedVertex {
        pub direction: [f32; 3],
        pub distance: f32,
        pub instance: u32,
        pub primitive: u32,
        pub status: u32,
        pub transmittance: f32,
    }
}

impl RefractedVertex {
    pub fn status(&self) -> Option<Status> {
        Status::from_raw(self.status)
    }

    pub fn is_hit(&self) -> bool {
        self.status == Status::Hit as u32
    }
}

crate::gpu_struct! {
    /// One record of a caustics-map trace (step 3): refracted, one-bounce and reflected maps all
    /// use it. 48 bytes, std430.
    ///
    /// For a [`Status::Hit`]: world-space hit `position`, `distance` along the ray, the shading
    /// `normal` (interpolated vertex normal in world space, unit, not flipped toward the ray),
    /// `instance` and `primitive`. Every other status has zero position, distance and normal and
    /// [`NO_HIT`] ids. `fresnel` is the fraction of the texel's light the record carries: the
    /// Fresnel transmittance `1 - R` for refracted and one-bounce records (the one-bounce record
    /// repeats its refracted ray's), the reflectance `R` for reflected records; it is set
    /// wherever the water point is lit from above, even when the ray then missed, and 0 where
    /// no light arrives (no water, light from below, shadowed) or under total internal
    /// reflection of a refracted ray.
    #[derive(Debug, Default, PartialEq)]
    pub struct CausticsMapHit {
        pub position: [f32; 3],
        pub distance: f32,
        pub normal: [f32; 3],
        pub fresnel: f32,
        pub instance: u32,
        pub primitive: u32,
        pub status: u32,
        pub pad: u32,
    }
}

impl CausticsMapHit {
    /// A record without a hit, for `status`, carrying `fresnel`.
    pub fn empty(status: Status, fresnel: f32) -> CausticsMapHit {
        CausticsMapHit {
            position: [0.0; 3],
            distance: 0.0,
            normal: [0.0; 3],
            fresnel,
            instance: NO_HIT,
            primitive: NO_HIT,
            status: status as u32,
            pad: 0,
        }
    }

    pub fn status(&self) -> Option<Status> {
        Status::from_raw(self.status)
    }

    pub fn is_hit(&self) -> bool {
        self.status == Status::Hit as u32
    }

    pub fn position(&self) -> Vec3 {
        Vec3::from(self.position)
    }

    pub fn normal(&self) -> Vec3 {
        Vec3::from(self.normal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn light_directions() {
        let sun = LightDesc::directional(Vec3::new(0.0, -2.0, 0.0));
        assert_eq!(sun.incident(Vec3::new(5.0, 1.0, 2.0)), Vec3::NEG_Y);
        let spot = LightDesc::spot(Vec3::new(0.0, 4.0, 0.0), Vec3::NEG_Y);
        assert!(
            (spot.incident(Vec3::new(3.0, 0.0, 0.0)) - Vec3::new(0.6, -0.8, 0.0)).length() < 1e-6
        );
        assert_eq!(spot.incident(spot.position()), Vec3::ZERO);
        let tri =
            [Vec3::ZERO, Vec3::X, Vec3::Z].map(|p| p + Vec3::new(-1.0 / 3.0, 0.0, -1.0 / 3.0));
        assert!((spot.area_direction(tri) - Vec3::NEG_Y).length() < 1e-6);
        assert_eq!(Status::from_raw(5), Some(Status::Shadowed));
        assert_eq!(Status::from_raw(7), None);
    }
}
