//! Being written (skeleton and skinning).
