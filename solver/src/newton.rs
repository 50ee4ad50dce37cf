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
//! sparse LU factorisation per step (faer, partial pivoting: `W` is
//! indefinite, and QDLDL, which does not pivot, met exact zero pivots on
//! it even with the diagonal shifted by ±1e-9), sequential (the matrices
//! are small), its symbolic part kept while the held cones are unchanged.
//! A step whose cone multipliers turn negative says the active set is wrong
//! and is not returned; the caller goes back to the conic subproblem.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::reborrow::Reborrow;
use faer::sparse::linalg::lu::{LuRef, NumericLu, SymbolicLu, factorize_symbolic_lu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par};

use crate::problem::Derivatives;
use crate::sparse::Pattern;
use crate::transcription::{Evaluation, Transcription};

/// A Newton step and the multipliers it comes with.
pub struct NewtonStep {
    /// The step (scaled variables).
    pub d: Vec<f64>,
    /// Equality multipliers (`L = f + λᵀc`).
    pub lambda: Vec<f64>,
    /// The held cones' multipliers, in the order of the `held` argument.
    pub mu: Vec<f64>,
}

/// Why no Newton step was returned.
#[derive(Debug, Clone, PartialEq)]
pub enum NewtonFailure {
    /// Inequality rows, or a held cone at its tip (no gradient).
    Unsupported,
    /// The factorisation failed or the result is not finite.
    Singular,
    /// These positions of `held` got negative multipliers: the active set
    /// holds cones the solution does not.
    NegativeMultipliers(Vec<usize>),
}

/// The KKT pattern for one held set and its symbolic LU.
struct Structure {
    held: Vec<usize>,
    pattern: Pattern,
    symbolic_matrix: SymbolicSparseColMat<usize>,
    symbolic: SymbolicLu<usize>,
}

/// Newton steps with the symbolic factorisation kept while the held cones
/// are unchanged, and the last numeric factorisation for corrections.
#[derive(Default)]
pub struct NewtonSolver {
    structure: Option<Structure>,
    numeric: Option<NumericLu<usize, f64>>,
}

impl NewtonSolver {
    /// The Newton step at `y` for the equality rows and the cones `held`
    /// (indices into the transcription's cones), with the multipliers
    /// `lambda` (constraint rows) and `mu` (held cones) of the last step in
    /// the Hessian.
    pub fn step<D: Derivatives>(
        &mut self,
        tr: &mut Transcription<'_, D>,
        ev: &Evaluation,
        y: &[f64],
        lambda: &[f64],
        held: &[usize],
        mu: &[f64],
    ) -> Result<NewtonStep, NewtonFailure> {
        self.numeric = None;
        if tr.m_ineq > 0 {
            return Err(NewtonFailure::Unsupported);
        }
        let (n, m) = (tr.n, tr.m_eq);
        let size = n + m + held.len();
        let (rows, cols, vals, mut rhs) = assemble(tr, ev, y, lambda, held, mu)?;
        if self.structure.as_ref().is_none_or(|s| s.held != held) {
            self.structure = None;
            let pattern = Pattern::new(size, size, &rows, &cols);
            // Pattern's columns hold sorted, distinct rows.
            let symbolic_matrix = SymbolicSparseColMat::new_checked(
                size,
                size,
                pattern.colptr.clone(),
                None,
                pattern.rowval.clone(),
            );
            let symbolic = factorize_symbolic_lu(symbolic_matrix.rb(), Default::default())
                .map_err(|_| NewtonFailure::Singular)?;
            self.structure = Some(Structure {
                held: held.to_vec(),
                pattern,
                symbolic_matrix,
                symbolic,
            });
        }
        let st = self.structure.as_ref().ok_or(NewtonFailure::Singular)?;
        let mut values = vec![0.0; st.pattern.nnz()];
        st.pattern.fill(&vals, &mut values);
        let matrix = SparseColMatRef::new(st.symbolic_matrix.rb(), &values);
        let mut numeric = NumericLu::new();
        let mut buf = MemBuffer::new(
            st.symbolic
                .factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default())
                .or(st.symbolic.solve_in_place_scratch::<f64>(1, Par::Seq)),
        );
        let stack = MemStack::new(&mut buf);
        let lu = st
            .symbolic
            .factorize_numeric_lu(&mut numeric, matrix, Par::Seq, stack, Default::default())
            .map_err(|_| NewtonFailure::Singular)?;
        lu.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut rhs, size, 1),
            Par::Seq,
            stack,
        );
        if !rhs.iter().all(|v| v.is_finite()) {
            return Err(NewtonFailure::Singular);
        }
        self.numeric = Some(numeric);
        let mu_new = rhs[n + m..].to_vec();
        let negative: Vec<usize> = (0..mu_new.len()).filter(|&j| mu_new[j] < 0.0).collect();
        if !negative.is_empty() {
            return Err(NewtonFailure::NegativeMultipliers(negative));
        }
        Ok(NewtonStep {
            d: rhs[..n].to_vec(),
            lambda: rhs[n..n + m].to_vec(),
            mu: mu_new,
        })
    }

    /// The second-order correction `δ` with `A δ = −r` at least cost in
    /// `W`, for the residuals `r` of the equality rows and the held cones
    /// (in that order) at `y + d` of the last step: one more solve with
    /// its factors, for `n` variables.
    pub fn correction(&self, n: usize, residuals: &[f64]) -> Option<Vec<f64>> {
        let (st, numeric) = (self.structure.as_ref()?, self.numeric.as_ref()?);
        let size = n + residuals.len();
        let mut rhs = vec![0.0; n];
        rhs.extend(residuals.iter().map(|r| -r));
        let mut buf = MemBuffer::new(st.symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        // `numeric` was factorised with `st.symbolic`: `step` replaces
        // both together.
        let lu = LuRef::new_unchecked(&st.symbolic, numeric);
        lu.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut rhs, size, 1),
            Par::Seq,
            MemStack::new(&mut buf),
        );
        rhs.truncate(n);
        rhs.iter().all(|v| v.is_finite()).then_some(rhs)
    }
}

/// The KKT matrix as triplets (both triangles, the full diagonal, in an
/// order fixed by the held set) and the right-hand side.
type Assembled = (Vec<usize>, Vec<usize>, Vec<f64>, Vec<f64>);

fn assemble<D: Derivatives>(
    tr: &mut Transcription<'_, D>,
    ev: &Evaluation,
    y: &[f64],
    lambda: &[f64],
    held: &[usize],
    mu: &[f64],
) -> Result<Assembled, NewtonFailure> {
    let (n, m) = (tr.n, tr.m_eq);
    let size = n + m + held.len();
    let hv = tr.exact_hessian(y, lambda);
    let (hr, hc) = tr.exact_hessian_pattern();
    let (mut rows, mut cols, mut vals) = (Vec::new(), Vec::new(), Vec::new());
    let mut sym = |r: usize, c: usize, v: f64| {
        rows.push(r);
        cols.push(c);
        vals.push(v);
        if r != c {
            rows.push(c);
            cols.push(r);
            vals.push(v);
        }
    };
    for ((&r, &c), &v) in hr.iter().zip(hc).zip(&hv) {
        sym(r, c, v);
    }
    for (k, (&r, &c)) in tr.jac_rows.iter().zip(&tr.jac_cols).enumerate() {
        if r < m {
            sym(c, n + r, ev.jacobian[k]);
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
            sym(c, row, -a);
        }
        for (i, ai) in inst.rows[1..].iter().enumerate() {
            for &(c, a) in ai {
                sym(c, row, nv[i] * a);
            }
        }
        // Both orders are visited: one triangle each.
        inst.curvature(y, mu_j, |c1, c2, v| {
            if c1 <= c2 {
                sym(c1, c2, v);
            }
        });
        rhs.push(-(norm - cv[0]));
    }
    for i in 0..size {
        sym(i, i, 0.0);
    }
    Ok((rows, cols, vals, rhs))
}
