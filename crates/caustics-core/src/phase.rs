//! Phase functions of the underwater medium.
//!
//! Convention: `cos_theta` is the cosine between the direction the light travelled before
//! scattering and the direction after it, so forward scattering is `cos_theta = 1`. Every
//! function is normalised over the sphere (its integral over all directions is 1, units 1/sr).

/// The phase functions the renderer supports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PhaseFunction {
    Isotropic,
    /// Henyey-Greenstein with asymmetry g in (-1, 1).
    HenyeyGreenstein { g: f32 },
    /// Schlick's approximation of HG with parameter k in (-1, 1).
    Schlick { k: f32 },
    Rayleigh,
    /// Cornette-Shanks with asymmetry g in (-1, 1).
    CornetteShanks { g: f32 },
}
