//! Being written (body shape).
