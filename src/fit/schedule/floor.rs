//! Floor contact as a term of the fit: the booth's floor is known (y = 0 in
//! the booth frame), so the fitted body's lowest point is held to it.
//!
//! At each outer iteration the lowest vertex `l` of the current body is
//! taken (held with the pairs through the iteration's damping trials) and
//!
//! ```text
//! E_floor = w_floor · ((y_l − floor_y) / σ)²
//! ```
//!
//! joins the energy (`w_floor` [`FitOptions::floor_weight`], σ the data
//! term's [`FitOptions::sigma`]), its residual and Jacobian row (the vertex
//! Jacobian's y components) added to the normal equations like a prior's. A
//! body floating above the floor or sunk into it pays for it even where the
//! scan has few foot points (a 160×120 sensor sees a foot as a few dozen
//! noisy points). The term is off when the scan shows no feet near the
//! floor ([`crate::fit::check::MIN_FEET_POINTS`]): a cloud without feet must
//! not have its legs stretched to a floor it does not show.
//!
//! [`FitOptions::floor_weight`]: super::FitOptions::floor_weight
//! [`FitOptions::sigma`]: super::FitOptions::sigma

use super::Problem;
use crate::fit::jacobian::{ParamLayout, Posed, VertexJacobian};
use crate::fit::prior::PriorResidual;
use glam::DVec3;

/// The floor's height in the booth frame (m).
pub const FLOOR_Y: f64 = 0.0;

impl Problem<'_, '_> {
    /// The lowest vertex of `positions` and its floor residual over
    /// `layout`, or `None` when the term is off.
    pub(super) fn floor_contact(
        &self,
        posed: &Posed,
        positions: &[DVec3],
        layout: &ParamLayout,
    ) -> Option<(usize, PriorResidual)> {
        if self.floor_weight <= 0.0 {
            return None;
        }
        let (lowest, _) = positions
            .iter()
            .enumerate()
            .filter(|(_, p)| p.y.is_finite())
            .min_by(|a, b| a.1.y.total_cmp(&b.1.y))?;
        let k = self.floor_weight.sqrt() / self.options.sigma;
        let mut jac = VertexJacobian::default();
        let mut scratch = vec![(DVec3::ZERO, 0.0); self.ev.bone_count()];
        self.ev
            .vertex_jacobian(posed, lowest, layout, &mut jac, &mut scratch);
        Some((
            lowest,
            PriorResidual {
                value: k * (jac.position.y - FLOOR_Y),
                jacobian: jac.columns.iter().map(|&(i, c)| (i, k * c.y)).collect(),
            },
        ))
    }

    /// `E_floor` of `posed` at the held vertex (0 when the term is off).
    pub(super) fn floor_energy(&self, posed: &Posed, vertex: Option<usize>) -> f64 {
        match vertex {
            Some(i) if self.floor_weight > 0.0 => {
                let k = self.floor_weight.sqrt() / self.options.sigma;
                let r = k * (self.ev.vertex(posed, i).y - FLOOR_Y);
                r * r
            }
            _ => 0.0,
        }
    }
}
