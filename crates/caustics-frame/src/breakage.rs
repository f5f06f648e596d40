//! Deliberate faults, one pass each, for the reference tests' negative controls (feature
//! `negative-controls`, which this crate's own tests turn on): each must make its layer's
//! comparison with the reference renderer fail. Not part of the API.

/// A deliberate fault in one pass, for the negative controls of `tests/frame_reference.rs`:
/// each must make the comparison with the reference renderer fail, which shows that its
/// tolerances can catch a broken pass.
#[cfg_attr(not(feature = "negative-controls"), allow(dead_code))]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Breakage {
    /// Beams: `E_beam = E * T`, the compression ratio ignored (`BeamSettings::ignore_compression`).
    IgnoreCompression,
    /// Beams: an isotropic (constant) phase function whatever the medium's.
    ConstantPhase,
    /// Beams: the chord added on back faces too, so every beam counts twice
    /// (`BeamSettings::blend_back_faces`).
    BeamsTwice,
    /// Surface caustics: the splatted flux (W) is passed on as irradiance, not divided by
    /// the pixel's world-space footprint; the gather's kernel is not divided by its area.
    NoFootprint,
    /// Beams: a camera above the water gets the rasterised hulls along straight eye rays
    /// (attenuated over their whole length, no refraction, no Fresnel weight) instead of
    /// the gather along its refracted rays.
    StraightBeamsAbove,
    /// Beams under dispersion: step 1 refracts the green channel's mesh alone and every
    /// channel's beams use it (the camera rays of the gather too), so the volumetric layer
    /// shows no dispersion.
    MonochromeBeams,
    /// Beams of a camera in the water: the hulls along the straight eye rays alone, without
    /// the medium seen in the water's mirror image (`GatherBranch::Mirror`).
    NoMirrorVolumetrics,
    /// Beams of a camera in the water with `[render] bounce`: no one-bounce beams (the
    /// surfaces' mirrored light lights no medium).
    NoBounceBeams,
    /// The frame graph: the direct-light pass does not declare its read of the light
    /// visibility, which the audit of a validated frame must report.
    UndeclaredRead,
}
