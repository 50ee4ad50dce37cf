//! The conic QP backend: Clarabel, set up once per sparsity pattern and
//! refilled through its data-update API so its symbolic factorisation is
//! kept across SQP iterations.
//!
//! Subproblem in the step `d`:
//!
//! ```text
//! min ½ dᵀ P d + qᵀ d
//! s.t. J_E d = −c_E            (zero cone)
//!      J_I d ≤ −c_I            (nonnegative cone)
//!      l − y ≤ d ≤ u − y       (nonnegative cone, finite bounds only)
//!      (a₀ᵀ(y+d) + b₀, (aᵢᵀ(y+d) + bᵢ)ᵢ) ∈ SOC   (exact cones)
//! ```
//!
//! Clarabel solves `A d + s = b, s ∈ K` with `P d + q + Aᵀ z = 0`, so the
//! duals `z` are the multipliers of `L = f + λᵀ c_E + μᵀ c_I + …` directly.
//!
//! Cones can be *screened* ([`QpBackend::set_screened`]): left out of
//! Clarabel's problem, which then factorises a smaller KKT system, while
//! every row-level method here still sees the full rows (the screened ones
//! with zero duals). A screened cone that the step leaves strictly inside
//! is inactive at the full subproblem's solution too, so the step is the
//! same; the SQP checks that and puts the cone back when it fails.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use crate::nlp::ConeInstance;
use crate::sparse::Pattern;

/// Which sparse LDLᵀ factorisation Clarabel uses for its KKT system.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum KktSolver {
    /// QDLDL (Clarabel's default).
    #[default]
    Qdldl,
    /// faer's supernodal LDLᵀ (`faer-sparse` feature).
    Faer,
}

impl KktSolver {
    fn name(self) -> &'static str {
        match self {
            KktSolver::Qdldl => "qdldl",
            KktSolver::Faer => "faer",
        }
    }
}

/// Outcome of one subproblem.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum QpStatus {
    /// Solved (or almost) to tolerance.
    Solved,
    /// Proven primal infeasible.
    Infeasible,
    /// Proven unbounded (dual infeasible).
    Unbounded,
    /// Iteration limit, insufficient progress or numerical trouble.
    Failed,
}

/// Which inequality rows and cones a subproblem solution holds active.
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct ActiveSet {
    /// One flag per nonnegative-cone row ([`QpBackend::ineq_rows`]: the
    /// inequalities, then the bounds).
    pub(crate) rows: Vec<bool>,
    /// One flag per cone.
    pub(crate) cones: Vec<bool>,
}

/// The QP's rows and their Clarabel description.
pub(crate) struct QpBackend {
    n: usize,
    m_eq: usize,
    m_ineq: usize,
    /// `(variable, +1 upper | −1 lower)` of each bound row.
    bound_rows: Vec<(usize, f64)>,
    cones: Vec<ConeInstance>,
    p_pattern: Pattern,
    a_pattern: Pattern,
    /// Constant A triplet values after the Jacobian part (cones exact; the
    /// entries that linearise a cone are zero).
    a_const: Vec<f64>,
    /// Per cone: the position in `a_const` of each of its `v` rows'
    /// coefficients.
    cone_tail: Vec<Vec<usize>>,
    /// Per cone: `(position in a_const, v row, coefficient)` of the row-0
    /// entries that carry `Σ nᵢ aᵢ` when the cone is linearised.
    cone_lin: Vec<Vec<(usize, usize, f64)>>,
    /// Cones replaced by their linearisation at the loaded point
    /// ([`QpBackend::set_linearized`]).
    linearized: Vec<bool>,
    n_jac: usize,
    clarabel_cones: Vec<SupportedConeT<f64>>,
    /// Cones left out of Clarabel's problem ([`QpBackend::set_screened`]).
    screened: Vec<bool>,
    /// Clarabel's problem without the screened cones' rows; `None` while
    /// no cone is screened.
    reduced: Option<Reduced>,
    kkt: KktSolver,
    tolerance: f64,
    /// Clarabel's iterative refinement of its KKT solves.
    refinement: bool,
    solver: Option<DefaultSolver<f64>>,
    /// Why Clarabel refused the last set-up, if it did.
    setup_error: Option<clarabel::solver::SolverError>,
    /// Stored P values (CSC order).
    pub(crate) p_nz: Vec<f64>,
    /// Stored A values (CSC order).
    pub(crate) a_nz: Vec<f64>,
    /// `q`.
    pub(crate) q: Vec<f64>,
    /// `b`.
    pub(crate) b: Vec<f64>,
}

/// Clarabel's problem without the rows of the screened cones: `A`'s
/// pattern restricted to the kept rows (renumbered in order), where each
/// kept entry and row comes from, and the cone list.
struct Reduced {
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    /// Position in [`QpBackend::a_nz`] of each kept entry.
    take: Vec<usize>,
    /// Full row of each kept row (ascending).
    rows: Vec<usize>,
    cones: Vec<SupportedConeT<f64>>,
    a_nz: Vec<f64>,
    b: Vec<f64>,
}

/// A subproblem solution.
#[derive(Debug, Clone)]
pub(crate) struct QpSolution {
    /// Status.
    pub(crate) status: QpStatus,
    /// Step `d`.
    pub(crate) d: Vec<f64>,
    /// Duals `z` (all rows).
    pub(crate) z: Vec<f64>,
    /// Interior-point iterations.
    pub(crate) iterations: u32,
}

impl QpBackend {
    /// Rows for `n` variables with `m_eq` equality and `m_ineq` inequality
    /// constraint rows whose Jacobian has the triplet pattern
    /// `(jac_rows, jac_cols)`; bounds `lower`/`upper` (finite ones become
    /// rows); cones; the Hessian pattern `(hess_rows, hess_cols)` (upper).
    /// With `linearizable`, each cone's row 0 also holds the columns of its
    /// `v` rows (structural zeros while the cone is exact), so that
    /// [`QpBackend::set_linearized`] can linearise it; without, the pattern
    /// is the exact cones' and `set_linearized` must not be given cones.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        n: usize,
        m_eq: usize,
        m_ineq: usize,
        jac_rows: &[usize],
        jac_cols: &[usize],
        lower: &[f64],
        upper: &[f64],
        cones: &[ConeInstance],
        hess_rows: &[usize],
        hess_cols: &[usize],
        kkt: KktSolver,
        tolerance: f64,
        linearizable: bool,
    ) -> Self {
        let mut rows = jac_rows.to_vec();
        let mut cols = jac_cols.to_vec();
        let mut a_const = Vec::new();
        let mut r = m_eq + m_ineq;
        let mut bound_rows = Vec::new();
        for i in 0..n {
            if upper[i].is_finite() {
                rows.push(r);
                cols.push(i);
                a_const.push(1.0);
                bound_rows.push((i, 1.0));
                r += 1;
            }
            if lower[i].is_finite() {
                rows.push(r);
                cols.push(i);
                a_const.push(-1.0);
                bound_rows.push((i, -1.0));
                r += 1;
            }
        }
        let mut clarabel_cones = Vec::new();
        if m_eq > 0 {
            clarabel_cones.push(SupportedConeT::ZeroConeT(m_eq));
        }
        if m_ineq + bound_rows.len() > 0 {
            clarabel_cones.push(SupportedConeT::NonnegativeConeT(m_ineq + bound_rows.len()));
        }
        let mut cone_tail = Vec::with_capacity(cones.len());
        let mut cone_lin = Vec::with_capacity(cones.len());
        for c in cones {
            let r0 = r;
            let mut tail = Vec::new();
            for (i, row) in c.rows.iter().enumerate() {
                for &(col, coef) in row {
                    rows.push(r);
                    cols.push(col);
                    if i > 0 {
                        tail.push(a_const.len());
                    }
                    a_const.push(-coef);
                }
                r += 1;
            }
            // Row 0 also holds the columns of the v rows (structural zeros
            // while the cone is exact), for its linearisation.
            let mut lin = Vec::new();
            for (i, row) in c.rows.iter().enumerate().skip(1).filter(|_| linearizable) {
                for &(col, coef) in row {
                    rows.push(r0);
                    cols.push(col);
                    lin.push((a_const.len(), i, coef));
                    a_const.push(0.0);
                }
            }
            cone_tail.push(tail);
            cone_lin.push(lin);
            clarabel_cones.push(SupportedConeT::SecondOrderConeT(c.rows.len()));
        }
        let m = r;
        let a_pattern = Pattern::new(m, n, &rows, &cols);
        let p_pattern = Pattern::new(n, n, hess_rows, hess_cols);
        Self {
            n,
            m_eq,
            m_ineq,
            bound_rows,
            cones: cones.to_vec(),
            p_nz: vec![0.0; p_pattern.nnz()],
            a_nz: vec![0.0; a_pattern.nnz()],
            q: vec![0.0; n],
            b: vec![0.0; m],
            p_pattern,
            a_pattern,
            a_const,
            cone_tail,
            cone_lin,
            linearized: vec![false; cones.len()],
            n_jac: jac_rows.len(),
            clarabel_cones,
            screened: vec![false; cones.len()],
            reduced: None,
            kkt,
            tolerance,
            refinement: true,
            solver: None,
            setup_error: None,
        }
    }

    /// Total rows.
    pub(crate) fn rows(&self) -> usize {
        self.b.len()
    }

    /// Rows of the nonnegative cone (inequalities and bounds).
    pub(crate) fn ineq_rows(&self) -> std::ops::Range<usize> {
        self.m_eq..self.m_eq + self.m_ineq + self.bound_rows.len()
    }

    /// The variable of bound row `k` (counted from the first bound row).
    pub(crate) fn bound_variable(&self, k: usize) -> usize {
        self.bound_rows[k].0
    }

    /// SOC row blocks.
    pub(crate) fn cone_blocks(&self) -> Vec<std::ops::Range<usize>> {
        let mut r = self.m_eq + self.m_ineq + self.bound_rows.len();
        self.cones
            .iter()
            .map(|c| {
                let b = r..r + c.rows.len();
                r += c.rows.len();
                b
            })
            .collect()
    }

    #[allow(clippy::too_many_arguments)]
    /// Load the subproblem at `y`: Hessian values (pattern order), gradient,
    /// Jacobian values (pattern order), constraint values, bounds.
    pub(crate) fn load(
        &mut self,
        hess: &[f64],
        gradient: &[f64],
        jacobian: &[f64],
        constraints: &[f64],
        y: &[f64],
        lower: &[f64],
        upper: &[f64],
    ) {
        self.p_pattern.fill(hess, &mut self.p_nz);
        let mut a = Vec::with_capacity(self.n_jac + self.a_const.len());
        a.extend_from_slice(jacobian);
        a.extend_from_slice(&self.a_const);
        for j in 0..self.cones.len() {
            if !self.linearized[j] {
                continue;
            }
            let (vals, norm) = self.cones[j].values(y);
            for &k in &self.cone_tail[j] {
                a[self.n_jac + k] = 0.0;
            }
            for &(k, i, coef) in &self.cone_lin[j] {
                a[self.n_jac + k] = vals[i] / norm * coef;
            }
        }
        self.a_pattern.fill(&a, &mut self.a_nz);
        self.q.copy_from_slice(gradient);
        self.set_rhs(constraints, y, lower, upper);
    }

    /// Set `b` from constraint values `constraints` (a second-order
    /// correction passes `c(y + d) − J d`) and the point `y`.
    pub(crate) fn set_rhs(&mut self, constraints: &[f64], y: &[f64], lower: &[f64], upper: &[f64]) {
        let mc = self.m_eq + self.m_ineq;
        for r in 0..mc {
            self.b[r] = -constraints[r];
        }
        let mut r = mc;
        for &(i, sign) in &self.bound_rows {
            self.b[r] = if sign > 0.0 {
                upper[i] - y[i]
            } else {
                y[i] - lower[i]
            };
            r += 1;
        }
        for (j, c) in self.cones.iter().enumerate() {
            if self.linearized[j] {
                // ‖v‖ − t ≤ 0 linearised at y: s₀ = t − ‖v‖ − (∇(‖v‖ − t))ᵀd.
                let (vals, norm) = c.values(y);
                self.b[r] = vals[0] - norm;
                for i in 1..c.rows.len() {
                    self.b[r + i] = 0.0;
                }
                r += c.rows.len();
                continue;
            }
            for (row, k) in c.rows.iter().zip(&c.constants) {
                self.b[r] = row.iter().map(|(col, coef)| coef * y[*col]).sum::<f64>() + k;
                r += 1;
            }
        }
    }

    /// Replace the cones `held` (indices; the others exact) by their
    /// linearisations `‖v(y)‖ + ∇‖v‖ᵀd ≤ t(y + d)` from the next load at
    /// `y`: the block keeps its second-order cone, with `v`'s rows zero. For
    /// cones whose curvature the Hessian carries; a cone at its tip
    /// (`‖v‖ = 0`, no gradient) must stay exact.
    pub(crate) fn set_linearized(&mut self, held: &[usize]) {
        debug_assert!(held.is_empty() || self.cone_lin.iter().any(|l| !l.is_empty()));
        self.linearized.iter_mut().for_each(|l| *l = false);
        for &j in held {
            self.linearized[j] = true;
        }
    }

    /// Leave the cones `screened` (one flag per cone, in the order given
    /// to [`QpBackend::new`]; another length panics) out of the next
    /// solves: Clarabel's problem drops their rows (its symbolic
    /// factorisation is rebuilt when the set changes), and the solutions
    /// carry zero duals there. For cones the caller knows to be strictly
    /// inactive along the step (the SQP screens cones with a constant bound
    /// well inside it); every other method still sees all rows.
    pub(crate) fn set_screened(&mut self, screened: &[bool]) {
        if screened == self.screened.as_slice() {
            return;
        }
        self.screened.copy_from_slice(screened);
        self.solver = None;
        self.reduced = screened.iter().any(|&s| s).then(|| self.reduced_problem());
    }

    fn reduced_problem(&self) -> Reduced {
        let mut keep = vec![true; self.rows()];
        for (blk, _) in self
            .cone_blocks()
            .into_iter()
            .zip(&self.screened)
            .filter(|(_, s)| **s)
        {
            keep[blk].iter_mut().for_each(|k| *k = false);
        }
        let mut new_row = vec![usize::MAX; keep.len()];
        let rows: Vec<usize> = (0..keep.len()).filter(|&r| keep[r]).collect();
        for (i, &r) in rows.iter().enumerate() {
            new_row[r] = i;
        }
        let pat = &self.a_pattern;
        let mut colptr = Vec::with_capacity(self.n + 1);
        let mut rowval = Vec::new();
        let mut take = Vec::new();
        colptr.push(0);
        for c in 0..self.n {
            for k in pat.colptr[c]..pat.colptr[c + 1] {
                let r = pat.rowval[k];
                if keep[r] {
                    rowval.push(new_row[r]);
                    take.push(k);
                }
            }
            colptr.push(rowval.len());
        }
        // The zero and nonnegative cones come first, then one per cone.
        let cones_before = self.clarabel_cones.len() - self.cones.len();
        let cones = self.clarabel_cones[..cones_before]
            .iter()
            .cloned()
            .chain(
                self.clarabel_cones[cones_before..]
                    .iter()
                    .zip(&self.screened)
                    .filter(|(_, s)| !**s)
                    .map(|(c, _)| c.clone()),
            )
            .collect();
        Reduced {
            colptr,
            rowval,
            a_nz: vec![0.0; take.len()],
            b: vec![0.0; rows.len()],
            take,
            rows,
            cones,
        }
    }

    /// Put the duals `z` of a solve at `y` in the exact cones' form: on a
    /// linearised cone, `(μ, −μ v/‖v‖)` with `μ` its row-0 dual, so that
    /// `Aᵀz` is the same whichever form the cone is loaded in.
    pub(crate) fn exact_form_duals(&self, y: &[f64], z: &mut [f64]) {
        let blocks = self.cone_blocks();
        for (j, blk) in blocks.into_iter().enumerate() {
            if !self.linearized[j] {
                continue;
            }
            let (vals, norm) = self.cones[j].values(y);
            let mu = z[blk.start];
            for (i, r) in blk.enumerate().skip(1) {
                z[r] = -mu * vals[i] / norm;
            }
        }
    }

    fn settings(&self) -> DefaultSettings<f64> {
        let tol = self.tolerance;
        DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .direct_solve_method(self.kkt.name().into())
            .tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .tol_feas(tol)
            .tol_ktratio(tol.max(1e-10))
            .max_iter(400)
            .iterative_refinement_enable(self.refinement)
            .build()
            .unwrap_or_default()
    }

    /// Switch Clarabel's iterative refinement of its KKT solves on or off
    /// for the next solves (a settings update, which keeps the symbolic
    /// factorisation).
    pub(crate) fn set_refinement(&mut self, on: bool) {
        if on == self.refinement {
            return;
        }
        self.refinement = on;
        self.update_settings();
    }

    /// The interior-point tolerance of the next solves.
    pub(crate) fn tolerance(&self) -> f64 {
        self.tolerance
    }

    /// Set the interior-point tolerance (gap and feasibility) for the next
    /// solves; Clarabel takes it as a settings update, which keeps the
    /// symbolic factorisation.
    pub(crate) fn set_tolerance(&mut self, tolerance: f64) {
        if tolerance == self.tolerance {
            return;
        }
        self.tolerance = tolerance;
        self.update_settings();
    }

    /// Pass the current settings to a live Clarabel solver; one that
    /// refuses them is rebuilt at the next solve.
    fn update_settings(&mut self) {
        let settings = self.settings();
        if let Some(s) = self.solver.as_mut()
            && s.update_settings(settings).is_err()
        {
            self.solver = None;
        }
    }

    /// Solve the loaded subproblem.
    pub(crate) fn solve(&mut self) -> QpSolution {
        if let Some(r) = self.reduced.as_mut() {
            for (v, &k) in r.a_nz.iter_mut().zip(&r.take) {
                *v = self.a_nz[k];
            }
            for (v, &row) in r.b.iter_mut().zip(&r.rows) {
                *v = self.b[row];
            }
        }
        let (colptr, rowval, a_nz, b, cones) = match &self.reduced {
            Some(r) => (&r.colptr, &r.rowval, &r.a_nz, &r.b, &r.cones),
            None => (
                &self.a_pattern.colptr,
                &self.a_pattern.rowval,
                &self.a_nz,
                &self.b,
                &self.clarabel_cones,
            ),
        };
        if self.solver.is_none() {
            let p = CscMatrix::new(
                self.n,
                self.n,
                self.p_pattern.colptr.clone(),
                self.p_pattern.rowval.clone(),
                self.p_nz.clone(),
            );
            let a = CscMatrix::new(
                b.len(),
                self.n,
                colptr.clone(),
                rowval.clone(),
                a_nz.clone(),
            );
            match DefaultSolver::new(&p, &self.q, &a, b, cones, self.settings()) {
                Ok(s) => self.solver = Some(s),
                Err(e) => {
                    self.setup_error = Some(e);
                    return self.failed();
                }
            }
        } else if let Some(s) = self.solver.as_mut() {
            let ok = s.update_P(&self.p_nz).is_ok()
                && s.update_A(a_nz).is_ok()
                && s.update_q(&self.q).is_ok()
                && s.update_b(b).is_ok();
            if !ok {
                self.solver = None;
                return self.solve();
            }
        }
        let Some(s) = self.solver.as_mut() else {
            return self.failed();
        };
        s.solve();
        let sol = &s.solution;
        let status = match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => QpStatus::Solved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                QpStatus::Infeasible
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                QpStatus::Unbounded
            }
            _ => QpStatus::Failed,
        };
        let z = match &self.reduced {
            Some(r) => {
                let mut z = vec![0.0; self.b.len()];
                for (&row, &v) in r.rows.iter().zip(&sol.z) {
                    z[row] = v;
                }
                z
            }
            None => sol.z.clone(),
        };
        QpSolution {
            status,
            d: sol.x.clone(),
            z,
            iterations: s.info.iterations,
        }
    }

    /// Clarabel's refusal of the last set-up, if any (taken: reported once).
    pub(crate) fn take_setup_error(&mut self) -> Option<clarabel::solver::SolverError> {
        self.setup_error.take()
    }

    fn failed(&self) -> QpSolution {
        QpSolution {
            status: QpStatus::Failed,
            d: vec![0.0; self.n],
            z: vec![0.0; self.rows()],
            iterations: 0,
        }
    }

    /// The rows a subproblem solution `(d, z)` holds active: a row is
    /// active when its dual exceeds its slack (`s = b − A d`), the
    /// interior-point active-set indicator, which needs no threshold on
    /// either alone; a cone when its dual's `t` part exceeds the slack's
    /// distance from the boundary.
    pub(crate) fn active_set(&self, d: &[f64], z: &[f64]) -> ActiveSet {
        let ad = self.a_times(d);
        let slack: Vec<f64> = self.b.iter().zip(&ad).map(|(b, a)| b - a).collect();
        let rows = self.ineq_rows().map(|r| z[r] > slack[r].max(0.0)).collect();
        let cones = self
            .cone_blocks()
            .into_iter()
            .map(|blk| {
                let r0 = blk.start;
                let tail = blk.skip(1).map(|r| slack[r] * slack[r]).sum::<f64>();
                z[r0] > (slack[r0] - tail.sqrt()).max(0.0)
            })
            .collect();
        ActiveSet { rows, cones }
    }

    /// `g + Aᵀ z`: the NLP's Lagrangian gradient for objective gradient `g`.
    pub(crate) fn lagrangian_gradient(&self, gradient: &[f64], z: &[f64]) -> Vec<f64> {
        let mut g = gradient.to_vec();
        self.a_pattern.tr_mul_add(&self.a_nz, z, &mut g);
        g
    }

    /// `A d`.
    pub(crate) fn a_times(&self, d: &[f64]) -> Vec<f64> {
        let mut r = vec![0.0; self.rows()];
        self.a_pattern.mul_add(&self.a_nz, d, &mut r);
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `min ½|d|² + qᵀd` over `d ∈ R³` with `‖(d₀, d₁)‖ ≤ 1` (active:
    /// the unconstrained minimiser is `(2, 0, 1)`) and `|d₂| ≤ 10`
    /// (inactive); the second cone's index is 1.
    fn backend() -> QpBackend {
        let cones = vec![
            ConeInstance {
                rows: vec![vec![], vec![(0, 1.0)], vec![(1, 1.0)]],
                constants: vec![1.0, 0.0, 0.0],
            },
            ConeInstance {
                rows: vec![vec![], vec![(2, 1.0)]],
                constants: vec![10.0, 0.0],
            },
        ];
        let inf = [f64::INFINITY; 3];
        let mut qp = QpBackend::new(
            3,
            0,
            0,
            &[],
            &[],
            &inf.map(|v| -v),
            &inf,
            &cones,
            &[0, 1, 2],
            &[0, 1, 2],
            KktSolver::Qdldl,
            1e-10,
            false,
        );
        let y = [0.0; 3];
        qp.load(
            &[1.0; 3],
            &[-2.0, 0.0, -1.0],
            &[],
            &[],
            &y,
            &inf.map(|v| -v),
            &inf,
        );
        qp
    }

    /// Screening the inactive cone leaves the solution and the active
    /// cone's duals as they are, with zero duals on the screened rows; the
    /// rows and the cone blocks stay those of the full problem.
    #[test]
    fn screening_an_inactive_cone_leaves_the_solution() {
        let mut full = backend();
        let a = full.solve();
        let mut screened = backend();
        screened.set_screened(&[false, true]);
        let b = screened.solve();
        assert_eq!((a.status, b.status), (QpStatus::Solved, QpStatus::Solved));
        assert_eq!(b.z.len(), full.rows());
        assert_eq!(screened.cone_blocks(), full.cone_blocks());
        for (x, e) in b.d.iter().zip([1.0, 0.0, 1.0]) {
            assert!((x - e).abs() < 1e-8, "{:?}", b.d);
        }
        for (za, zb) in a.z.iter().zip(&b.z) {
            assert!((za - zb).abs() < 1e-7, "{:?} vs {:?}", a.z, b.z);
        }
        assert!(b.z[3..].iter().all(|&z| z == 0.0), "{:?}", b.z);
        // Put back, it is the full problem again.
        screened.set_screened(&[false, false]);
        let c = screened.solve();
        assert!(c.d.iter().zip(&a.d).all(|(x, y)| (x - y).abs() < 1e-12));
    }

    /// Screening the active cone gives the step that violates it (the
    /// caller's test for putting it back).
    #[test]
    fn screening_the_active_cone_drops_it() {
        let mut qp = backend();
        qp.set_screened(&[true, false]);
        let s = qp.solve();
        assert!((s.d[0] - 2.0).abs() < 1e-8, "{:?}", s.d);
        assert!(s.z[..3].iter().all(|&z| z == 0.0), "{:?}", s.z);
    }
}
