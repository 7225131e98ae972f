//! Reading and writing outside data: PLY, OBJ, 16-bit depth PNG, the session
//! folder.
//!
//! - [`ply`]: point clouds and meshes in the three PLY encodings (ply-rs-bw);
//! - [`obj`]: Wavefront OBJ meshes with groups (the MakeHuman body template);
//! - [`depth_png`]: 16-bit grayscale depth frames (and 8-bit RGB colour);
//! - [`atomic`]: write-to-temp, fsync, rename; owner-only permissions;
//! - [`session`]: the session folder a capture writes and a replay reads.
//!
//! Readers take a path or bytes plus a source name (used in error messages,
//! so a fuzzer or the session reader can parse what it already holds);
//! writers come as `write_*` (to a path) and `encode_*` (to bytes, for the
//! session writer's atomic write). Every error names the file and what was
//! expected there, and implements [`crate::error::Classify`].

pub mod atomic;
pub mod depth_png;
pub mod gltf;
pub mod obj;
pub mod ply;
pub mod session;
