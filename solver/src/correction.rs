//! The least-squares second-order correction (Nocedal & Wright, §18.3):
//! after a full step `d` whose constraint curvature the merit function
//! rejects (the Maratos effect), the correction `δ` that zeroes the
//! linearised residual at `y + d`, with the Jacobian `A` at `y`, at least
//! cost in the metric `M` of the subproblem:
//!
//! ```text
//! δ = −M⁻¹ Aᵀ (A M⁻¹ Aᵀ)⁻¹ r(y + d),     M = diag(P),
//! ```
//!
//! over the rows the subproblem held: every equality, and the inequalities,
//! cones and bounds its solution made active. One sparse Cholesky
//! factorisation (faer) replaces an interior-point solve of the corrected
//! subproblem, which costs as much as the step itself.
//!
//! Why the metric: `P` is what the subproblem charges for moving each
//! variable. On an optimal control problem it charges little for states and
//! much for controls, so the correction repairs the defects by moving the
//! states, as the corrected subproblem would; the Euclidean metric moves the
//! controls as readily and was measured to need more corrections by
//! subproblem afterwards.
//!
//! A row is active when its dual exceeds its slack, the interior-point
//! active-set indicator, which needs no threshold on either alone.

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use faer::{MatMut, Side};

use crate::problem::Derivatives;
use crate::qp::QpBackend;
use crate::transcription::Transcription;

/// The subproblem at `y` and its solution, as the correction needs them.
pub struct Step<'s> {
    /// The point (scaled variables).
    pub y: &'s [f64],
    /// The step.
    pub d: &'s [f64],
    /// The subproblem's duals (all its rows).
    pub z: &'s [f64],
    /// Jacobian values at `y` (transcription triplet order).
    pub jacobian: &'s [f64],
    /// Subproblem Hessian values (transcription Hessian triplet order).
    pub hessian: &'s [f64],
}

/// The correction `δ` (scaled variables) for `step`, given the constraint
/// values at `y + d`. `None` when the system is singular or the correction
/// is larger than the step (then it is not a second-order term).
pub fn least_squares_correction<D: Derivatives>(
    tr: &Transcription<'_, D>,
    qp: &QpBackend,
    step: &Step<'_>,
    trial_constraints: &[f64],
) -> Option<Vec<f64>> {
    let n = tr.n;
    let (y, d, z) = (step.y, step.d, step.z);
    let trial: Vec<f64> = y.iter().zip(d).map(|(a, b)| a + b).collect();
    // Slacks of the subproblem rows at its solution: s = b − A d.
    let ad = qp.a_times(d);
    let slack: Vec<f64> = qp.b.iter().zip(&ad).map(|(b, a)| b - a).collect();
    let active = |r: usize| z[r] > slack[r].max(0.0);

    // M⁻¹ from the Hessian's diagonal; the proximal term keeps it positive.
    let mut metric = vec![0.0; n];
    for (k, (&r, &c)) in tr.hess_rows.iter().zip(&tr.hess_cols).enumerate() {
        if r == c {
            metric[r] += step.hessian[k];
        }
    }
    // Variables held at a bound are not moved.
    for (k, r) in qp.ineq_rows().skip(tr.m_ineq).enumerate() {
        if active(r) {
            metric[qp.bound_variable(k)] = f64::INFINITY;
        }
    }
    let inv: Vec<f64> = metric
        .iter()
        .map(|&m| if m > 0.0 { 1.0 / m } else { 0.0 })
        .collect();

    // Rows of A (sparse) and their residuals r.
    let mut rows: Vec<Vec<(usize, f64)>> = Vec::new();
    let mut residual: Vec<f64> = Vec::new();
    let mut row_of = vec![usize::MAX; tr.m_eq + tr.m_ineq];
    for r in 0..tr.m_eq + tr.m_ineq {
        if r < tr.m_eq || active(r) {
            row_of[r] = rows.len();
            rows.push(Vec::new());
            residual.push(trial_constraints[r]);
        }
    }
    for (k, &r) in tr.jac_rows.iter().enumerate() {
        if row_of[r] != usize::MAX {
            rows[row_of[r]].push((tr.jac_cols[k], step.jacobian[k]));
        }
    }
    // Active cones: the gradient of ‖v‖ − t at y + d, residual ‖v‖ − t.
    for (cone, blk) in tr.cones.iter().zip(qp.cone_blocks()) {
        let r0 = blk.start;
        let tail = blk
            .clone()
            .skip(1)
            .map(|r| slack[r] * slack[r])
            .sum::<f64>();
        if z[r0] <= (slack[r0] - tail.sqrt()).max(0.0) {
            continue;
        }
        let vals: Vec<f64> = cone
            .rows
            .iter()
            .zip(&cone.constants)
            .map(|(row, k)| row.iter().map(|(c, a)| a * trial[*c]).sum::<f64>() + k)
            .collect();
        let norm = vals[1..].iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm <= f64::EPSILON * vals[0].abs().max(1.0) {
            // The cone's tip: ‖v‖ has no gradient there.
            continue;
        }
        let mut entries = Vec::new();
        for (i, row) in cone.rows.iter().enumerate() {
            let w = if i == 0 { -1.0 } else { vals[i] / norm };
            entries.extend(row.iter().map(|&(c, a)| (c, w * a)));
        }
        rows.push(entries);
        residual.push(norm - vals[0]);
    }

    let m = rows.len();
    if m == 0 {
        return None;
    }
    // A M⁻¹ Aᵀ by columns of A: Σ_c A[r1, c] A[r2, c] / M_c.
    let mut by_col: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for (r, entries) in rows.iter().enumerate() {
        for &(c, a) in entries {
            by_col[c].push((r, a));
        }
    }
    let mut trips = Vec::new();
    for (c, col) in by_col.iter().enumerate() {
        for &(r1, v1) in col {
            for &(r2, v2) in col {
                if r1 <= r2 {
                    trips.push(Triplet::new(r1, r2, v1 * v2 * inv[c]));
                }
            }
        }
    }
    let scale = trips
        .iter()
        .fold(0.0f64, |a, t| a.max(t.val.abs()))
        .max(f64::MIN_POSITIVE);
    trips.extend((0..m).map(|i| Triplet::new(i, i, 1e-12 * scale)));
    let system = SparseColMat::<usize, f64>::try_new_from_triplets(m, m, &trips).ok()?;
    let llt = system.sp_cholesky(Side::Upper).ok()?;
    let mut w = residual;
    llt.solve_in_place(MatMut::from_column_major_slice_mut(&mut w, m, 1));
    // δ = −M⁻¹ Aᵀ w.
    let mut delta = vec![0.0; n];
    for (r, entries) in rows.iter().enumerate() {
        for &(c, a) in entries {
            delta[c] -= inv[c] * a * w[r];
        }
    }
    let step_size = d.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let size = delta.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    (size.is_finite() && size <= step_size).then_some(delta)
}
