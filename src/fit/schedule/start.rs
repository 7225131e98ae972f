//! The shape the fit starts from: the scan's height.
//!
//! The mean body stands about 1.69 m tall; a customer of 1.95 m or 1.45 m is
//! a quarter of a metre off, and the rigid and pose stages, which keep β, then
//! explain the difference by posing (a bent neck, bent knees) before the
//! shape stage can grow the body. So β starts at the smallest vector (in
//! standard deviations, i.e. the most probable shape under the prior) whose
//! start pose has the scan's height:
//!
//! ```text
//! h(β) ≈ h₀ + gᵀβ,   g_m = h(e_m) − h₀,   β* = g (H − h₀) / |g|²
//! ```
//!
//! `h(β)` the vertical extent of the model in the start pose (the canonical
//! pose with [`crate::fit::FitOptions::start_rotations`]) measured over the
//! [`EXTREME_VERTICES`] highest and lowest vertices of the mean body (the
//! crown and the soles do not change vertex with β), `H` the scan's top
//! above the floor (y = 0). Each |β*_m| is clamped to [`MAX_START_BETA`].

use super::Problem;
use crate::fit::error::FitError;
use crate::fit::jacobian::FitState;

/// Vertices at each end (top, bottom) over which the height is taken.
pub const EXTREME_VERTICES: usize = 40;
/// Largest |β_m| of the start shape (standard deviations).
pub const MAX_START_BETA: f64 = 4.0;

impl Problem<'_, '_> {
    /// β* of the module docs for this problem's scan.
    pub(super) fn stature_start_beta(&self) -> Result<Vec<f64>, FitError> {
        let m = self.ev.components();
        let top = self
            .scan
            .positions
            .iter()
            .map(|p| f64::from(p.y))
            .fold(f64::NEG_INFINITY, f64::max);
        if m == 0 || !top.is_finite() {
            return Ok(vec![0.0; m]);
        }
        let mut state = self.start_pose_state(vec![0.0; m]);
        let posed = self.ev.pose(&state)?;
        let verts = self.ev.vertices(&posed);
        let mut order: Vec<usize> = (0..verts.len()).collect();
        order.sort_by(|&a, &b| verts[a].y.total_cmp(&verts[b].y));
        let k = EXTREME_VERTICES.min(order.len() / 2).max(1);
        let (low, high) = (order[..k].to_vec(), order[order.len() - k..].to_vec());
        let height = |state: &FitState| -> Result<f64, FitError> {
            let posed = self.ev.pose(state)?;
            let y = |i: &usize| self.ev.vertex(&posed, *i).y;
            let hi = high.iter().map(y).fold(f64::NEG_INFINITY, f64::max);
            let lo = low.iter().map(y).fold(f64::INFINITY, f64::min);
            Ok(hi - lo)
        };
        let h0 = height(&state)?;
        let mut g = vec![0.0; m];
        for (c, gc) in g.iter_mut().enumerate() {
            state.beta = vec![0.0; m];
            state.beta[c] = 1.0;
            *gc = height(&state)? - h0;
        }
        let g2: f64 = g.iter().map(|x| x * x).sum();
        if g2.is_nan() || g2 <= 1e-12 {
            return Ok(vec![0.0; m]);
        }
        let scale = (top - h0) / g2;
        Ok(g.iter()
            .map(|gc| (gc * scale).clamp(-MAX_START_BETA, MAX_START_BETA))
            .collect())
    }

    /// The start pose (canonical with the start rotations, facing +Z) with
    /// shape `beta`, root head at the canonical one.
    fn start_pose_state(&self, beta: Vec<f64>) -> FitState {
        let emb = self.ev.model().encoding.embedding();
        let mut pose = emb.canonical_pose();
        if let Some(start) = &self.options.start_rotations {
            for (dst, src) in pose.local_rotations.iter_mut().zip(start).skip(1) {
                if src.is_finite() && src.length() > 0.5 {
                    *dst = src.normalize();
                }
            }
        }
        FitState { pose, beta }
    }
}
