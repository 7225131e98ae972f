//! Which encoding a statistical model uses ([`EncodingKind`]: vertex,
//! global, local or SCAPE, with the names used in files and on the command
//! line) and the rig the skeletal encodings and SCAPE's part rotations need
//! ([`ModelRig`]: the skeleton embedding and the skin weights on the body
//! vertices).

use crate::body::weights::SkinWeights;
use crate::model::instance::SkeletonEmbedding;
use serde::{Deserialize, Serialize};

/// Which encoding a model is built in (also the columns of the paper's
/// Fig. 5 in `eval`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EncodingKind {
    /// Stacked positions (Allen et al., paper §2.2).
    Vertex,
    /// Un-posed into the canonical pose (paper §2.4).
    Global,
    /// Bone vertices (paper §2.5).
    Local,
    /// Per-triangle deformation gradients (the SCAPE baseline).
    Scape,
}

impl EncodingKind {
    /// All four, in the order of the evaluation report's columns.
    pub const ALL: [EncodingKind; 4] = [
        EncodingKind::Vertex,
        EncodingKind::Global,
        EncodingKind::Local,
        EncodingKind::Scape,
    ];

    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            EncodingKind::Vertex => "vertex",
            EncodingKind::Global => "global",
            EncodingKind::Local => "local",
            EncodingKind::Scape => "scape",
        }
    }

    /// Parses [`EncodingKind::name`].
    pub fn parse(name: &str) -> Option<EncodingKind> {
        EncodingKind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Whether the encoding needs the skeleton embedding and skin weights.
    pub fn needs_rig(self) -> bool {
        self != EncodingKind::Vertex
    }
}

/// The rig of the skeletal encodings (and of SCAPE's part rotations): the
/// skeleton embedding and the skin weights on the body vertices.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelRig {
    /// Joint regressor, roll references, canonical structure.
    pub embedding: SkeletonEmbedding,
    /// Skin weights of the rig on the body vertices.
    pub weights: SkinWeights,
}
