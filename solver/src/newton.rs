//! The active-set Newton step near a solution.
//!
//! The conic subproblem's Hessian carries the objective's curvature only
//! (the exact Lagrangian Hessian is indefinite at a ZPM solution and cannot
//! be given to Clarabel), so the SQP converges linearly there. Once the
//! subproblems agree on which cones are held, the equality-constrained
//! subproblem on those cones needs no convexity of its own Hessian, only of
//! the reduced one:
//!
//! ```text
//! [ W    Aᵀ ] [ d ]   [ −∇f ]       W = ∇²f + Σ λᵢ ∇²cᵢ + Σ μⱼ ∇²(‖vⱼ‖ − tⱼ),
//! [ A    0  ] [ ν ] = [ −r  ],      A = [J_E; ∇(‖vⱼ‖ − tⱼ)ᵀ],  r = [c_E; ‖vⱼ‖ − tⱼ],
//! ```
//!
//! with each held cone linearised and its curvature `μ (I − n nᵀ)/‖v‖`
//! (`n = v/‖v‖`) in `W`: the Newton step of the KKT conditions for that
//! active set, whose new multipliers `ν = (λ, μ)` come with it. One sparse
//! LDLᵀ factorisation per step (Clarabel's QDLDL without regularisation:
//! its inertia tells whether the step is a minimiser).
//! A step whose cone multipliers turn negative says the active set is wrong
//! and is not returned; the caller goes back to the conic subproblem.

use faer::MatMut;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::Lu;
use faer::sparse::{SparseColMat, Triplet};

use crate::problem::Derivatives;
use crate::transcription::{Evaluation, Transcription};

/// A Newton step and the multipliers it comes with.
pub struct NewtonStep {
    /// The step (scaled variables).
    pub d: Vec<f64>,
    /// Equality multipliers (`L = f + λᵀc`).
    pub lambda: Vec<f64>,
    /// The held cones' multipliers, in the order of the `held` argument.
    pub mu: Vec<f64>,
    /// The factorised KKT matrix, for second-order corrections.
    lu: Lu<usize, f64>,
}

impl NewtonStep {
    /// The second-order correction `δ` with `A δ = −r` at least cost in
    /// `W`, for the residuals `r` of the equality rows and the held cones
    /// (in that order) at `y + d`: one more solve with the same factors.
    pub fn correction(&self, residuals: &[f64]) -> Option<Vec<f64>> {
        let n = self.d.len();
        let size = n + residuals.len();
        let mut rhs = vec![0.0; n];
        rhs.extend(residuals.iter().map(|r| -r));
        self.lu
            .solve_in_place(MatMut::from_column_major_slice_mut(&mut rhs, size, 1));
        rhs.truncate(n);
        rhs.iter().all(|v| v.is_finite()).then_some(rhs)
    }
}

/// Why no Newton step was returned.
#[derive(Debug, Clone, PartialEq)]
pub enum NewtonFailure {
    /// Inequality rows, or a held cone at its tip (no gradient).
    Unsupported,
    /// The factorisation failed or the result is not finite.
    Singular,
    /// The KKT matrix has the wrong inertia: the Hessian is not positive
    /// definite on the null space of the held constraints.
    Inertia,
    /// These positions of `held` got negative multipliers: the active set
    /// holds cones the solution does not.
    NegativeMultipliers(Vec<usize>),
}

/// The Newton step at `y` for the equality rows and the cones `held`
/// (indices into the transcription's cones), with the multipliers `lambda`
/// (constraint rows) and `mu` (held cones) of the last step in the
/// Hessian.
pub fn newton_step<D: Derivatives>(
    tr: &mut Transcription<'_, D>,
    ev: &Evaluation,
    y: &[f64],
    lambda: &[f64],
    held: &[usize],
    mu: &[f64],
) -> Result<NewtonStep, NewtonFailure> {
    if tr.m_ineq > 0 {
        return Err(NewtonFailure::Unsupported);
    }
    let (n, m) = (tr.n, tr.m_eq);
    let size = n + m + held.len();
    let (hr, hc, hv) = tr.exact_hessian(y, lambda);
    // The upper triangle of the KKT matrix as triplets.
    let (mut rows, mut cols, mut vals) = (hr, hc, hv);
    let mut push = |r: usize, c: usize, v: f64| {
        if r <= c {
            rows.push(r);
            cols.push(c);
            vals.push(v);
        }
    };
    for (k, (&r, &c)) in tr.jac_rows.iter().zip(&tr.jac_cols).enumerate() {
        if r < m {
            push(c, n + r, ev.jacobian[k]);
        }
    }
    let mut rhs: Vec<f64> = ev.gradient.iter().map(|g| -g).collect();
    rhs.extend(ev.constraints[..m].iter().map(|c| -c));
    for (j, (&cone, &mu_j)) in held.iter().zip(mu).enumerate() {
        let inst = &tr.cones[cone];
        let (cv, norm) = inst.values(y);
        if norm <= f64::EPSILON * cv[0].abs().max(1.0) {
            return Err(NewtonFailure::Unsupported);
        }
        // Gradient of ‖v‖ − t: Σ nᵢ aᵢ − a₀, and the curvature
        // μ/‖v‖ Σᵢₖ (δᵢₖ − nᵢnₖ) aᵢ aₖᵀ over the rows of v.
        let row = n + m + j;
        let nv: Vec<f64> = cv[1..].iter().map(|v| v / norm).collect();
        for &(c, a) in &inst.rows[0] {
            push(c, row, -a);
        }
        for (i, ai) in inst.rows[1..].iter().enumerate() {
            for &(c, a) in ai {
                push(c, row, nv[i] * a);
            }
        }
        let w = mu_j.max(0.0) / norm;
        for (i, ai) in inst.rows[1..].iter().enumerate() {
            for (k, ak) in inst.rows[1..].iter().enumerate() {
                let coef = w * (f64::from(u8::from(i == k)) - nv[i] * nv[k]);
                if coef == 0.0 {
                    continue;
                }
                for &(c1, a1) in ai {
                    for &(c2, a2) in ak {
                        push(c1, c2, coef * a1 * a2);
                    }
                }
            }
        }
        rhs.push(-(norm - cv[0]));
    }
    // The full matrix (both triangles) for a pivoted LU: `W` is
    // indefinite, and an LDLᵀ without pivoting (QDLDL) met exact zero
    // pivots on it even with the diagonal shifted by ±1e-9.
    let mut trips: Vec<Triplet<usize, usize, f64>> = Vec::with_capacity(2 * vals.len() + size);
    for ((&r, &c), &v) in rows.iter().zip(&cols).zip(&vals) {
        trips.push(Triplet::new(r, c, v));
        if r != c {
            trips.push(Triplet::new(c, r, v));
        }
    }
    trips.extend((0..size).map(|i| Triplet::new(i, i, 0.0)));
    let kkt = SparseColMat::<usize, f64>::try_new_from_triplets(size, size, &trips)
        .map_err(|_| NewtonFailure::Singular)?;
    let lu = kkt.sp_lu().map_err(|_| NewtonFailure::Singular)?;
    lu.solve_in_place(MatMut::from_column_major_slice_mut(&mut rhs, size, 1));
    if !rhs.iter().all(|v| v.is_finite()) {
        return Err(NewtonFailure::Singular);
    }
    let mu_new = rhs[n + m..].to_vec();
    let negative: Vec<usize> = (0..mu_new.len()).filter(|&j| mu_new[j] < 0.0).collect();
    if !negative.is_empty() {
        return Err(NewtonFailure::NegativeMultipliers(negative));
    }
    Ok(NewtonStep {
        d: rhs[..n].to_vec(),
        lambda: rhs[n..n + m].to_vec(),
        mu: mu_new,
        lu,
    })
}
