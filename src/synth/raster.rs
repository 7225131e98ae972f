//! Being written (rasterizer).
