//! `caustics-raster`.
