//! `caustics-denoise`.
