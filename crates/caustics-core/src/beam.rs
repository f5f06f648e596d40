//! Beam geometry: compression ratio, tessellation-factor policy and triangular beam hulls.
