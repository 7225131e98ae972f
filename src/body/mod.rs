//! The body: MakeHuman template, shape synthesis (macro and detail targets),
//! skeleton from the rig files, skinning (LBS, DQS).
//!
//! Frames and units: the template is in metres, +Y up, the customer facing
//! +Z (MakeHuman's base mesh converted from decimetres). Bone frames map bone
//! space to world (`bone_to_world`); their inverses are the paper's `M_j`.

pub mod assets;
pub mod bmi;
pub mod freeform;
mod gltf_skin;
pub mod macros;
pub mod population;
pub mod pose;
pub mod regressor;
pub mod rig;
pub mod shape;
pub mod skeleton;
mod skeleton_error;
pub mod skinning;
pub mod target;
pub mod template;
pub mod weights;
