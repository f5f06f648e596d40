//! `caustics-reference`.
