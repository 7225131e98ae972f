//! Registration (DESIGN.md §5): rigid ICP (pairwise point-to-plane and the
//! joint multi-view refinement of a rig's extrinsics) and LARAP non-rigid
//! ICP of the template to a scan.
//!
//! - [`robust`]: robust kernels ([`Kernel`]) as IRLS weights.
//! - [`gicp`]: plane-to-plane residuals with per-point covariances (plane
//!   + depth sensor noise) for the multi-view merge.
//! - [`icp`]: pairwise point-to-plane ICP with Open3D `registration_icp`
//!   semantics (fitness = inlier correspondences / source points, inlier
//!   RMSE = RMS point-to-point distance of the inliers), a coarse-to-fine
//!   [`Stage`] schedule and a [`Termination`] reason instead of a silent
//!   identity.
//! - [`multiview`]: all cameras but one refined together against each other
//!   (one stacked 6(N−1) Gauss-Newton system per iteration), and the
//!   session/rig entry points that process every view and merge them.
//! - [`pinned`]: the merge of a rig calibrated by the target: the
//!   calibration is kept unless the body's evidence that a camera moved is
//!   strong (the rule in its module docs).
//! - [`rig_refine`]: `scanbooth calib refine`: a rig's extrinsics refined
//!   from recorded sessions (one joint solve over every shot), with the
//!   evidence thresholds that refuse a weak result (docs/calibration.md).
//! - `surface`: local quadric height-field fits (the refinement's
//!   curvature-exact denoised surface, `MultiviewOptions::quadric`).
//! - [`larap`]: lattice-based as-rigid-as-possible non-rigid ICP (paper
//!   §2.1; docs/larap.md).
//! - [`articulated`]: articulated ICP posing the template's skeleton (and
//!   bone scales) to a scan, the start LARAP needs (DESIGN.md §5).
//!
//! Transforms are [`crate::geom::RigidTransform`] (f64); distances in metres,
//! report fields in millimetres and degrees where their names say so.

pub mod articulated;
pub mod gicp;
pub mod icp;
pub mod larap;
pub mod multiview;
mod neighbourhood;
mod occupancy;
pub mod pinned;
pub mod rig_refine;
pub mod robust;
mod surface;

pub use icp::{
    IcpOptions, IcpResult, IcpTarget, NormalEquations, PointToPlane, Stage, Termination,
    exp_update, icp_point_to_plane,
};
pub use multiview::{
    AlignmentStats, CameraReport, MergeOutput, MergeReport, MultiviewOptions, MultiviewResult,
    Objective, RigCameraEvidence, RigRefinement, View, merge_session, merge_shot, refine_rig,
    refine_views, refinement_cloud,
};
pub use robust::Kernel;

use crate::calib::CalibError;
use crate::depth::DepthError;
use crate::error::{Classify, ErrorClass};
use crate::io::session::SessionError;

/// Errors of registration. Each names the cloud, camera or option at fault.
#[derive(Debug, thiserror::Error)]
pub enum RegisterError {
    /// A cloud has no point at all.
    #[error("{cloud} cloud is empty: expected at least one point")]
    EmptyCloud {
        /// Which cloud: `source`, `target`, or `camera N`.
        cloud: String,
    },
    /// Point-to-plane needs target normals.
    #[error("{cloud} cloud has no normals: point-to-plane ICP needs a normal per target point")]
    MissingNormals {
        /// Which cloud.
        cloud: String,
    },
    /// An attribute array does not have one entry per point.
    #[error("{cloud} cloud: {source}")]
    BadCloud {
        /// Which cloud.
        cloud: String,
        /// What is wrong.
        #[source]
        source: crate::geom::GeomError,
    },
    /// An option is out of range.
    #[error("registration option {field} is {value}, expected {expected}")]
    BadOption {
        /// The option (`stages[1].max_correspondence_distance`, …).
        field: String,
        /// The value found.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// The fixed camera is not among the views.
    #[error("fixed camera {camera} is not one of the views' cameras {available:?}")]
    UnknownFixedCamera {
        /// The requested camera id.
        camera: u16,
        /// The cameras present.
        available: Vec<u16>,
    },
    /// Two views claim the same camera id.
    #[error("camera {camera} appears in two views: expected one view per camera")]
    DuplicateCamera {
        /// The camera id.
        camera: u16,
    },
    /// A camera's views in different shots of a joint refinement were
    /// placed with different poses (one correction per camera needs one
    /// input pose).
    #[error(
        "camera {camera}: its view in shot {shot} has another camera_to_world than in an earlier shot; expected the same calibrated pose in every shot"
    )]
    InconsistentPose {
        /// The camera id.
        camera: u16,
        /// The shot (index into the shots given) that differs.
        shot: usize,
    },
    /// The number of depth images does not match the rig.
    #[error(
        "{images} depth images for a rig of {cameras} cameras: expected one per camera, in rig order"
    )]
    ImageCount {
        /// Images given.
        images: usize,
        /// Cameras in the rig.
        cameras: usize,
    },
    /// Too few cameras of a shot are usable for a body (the others have no
    /// frame or were screened out, `register::multiview::screen`).
    #[error(
        "only {usable} of {cameras} cameras are usable; a body needs at least {needed}: {left_out}"
    )]
    TooFewCameras {
        /// Cameras left for the merge.
        usable: usize,
        /// Cameras of the rig.
        cameras: usize,
        /// Cameras a body needs.
        needed: usize,
        /// Each camera left out and why (`camera N: cause; …`).
        left_out: String,
    },
    /// A camera's extrinsics are not rigid.
    #[error(transparent)]
    Calib(#[from] CalibError),
    /// Processing a depth image failed.
    #[error(transparent)]
    Depth(#[from] DepthError),
    /// Reading the session failed.
    #[error(transparent)]
    Session(#[from] SessionError),
}

impl Classify for RegisterError {
    fn class(&self) -> ErrorClass {
        match self {
            RegisterError::Calib(e) => e.class(),
            RegisterError::Depth(e) => e.class(),
            RegisterError::Session(e) => e.class(),
            // Clouds, options and rigs handed in are the caller's data.
            _ => ErrorClass::BadInput,
        }
    }
}
