//! Reflection, refraction with total internal reflection, and dielectric Fresnel.
