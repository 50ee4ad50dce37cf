//! Least-squares multiplier estimates with faer's sparse Cholesky.
//!
//! At the initial guess the equality multipliers that best satisfy
//! stationarity, `λ = argmin ‖∇f + J_Eᵀ λ‖₂`, solve the normal equations
//! `(J_E J_Eᵀ + δ I) λ = −J_E ∇f`. Starting the SQP from them gives its
//! first Hessian the constraint curvature that zero multipliers would miss.

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use faer::{MatMut, Side};

use crate::problem::Derivatives;
use crate::transcription::{Evaluation, Transcription};

/// `λ_E` at `ev` (equality rows only); `None` if the factorisation fails.
pub fn least_squares_multipliers<D: Derivatives>(
    tr: &Transcription<'_, D>,
    ev: &Evaluation,
) -> Option<Vec<f64>> {
    let m = tr.m_eq;
    if m == 0 {
        return Some(Vec::new());
    }
    // Group the equality triplets by column: JJᵀ[r1, r2] = Σ_c J[r1, c] J[r2, c].
    let mut by_col: Vec<Vec<(usize, f64)>> = vec![Vec::new(); tr.n];
    let mut jg = vec![0.0; m];
    for (k, &r) in tr.jac_rows.iter().enumerate() {
        if r < m {
            let c = tr.jac_cols[k];
            by_col[c].push((r, ev.jacobian[k]));
            jg[r] -= ev.jacobian[k] * ev.gradient[c];
        }
    }
    let mut trips = Vec::new();
    for col in &by_col {
        for &(r1, v1) in col {
            for &(r2, v2) in col {
                if r1 <= r2 {
                    trips.push(Triplet::new(r1, r2, v1 * v2));
                }
            }
        }
    }
    let scale = trips
        .iter()
        .fold(0.0f64, |a, t| a.max(t.val.abs()))
        .max(1.0);
    trips.extend((0..m).map(|i| Triplet::new(i, i, 1e-10 * scale)));
    let jjt = SparseColMat::<usize, f64>::try_new_from_triplets(m, m, &trips).ok()?;
    let llt = jjt.sp_cholesky(Side::Upper).ok()?;
    llt.solve_in_place(MatMut::from_column_major_slice_mut(&mut jg, m, 1));
    jg.iter().all(|v| v.is_finite()).then_some(jg)
}
