//! Reading and writing outside data: PLY, OBJ, 16-bit depth PNG, the session
//! folder.

pub mod atomic;
pub mod depth_png;
pub mod session;
