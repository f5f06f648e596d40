//! Water surface generators.
