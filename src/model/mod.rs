//! The pose-invariant statistical body model (paper §2.2-§2.5): instance
//! skeletons, the vertex / global / local skeletal encodings, the SCAPE
//! baseline, PCA over encoded instances, and the model file.
//!
//! Frames and units: meshes are in world metres (+Y up, facing +Z) with the
//! template's topology; bone frames follow `body::skeleton` (`M_j` maps world
//! to bone j's local frame, the inverse of `bone_to_world`).

pub mod encoding;
mod encoding_error;
pub mod file;
pub mod global;
pub mod instance;
pub mod local;
pub mod pca;
pub mod scape;
pub mod statistical;
pub mod storage;
pub mod vertex;
pub use statistical::Model;
