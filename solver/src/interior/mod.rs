//! The interior-point finish: a primal-dual interior-point method on the
//! NLP with the exact Lagrangian Hessian and an inertia correction, in the
//! monotone form of IPOPT (Wächter & Biegler, Math. Program. 106, 2006),
//! run from the point where the SQP stopped without converging.
//!
//! Why: the SQP's conic subproblem carries the objective's curvature only,
//! and where the dynamics' curvature matters (long torque-free maneuvers,
//! where the orbit rate's gyroscopic coupling acts over several radians; a
//! peak pinned by the end state, so that only the torque regulariser's
//! flat valley is left to converge) the SQP converges linearly and
//! stalls. The active-set Newton step ([`crate::newton`]) holds only the
//! cones the last subproblem held, and its steps cross the others; here
//! every inequality is in every step through its barrier, so no active
//! set has to be guessed.
//!
//! The problem is `min f s.t. c_E = 0, G ≤ 0, l ≤ y ≤ u`, where `G` holds
//! the inequality rows, each cone as the convex `‖v‖²/t − t ≤ 0` (whose
//! curvature is positive semidefinite, unlike `‖v‖² − t²`'s), and `−t ≤ 0`
//! for each cone whose `t` is not constant; slacks `s = −G > 0` with
//! multipliers `w`. The items are condensed (`Σ = w/s`), so each
//! iteration solves
//!
//! ```text
//! [ W + Σ_y + J_GᵀΣJ_G + ρJ_EᵀJ_E + δI   J_Eᵀ ] [ dy ]   [ r₁ + J_GᵀΣ r₃ + ρJ_Eᵀ r₂ ]
//! [ J_E                                  −εI  ] [ dλ ] = [ r₂ = −c_E             ]
//! ```
//!
//! with `r₁ = −(∇f + J_Eᵀλ + J_Gᵀw − μ/(y−l) + μ/(u−y))`, `r₃ = −G − μ/w`,
//! `W` the Lagrangian Hessian with the cones' curvature, `Σ_y` the bound
//! barrier's, `ρ J_EᵀJ_E` the augmented-Lagrangian term (the same
//! solution, and a quasi-definite matrix, as a factorisation without
//! pivoting needs, where `W` is positive definite on the null space of
//! `J_E`: Debreu's lemma) and `δ` the smallest shift of a geometric
//! sequence with the inertia of a minimum (`n` positive pivots). The step
//! is cut to the fraction-to-the-boundary length, then backtracked on the
//! augmented-Lagrangian merit of the barrier problem (with the step's
//! multipliers, so that its second-order change is the model's: full
//! steps are taken where an ℓ1 merit rejects them), with IPOPT's
//! second-order correction of the equality rows. The barrier parameter
//! falls superlinearly (`μ ← max(tol/10, min(μ/5, μ^1.5))`) each time the
//! barrier problem is solved to `10 μ`.

mod system;

use clarabel::qdldl::QDLDLFactorisation;

use crate::newton::quasi_definite_factor;
use crate::nlp::{ConeInstance, Evaluation, Nlp};
use crate::sqp::{Residuals, along};
use system::{Assembly, Item, Layout, assemble, item_gradients, items_values, solve_al};

/// First barrier parameter (scaled units) of a finish after a stall:
/// small enough that the barrier keeps the SQP's basin (IPOPT's 0.1 moved
/// pitch90_gg's 91-node stage to another local optimum), large enough that
/// the slacks of the held cones are not pinned to their boundary (1e-8 cut
/// the steps to 1e-7 on the torque-free family cases); 1e-4 and 1e-3
/// converge the same cases.
pub(crate) const MU_START: f64 = 1e-3;
/// First barrier parameter of the hand-over from a run converging
/// linearly near a solution: its point is close enough that the barrier
/// levels above this only cost iterations (the slacks keep [`PUSH`]); on
/// a peak held along an arc a higher first barrier moves the point along
/// the flat valley first, and the finish must bring it back.
pub(crate) const MU_START_NEAR: f64 = 1e-6;
/// The barrier problem is solved when its error is below this many `μ`.
const KAPPA_EPSILON: f64 = 10.0;
/// A stopped SQP run whose KKT residual is at most this is near a
/// solution: its residual is within the tolerance of the hand-over's
/// first barrier problem (`KAPPA_EPSILON × MU_START_NEAR`), so the finish
/// after its stop starts at that barrier first, then at [`MU_START`].
pub(crate) const NEAR_KKT: f64 = KAPPA_EPSILON * MU_START_NEAR;
/// Linear and superlinear decrease of `μ`.
const KAPPA_MU: f64 = 0.2;
const THETA_MU: f64 = 1.5;
/// Slacks and bound distances start at least this far inside (relative
/// to `max(1, |value|)`), as far as the first barrier's scale.
const PUSH: f64 = 1e-3;
/// Inertia correction: the first shift, its factor on the first
/// correction of a run and on later ones, the decrease of the kept shift
/// per iteration, and the range.
const SHIFT_FIRST: f64 = 1e-4;
const SHIFT_FIRST_INCREASE: f64 = 100.0;
const SHIFT_INCREASE: f64 = 8.0;
const SHIFT_DECREASE: f64 = 1.0 / 3.0;
const SHIFT_MIN: f64 = 1e-20;
const SHIFT_MAX: f64 = 1e10;
/// Dual regularisation `ε` of the equality rows in the factorisation
/// (refined away). Not smaller: eliminating such a row adds `J_EᵀJ_E/ε`
/// to its columns, whose rounding (about `u ‖J_E‖²/ε`) must stay below a
/// minimum's smallest reduced curvature for the sign test to see it
/// (docs/solver.md §6a).
const EPS_DUAL: f64 = 1e-7;
/// Dual regularisation of the inequality items' rows (refined away).
const EPS_ITEMS: f64 = 1e-9;
/// Augmented-Lagrangian weight `ρ`: its factor, the tries per step before
/// a shift, the largest (beyond it `ρ J_EᵀJ_E` swamps the rest in
/// rounding).
const RHO_INCREASE: f64 = 100.0;
const RHO_TRIES: usize = 2;
const RHO_MAX: f64 = 1e6;
/// Backtracking halvings, at most.
const BACKTRACKS: usize = 40;
/// Armijo constant.
const ARMIJO: f64 = 1e-4;
/// Multipliers are kept within this factor of `μ/s` (IPOPT's `κ_Σ`).
const KAPPA_SIGMA: f64 = 1e10;

/// A finish's point: converged, or the best of one that did not.
#[derive(Debug)]
pub(crate) struct Finish {
    /// The point.
    pub(crate) y: Vec<f64>,
    /// Multipliers of the constraint rows (equalities, then inequalities).
    pub(crate) lambda: Vec<f64>,
    /// The objective there (scaled).
    pub(crate) objective: f64,
    /// Its scaled KKT residuals (as the SQP measures them).
    pub(crate) residuals: Residuals,
    /// Interior-point iterations.
    pub(crate) iterations: usize,
}

/// Where the finish starts: the SQP's point and its rows' multipliers.
pub(crate) struct WarmStart<'a> {
    /// The point (scaled variables).
    pub(crate) y: &'a [f64],
    /// Multipliers of the constraint rows.
    pub(crate) lambda: &'a [f64],
    /// The first barrier parameter ([`MU_START`] or [`MU_START_NEAR`]).
    pub(crate) mu: f64,
}

/// The primal-dual iterate.
#[derive(Clone)]
struct Iterate {
    y: Vec<f64>,
    s: Vec<f64>,
    lambda: Vec<f64>,
    w: Vec<f64>,
    zl: Vec<f64>,
    zu: Vec<f64>,
}

/// A Newton direction and its lengths.
struct Direction {
    dy: Vec<f64>,
    dl: Vec<f64>,
    dw: Vec<f64>,
    ds: Vec<f64>,
    dzl: Vec<f64>,
    dzu: Vec<f64>,
}

/// The method's state on one NLP.
struct Finisher<'a, P: Nlp> {
    nlp: &'a mut P,
    layout: Layout,
    factor: QDLDLFactorisation<f64>,
    cones: Vec<ConeInstance>,
    lo: Vec<f64>,
    up: Vec<f64>,
    mu: f64,
    /// The last inertia correction and augmented-Lagrangian weight.
    shift: f64,
    rho: f64,
    /// The merit's penalty weight.
    nu: f64,
    /// The KKT matrix's stored values (unregularised) of the last solve.
    stored: Vec<f64>,
    it: Iterate,
    ev: Evaluation,
    /// `G` at the iterate and its gradients (computed once per point: the
    /// residuals, the right-hand side and every factorisation try read
    /// them).
    g: Vec<f64>,
    grads: Vec<Vec<(usize, f64)>>,
    /// The last direction's system, and the `ρ` it was solved with.
    system: Option<SystemData>,
    solved_rho: f64,
    /// The last step's length (for the log).
    alpha: f64,
    /// Whether a step after a shifted one starts from a third of that
    /// shift rather than unshifted (see [`Finisher::factorise_and_solve`]).
    keep_shift: bool,
}

/// Run the finish on `nlp` from `start` to the scaled KKT tolerance `tol`
/// in at most `max_iterations` iterations, while `go_on()`: `Ok` when it
/// converged, else what it spent and its iterate of smallest KKT residual.
/// A run that keeps its inertia shift and fails is repeated from `start`
/// with IPOPT's rule (every step tried unshifted first): each rule
/// converges cases the other does not.
pub(crate) fn finish<P: Nlp>(
    nlp: &mut P,
    start: &WarmStart<'_>,
    tol: f64,
    max_iterations: usize,
    verbose: bool,
    go_on: &dyn Fn() -> bool,
) -> Result<Finish, Unfinished> {
    let first = match attempt(nlp, start, (tol, max_iterations), verbose, go_on, true) {
        Ok(f) => return Ok(f),
        Err(u) => u,
    };
    if !go_on() {
        return Err(first);
    }
    if verbose {
        eprintln!("  ip: again, every step tried unshifted first");
    }
    match attempt(nlp, start, (tol, max_iterations), verbose, go_on, false) {
        Ok(mut f) => {
            f.iterations += first.spent;
            Ok(f)
        }
        Err(second) => Err(first.or(second)),
    }
}

/// A finish that did not converge: the iterations it spent and its
/// iterate of smallest KKT residual after its first step.
#[derive(Debug)]
pub(crate) struct Unfinished {
    /// Interior-point iterations spent.
    pub(crate) spent: usize,
    /// The iterate of smallest KKT residual after the start, if it took a
    /// step.
    pub(crate) best: Option<Finish>,
}

impl Unfinished {
    /// Two tries as one: their iterations, the better of their bests.
    pub(crate) fn or(self, other: Unfinished) -> Unfinished {
        let spent = self.spent + other.spent;
        let best = match (self.best, other.best) {
            (Some(a), Some(b)) if b.residuals.max() < a.residuals.max() => Some(b),
            (Some(a), _) => Some(a),
            (None, b) => b,
        };
        Unfinished { spent, best }
    }
}

/// One run of the finish with the shift rule `keep_shift`: the converged
/// finish, or what it spent and its best iterate.
fn attempt<P: Nlp>(
    nlp: &mut P,
    start: &WarmStart<'_>,
    (tol, max_iterations): (f64, usize),
    verbose: bool,
    go_on: &dyn Fn() -> bool,
    keep_shift: bool,
) -> Result<Finish, Unfinished> {
    let Some(mut f) = Finisher::new(nlp, start) else {
        return Err(Unfinished {
            spent: 0,
            best: None,
        });
    };
    f.keep_shift = keep_shift;
    let mut best: Option<Finish> = None;
    let mut spent = max_iterations;
    for iteration in 0..max_iterations {
        let grad_l = f.lagrangian_gradient();
        let residuals = f.residuals(&grad_l, 0.0);
        if verbose {
            eprintln!(
                "  ip {iteration:3} {:14.7e} stat {:.2e} feas {:.2e} comp {:.2e} mu {:.0e} shift {:.0e} alpha {:.1e}",
                f.ev.objective,
                residuals.stationarity,
                residuals.feasibility,
                residuals.complementarity,
                f.mu,
                f.shift,
                f.alpha
            );
        }
        if residuals.max() <= tol {
            return Ok(f.snapshot(residuals, iteration));
        }
        if iteration > 0
            && best
                .as_ref()
                .is_none_or(|b| residuals.max() < b.residuals.max())
        {
            best = Some(f.snapshot(residuals, iteration));
        }
        if !go_on() {
            spent = iteration;
            break;
        }
        f.lower_barrier(&grad_l, tol);
        let Some(dir) = f.direction(&grad_l) else {
            if verbose {
                eprintln!(
                    "  ip: no direction (no shift up to {SHIFT_MAX:e} gave an accurate solve)"
                );
            }
            spent = iteration;
            break;
        };
        if f.step(&dir).is_none() {
            if verbose {
                eprintln!("  ip: line search failed");
            }
            spent = iteration;
            break;
        }
    }
    Err(Unfinished { spent, best })
}

impl<'a, P: Nlp> Finisher<'a, P> {
    /// The start: the SQP's point pushed inside its bounds, the slacks
    /// inside theirs, the bound and cone multipliers on the first
    /// barrier's central path (`w = μ/s`), the rows' multipliers the
    /// SQP's. (Its subproblem's cone multipliers with `μ = 1e-8` converged
    /// on fewer of the stalled family cases.)
    fn new(nlp: &'a mut P, start: &WarmStart<'_>) -> Option<Self> {
        let dims = nlp.dims();
        let (n, m_eq) = (dims.n, dims.m_eq);
        let (lo, up) = (nlp.lower().to_vec(), nlp.upper().to_vec());
        let mut y = start.y.to_vec();
        for i in 0..n {
            let (l, u) = (lo[i], up[i]);
            let width = if l.is_finite() && u.is_finite() {
                0.5 * (u - l)
            } else {
                f64::INFINITY
            };
            if l.is_finite() {
                y[i] = y[i].max(l + (PUSH * l.abs().max(1.0)).min(width));
            }
            if u.is_finite() {
                y[i] = y[i].min(u - (PUSH * u.abs().max(1.0)).min(width));
            }
        }
        let ev = nlp.evaluate(&y, true);
        if !ev.is_finite() {
            return None;
        }
        let cones = nlp.cones().to_vec();
        if cones
            .iter()
            .any(|c| !c.rows[0].is_empty() && c.values(&y).0[0] <= 0.0)
        {
            // A cone at its tip: its convex form needs t > 0.
            return None;
        }
        let layout = Layout::new(&*nlp, &ev, &y);
        let factor = quasi_definite_factor(&layout.pattern, n)?;
        let g = items_values(&layout, &cones, &ev, &y);
        let grads = item_gradients(&*nlp, &layout.items, &ev, &y, &layout.columns);
        let mu = start.mu;
        let s: Vec<f64> = g
            .iter()
            .map(|gi| (-gi).max(PUSH * gi.abs().max(1.0)))
            .collect();
        let w = s
            .iter()
            .zip(&layout.items)
            .map(|(si, item)| {
                let warm = match *item {
                    Item::Row(i) => start.lambda.get(m_eq + i).copied().unwrap_or(0.0),
                    Item::Cone(_) | Item::Tip(_) => 0.0,
                };
                warm.max(mu / si)
            })
            .collect();
        let barrier = |b: &[f64], gap: &dyn Fn(usize) -> f64| -> Vec<f64> {
            (0..n)
                .map(|i| if b[i].is_finite() { mu / gap(i) } else { 0.0 })
                .collect()
        };
        let zl = barrier(&lo, &|i| y[i] - lo[i]);
        let zu = barrier(&up, &|i| up[i] - y[i]);
        let it = Iterate {
            lambda: start.lambda.get(..m_eq)?.to_vec(),
            y,
            s,
            w,
            zl,
            zu,
        };
        let nnz = layout.pattern.nnz();
        Some(Self {
            nlp,
            layout,
            factor,
            cones,
            lo,
            up,
            mu,
            shift: 0.0,
            keep_shift: true,
            rho: 1.0,
            nu: 1.0,
            stored: vec![0.0; nnz],
            it,
            ev,
            g,
            grads,
            system: None,
            solved_rho: 1.0,
            alpha: 0.0,
        })
    }

    /// The multipliers of the NLP's inequality rows (`w` of their items).
    fn row_multipliers(&self) -> Vec<f64> {
        let mut w_rows = vec![0.0; self.layout.m_ineq];
        for (q, item) in self.layout.items.iter().enumerate() {
            if let Item::Row(i) = *item {
                w_rows[i] = self.it.w[q];
            }
        }
        w_rows
    }

    /// The iterate as a result (at convergence, or the best so far of a
    /// run that goes on).
    fn snapshot(&self, residuals: Residuals, iterations: usize) -> Finish {
        let mut lambda = self.it.lambda.clone();
        lambda.extend(self.row_multipliers());
        Finish {
            y: self.it.y.clone(),
            lambda,
            objective: self.ev.objective,
            residuals,
            iterations,
        }
    }

    /// `∇f + J_Eᵀλ + J_Gᵀw − z_L + z_U` at the iterate.
    fn lagrangian_gradient(&self) -> Vec<f64> {
        let (layout, it, ev) = (&self.layout, &self.it, &self.ev);
        let mut r = ev.gradient.clone();
        for (q, (&item, grad)) in layout.items.iter().zip(&self.grads).enumerate() {
            if let Item::Row(_) = item {
                continue;
            }
            for &(c, v) in grad {
                r[c] += it.w[q] * v;
            }
        }
        let w_rows = self.row_multipliers();
        let (jr, jc) = self.nlp.jacobian_pattern();
        for (k, (&row, &c)) in jr.iter().zip(jc).enumerate() {
            let m = if row < layout.m_eq {
                it.lambda[row]
            } else {
                w_rows[row - layout.m_eq]
            };
            r[c] += m * ev.jacobian[k];
        }
        for (i, ri) in r.iter_mut().enumerate() {
            *ri += it.zu[i] - it.zl[i];
        }
        r
    }

    /// The residuals of the barrier problem at `mu` (`mu = 0`: of the
    /// NLP), scaled as the SQP scales its own (by `max(‖z‖∞, 100)/100`).
    fn residuals(&self, grad_l: &[f64], mu: f64) -> Residuals {
        let (it, lo, up) = (&self.it, &self.lo, &self.up);
        let sd = it
            .lambda
            .iter()
            .chain(&it.w)
            .chain(&it.zl)
            .chain(&it.zu)
            .fold(100.0f64, |a, v| a.max(v.abs()))
            / 100.0;
        let mut feas = inf_norm(&self.ev.constraints[..self.layout.m_eq]);
        for gi in &self.g {
            feas = feas.max(gi.max(0.0));
        }
        let mut comp: f64 = 0.0;
        for (s, w) in it.s.iter().zip(&it.w) {
            comp = comp.max((s * w - mu).abs());
        }
        for i in 0..it.y.len() {
            if lo[i].is_finite() {
                comp = comp.max(((it.y[i] - lo[i]) * it.zl[i] - mu).abs());
            }
            if up[i].is_finite() {
                comp = comp.max(((up[i] - it.y[i]) * it.zu[i] - mu).abs());
            }
        }
        Residuals {
            feasibility: feas,
            stationarity: inf_norm(grad_l) / sd,
            complementarity: comp / sd,
        }
    }

    /// Lower `μ` as often as the barrier problem is solved to `10 μ`.
    fn lower_barrier(&mut self, grad_l: &[f64], tol: f64) {
        while self.mu > tol / 10.0
            && self.residuals(grad_l, self.mu).max() <= KAPPA_EPSILON * self.mu
        {
            self.mu = (tol / 10.0).max((KAPPA_MU * self.mu).min(self.mu.powf(THETA_MU)));
        }
    }

    /// The Newton direction: the condensed system, factorised with the
    /// smallest `ρ` and then shift `δ` that give the inertia of a minimum.
    fn direction(&mut self, grad_l: &[f64]) -> Option<Direction> {
        let (n, m_eq) = (self.layout.n, self.layout.m_eq);
        let mu = self.mu;
        let mut lam_all = self.it.lambda.clone();
        lam_all.extend(self.row_multipliers());
        let hess = self.nlp.exact_hessian(&self.it.y, &lam_all);
        let it = &self.it;
        let (lo, up) = (&self.lo, &self.up);
        let gap_l = |i: usize| it.y[i] - lo[i];
        let gap_u = |i: usize| up[i] - it.y[i];
        let sigma: Vec<f64> = (0..n)
            .map(|i| {
                let l = if lo[i].is_finite() {
                    it.zl[i] / gap_l(i)
                } else {
                    0.0
                };
                let u = if up[i].is_finite() {
                    it.zu[i] / gap_u(i)
                } else {
                    0.0
                };
                l + u
            })
            .collect();
        let forms = ItemForms::new(&it.s, &it.w);
        let grads = &self.grads;
        let r3: Vec<f64> = (0..grads.len())
            .map(|q| -self.g[q] - mu / it.w[q])
            .collect();
        let mut rhs = vec![0.0; n + m_eq + grads.len()];
        for i in 0..n {
            let mut r = grad_l[i] + it.zl[i] - it.zu[i];
            if lo[i].is_finite() {
                r -= mu / gap_l(i);
            }
            if up[i].is_finite() {
                r += mu / gap_u(i);
            }
            rhs[i] = -r;
        }
        for r in 0..m_eq {
            rhs[n + r] = -self.ev.constraints[r];
        }
        for (q, grad) in grads.iter().enumerate() {
            for &(c, v) in grad {
                rhs[c] += v * forms.weight[q] * r3[q];
            }
            rhs[n + m_eq + q] = forms.row[q] * r3[q];
        }
        let x = self.factorise_and_solve(&hess, &sigma, &forms, &rhs)?;
        let sys = SystemData { rhs, forms, r3 };
        let dw = sys.item_steps(&self.grads, &x, n + m_eq);
        let dir = self.completed(x[..n].to_vec(), x[n..n + m_eq].to_vec(), dw);
        // A second-order correction solves the same system for another
        // right-hand side.
        self.system = Some(sys);
        Some(dir)
    }

    /// Factorise the condensed matrix unshifted with the kept `ρ` (then up
    /// to [`RHO_TRIES`] hundredfold larger ones), then with growing shifts
    /// `δ`; solve for `rhs`, keeping the accepted `ρ` (when unshifted) and
    /// `δ`. With `keep_shift`, after a shifted step, the shifts start at a
    /// third of its shift, and only when none gives an accurate solve is
    /// the unshifted matrix tried (an unshifted matrix that passes the
    /// inertia test only at a large `ρ` gave steps cut to 1e-4 in flat
    /// valleys).
    fn factorise_and_solve(
        &mut self,
        hess: &[f64],
        sigma: &[f64],
        forms: &ItemForms,
        rhs: &[f64],
    ) -> Option<Vec<f64>> {
        if self.keep_shift && self.shift > 0.0 {
            // The last step needed a shift: start just below it.
            let from = (self.shift * SHIFT_DECREASE).max(SHIFT_MIN);
            if let Some(x) = self.shifted_solve(hess, sigma, forms, rhs, from, true) {
                return Some(x);
            }
            // Those shifts failed: the same ones would again.
            return self.shifted_solve(hess, sigma, forms, rhs, 0.0, false);
        }
        self.shifted_solve(hess, sigma, forms, rhs, 0.0, true)
    }

    /// [`Self::factorise_and_solve`]'s sequence from `from` (`0` for the
    /// unshifted start with its `ρ` tries), going on to shifted matrices
    /// only when `shifts`.
    fn shifted_solve(
        &mut self,
        hess: &[f64],
        sigma: &[f64],
        forms: &ItemForms,
        rhs: &[f64],
        from: f64,
        shifts: bool,
    ) -> Option<Vec<f64>> {
        let (n, m_eq) = (self.layout.n, self.layout.m_eq);
        let positions: Vec<usize> = (0..self.layout.pattern.nnz()).collect();
        let mut trip = Vec::with_capacity(self.layout.pattern.map.len());
        let (mut delta, mut rho, mut rho_tries) = (from, self.rho, 0);
        let mut tries = usize::from(from > 0.0);
        while delta <= SHIFT_MAX {
            let diag: Vec<f64> = sigma.iter().map(|s| s + delta).collect();
            let a = Assembly {
                hess,
                diag: &diag,
                item_weight: &forms.weight,
                item_row: &forms.row,
                item_dual: &forms.dual,
                w: &self.it.w,
                rho,
                eq_rows: &self.layout.eq_rows,
                grads: &self.grads,
            };
            trip.clear();
            let items = (&self.layout.items[..], &self.layout.columns, n, m_eq);
            assemble(&*self.nlp, items, &self.ev, &self.it.y, &a, |_, _, v| {
                trip.push(v)
            });
            self.layout.pattern.fill(&trip, &mut self.stored);
            let mut reg = self.stored.clone();
            for r in 0..m_eq + forms.row.len() {
                reg[self.layout.diagonal[n + r]] -= if r < m_eq { EPS_DUAL } else { EPS_ITEMS };
            }
            self.factor.update_values(&positions, &reg);
            let minimum = self.factor.refactor().is_ok()
                && self.factor.regularize_count() == 0
                && self.factor.positive_inertia() == n;
            if minimum {
                let sys = (&self.layout, &self.stored[..], rho);
                if let Some(x) = solve_al(&mut self.factor, sys, &*self.nlp, &self.ev, rhs) {
                    self.shift = delta;
                    if delta == 0.0 {
                        self.rho = rho;
                    }
                    self.solved_rho = rho;
                    return Some(x);
                }
            }
            if delta == 0.0 && rho_tries < RHO_TRIES && rho * RHO_INCREASE <= RHO_MAX {
                rho *= RHO_INCREASE;
                rho_tries += 1;
                continue;
            }
            if !shifts {
                return None;
            }
            rho = self.rho;
            delta = match (tries, self.shift > 0.0) {
                (0, true) => (self.shift * SHIFT_DECREASE).max(SHIFT_MIN),
                (0, false) => SHIFT_FIRST,
                (_, true) => delta * SHIFT_INCREASE,
                (_, false) => delta * SHIFT_FIRST_INCREASE,
            };
            tries += 1;
        }
        None
    }

    /// The slack and bound-multiplier parts of a direction `(dy, dλ, dw)`.
    fn completed(&self, dy: Vec<f64>, dl: Vec<f64>, dw: Vec<f64>) -> Direction {
        let (it, mu, n) = (&self.it, self.mu, self.layout.n);
        let ds = (0..it.s.len())
            .map(|q| (mu / it.w[q] - it.s[q]) - it.s[q] / it.w[q] * dw[q])
            .collect();
        let bound = |b: &[f64], z: &[f64], sign: f64| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    if b[i].is_finite() {
                        let gap = sign * (it.y[i] - b[i]);
                        mu / gap - z[i] - sign * z[i] / gap * dy[i]
                    } else {
                        0.0
                    }
                })
                .collect()
        };
        let dzl = bound(&self.lo, &it.zl, 1.0);
        let dzu = bound(&self.up, &it.zu, -1.0);
        Direction {
            dy,
            dl,
            dw,
            ds,
            dzl,
            dzu,
        }
    }

    /// The longest primal step in `(0, 1]` within the fraction `tau` of
    /// the distance to the slacks' and bounds' boundary.
    fn primal_limit(&self, dir: &Direction, tau: f64) -> f64 {
        let it = &self.it;
        let mut alpha = to_boundary(&it.s, &dir.ds, tau);
        for i in 0..it.y.len() {
            if self.lo[i].is_finite() && dir.dy[i] < 0.0 {
                alpha = alpha.min(-tau * (it.y[i] - self.lo[i]) / dir.dy[i]);
            }
            if self.up[i].is_finite() && dir.dy[i] > 0.0 {
                alpha = alpha.min(tau * (self.up[i] - it.y[i]) / dir.dy[i]);
            }
        }
        alpha
    }

    /// The barrier problem's augmented-Lagrangian merit at `(y, s)` (with
    /// evaluation `ev`, items `g`) for the multipliers `(λ̂, ŵ)`.
    fn merit(
        &self,
        ev: &Evaluation,
        g: &[f64],
        at: (&[f64], &[f64]),
        mult: (&[f64], &[f64]),
    ) -> f64 {
        let ((y, s), (lam, w)) = (at, mult);
        let (mu, nu) = (self.mu, self.nu);
        let mut phi = ev.objective;
        for (c, l) in ev.constraints[..self.layout.m_eq].iter().zip(lam) {
            phi += l * c + 0.5 * nu * c * c;
        }
        for ((gi, si), wq) in g.iter().zip(s).zip(w) {
            let r = gi + si;
            phi += wq * r + 0.5 * nu * r * r - mu * si.ln();
        }
        for i in 0..y.len() {
            if self.lo[i].is_finite() {
                phi -= mu * (y[i] - self.lo[i]).ln();
            }
            if self.up[i].is_finite() {
                phi -= mu * (self.up[i] - y[i]).ln();
            }
        }
        phi
    }

    /// The merit's directional derivative along `dir` (raising the penalty
    /// weight until it is a descent direction where the iterate is not
    /// feasible).
    fn slope(&mut self, dir: &Direction, mult: (&[f64], &[f64])) -> f64 {
        let (it, mu, m_eq) = (&self.it, self.mu, self.layout.m_eq);
        let c0 = &self.ev.constraints[..m_eq];
        let r0: Vec<f64> = self.g.iter().zip(&it.s).map(|(a, b)| a + b).collect();
        let sq: f64 = c0.iter().chain(&r0).map(|v| v * v).sum();
        let mut d: f64 = self
            .ev
            .gradient
            .iter()
            .zip(&dir.dy)
            .map(|(a, b)| a * b)
            .sum();
        for q in 0..it.s.len() {
            d -= mu / it.s[q] * dir.ds[q];
        }
        for i in 0..it.y.len() {
            if self.lo[i].is_finite() {
                d -= mu / (it.y[i] - self.lo[i]) * dir.dy[i];
            }
            if self.up[i].is_finite() {
                d += mu / (self.up[i] - it.y[i]) * dir.dy[i];
            }
        }
        d -= mult.0.iter().zip(c0).map(|(a, b)| a * b).sum::<f64>();
        d -= mult.1.iter().zip(&r0).map(|(a, b)| a * b).sum::<f64>();
        if sq > 0.0 && d - self.nu * sq > -1e-3 * d.abs() {
            self.nu = self.nu.max(2.0 * (d + 1e-12) / sq);
        }
        d - self.nu * sq
    }

    /// The point `α` along `dir`, with its evaluation and items, when
    /// finite.
    fn trial(&mut self, dir: &Direction, alpha: f64) -> Option<Trial> {
        let y = along(&self.it.y, &dir.dy, alpha);
        let s = along(&self.it.s, &dir.ds, alpha);
        let ev = self.nlp.evaluate(&y, false);
        if !(ev.objective.is_finite() && ev.constraints.iter().all(|v| v.is_finite())) {
            return None;
        }
        let g = items_values(&self.layout, &self.cones, &ev, &y);
        Some((y, s, ev, g))
    }

    /// IPOPT's second-order correction of a rejected step `α dir`: the
    /// same system with the equality rows' right-hand side
    /// `−(α c(y) + c(y + α d))`.
    fn second_order_correction(&mut self, alpha: f64, trial_c: &[f64]) -> Option<Direction> {
        let (n, m_eq) = (self.layout.n, self.layout.m_eq);
        let sys = self.system.as_ref()?;
        let mut rhs = sys.rhs.clone();
        for r in 0..m_eq {
            rhs[n + r] = -(alpha * self.ev.constraints[r] + trial_c[r]);
        }
        let system = (&self.layout, &self.stored[..], self.solved_rho);
        let x = solve_al(&mut self.factor, system, &*self.nlp, &self.ev, &rhs)?;
        let dw = self.system.as_ref()?.item_steps(&self.grads, &x, n + m_eq);
        Some(self.completed(x[..n].to_vec(), x[n..n + m_eq].to_vec(), dw))
    }

    /// The line search and the update: backtracking from the
    /// fraction-to-the-boundary step on the merit, a second-order
    /// correction of the first rejected trial; `None` when no step is
    /// accepted.
    fn step(&mut self, dir: &Direction) -> Option<()> {
        let tau = (1.0 - self.mu).max(0.99);
        let lam_hat: Vec<f64> = self
            .it
            .lambda
            .iter()
            .zip(&dir.dl)
            .map(|(a, b)| a + b)
            .collect();
        let w_hat: Vec<f64> = self.it.w.iter().zip(&dir.dw).map(|(a, b)| a + b).collect();
        let mult = (lam_hat.as_slice(), w_hat.as_slice());
        let slope = self.slope(dir, mult);
        let phi0 = self.merit(&self.ev, &self.g, (&self.it.y, &self.it.s), mult);
        let mut alpha = self.primal_limit(dir, tau);
        for attempt in 0..BACKTRACKS {
            let target = phi0 + ARMIJO * alpha * slope.min(0.0) + 1e-14 * phi0.abs();
            if let Some((y, s, ev, g)) = self.trial(dir, alpha) {
                if self.merit(&ev, &g, (&y, &s), mult) <= target {
                    self.update(dir, alpha, y, s);
                    return Some(());
                }
                if attempt == 0
                    && let Some(soc) = self.second_order_correction(alpha, &ev.constraints)
                    && self.primal_limit(&soc, tau) >= 1.0
                    && let Some((yc, sc, ec, gc)) = self.trial(&soc, 1.0)
                    && self.merit(&ec, &gc, (&yc, &sc), mult) <= target
                {
                    self.update(&soc, 1.0, yc, sc);
                    return Some(());
                }
            }
            alpha *= 0.5;
        }
        None
    }

    /// Move to `(y, s)` (step `alpha` along `dir`): the equality
    /// multipliers take the full step (they enter only the Hessian), the
    /// others the fraction-to-the-boundary one, kept within `κ_Σ` of
    /// `μ/s`.
    fn update(&mut self, dir: &Direction, alpha: f64, y: Vec<f64>, s: Vec<f64>) {
        self.alpha = alpha;
        let tau = (1.0 - self.mu).max(0.99);
        let it = &self.it;
        let alpha_dual = to_boundary(&it.w, &dir.dw, tau)
            .min(to_boundary(&it.zl, &dir.dzl, tau))
            .min(to_boundary(&it.zu, &dir.dzu, tau));
        let mu = self.mu;
        let safeguard = |v: f64, gap: f64| {
            let b = mu / gap;
            v.clamp(b / KAPPA_SIGMA, b * KAPPA_SIGMA)
        };
        let mut next = self.it.clone();
        for (l, d) in next.lambda.iter_mut().zip(&dir.dl) {
            *l += d;
        }
        for q in 0..next.w.len() {
            next.w[q] = safeguard(next.w[q] + alpha_dual * dir.dw[q], s[q]);
        }
        for i in 0..y.len() {
            if self.lo[i].is_finite() {
                next.zl[i] = safeguard(next.zl[i] + alpha_dual * dir.dzl[i], y[i] - self.lo[i]);
            }
            if self.up[i].is_finite() {
                next.zu[i] = safeguard(next.zu[i] + alpha_dual * dir.dzu[i], self.up[i] - y[i]);
            }
        }
        next.y = y;
        next.s = s;
        self.it = next;
        self.ev = self.nlp.evaluate(&self.it.y, true);
        self.g = items_values(&self.layout, &self.cones, &self.ev, &self.it.y);
        self.grads = item_gradients(
            &*self.nlp,
            &self.layout.items,
            &self.ev,
            &self.it.y,
            &self.layout.columns,
        );
    }
}

/// A trial point: `(y, s)`, its evaluation and its items `G`.
type Trial = (Vec<f64>, Vec<f64>, Evaluation, Vec<f64>);

/// What a second-order correction reuses of the last direction's system.
struct SystemData {
    rhs: Vec<f64>,
    forms: ItemForms,
    r3: Vec<f64>,
}

impl SystemData {
    /// The items' multiplier steps from a solution `x` (items' rows from
    /// `first`; `grads` the items' gradients): `Σ (∇Gᵀdy − r₃)` where
    /// condensed, the row's unknown `z'/(1 − ρD)` in row form.
    fn item_steps(&self, grads: &[Vec<(usize, f64)>], x: &[f64], first: usize) -> Vec<f64> {
        (0..grads.len())
            .map(|q| {
                if self.forms.row[q] > 0.0 {
                    x[first + q] / self.forms.row_scale[q]
                } else {
                    let gd: f64 = grads[q].iter().map(|&(c, v)| v * x[c]).sum();
                    self.forms.weight[q] * (gd - self.r3[q])
                }
            })
            .collect()
    }
}

/// How each item enters the system. An item with `Σ = w/s` above
/// [`ROW_FORM_SIGMA`] (near its bound at small `μ`) keeps its row,
/// `∇Gᵀdy − D dw = r₃` with `D = s/w`, augmented by `ρ_G ∇G ∇Gᵀ` (the row
/// added `ρ_G` times to the first block, its unknown scaled by `1 − ρ_G D`
/// to keep the matrix symmetric): condensing it would put `Σ` up to 1e10
/// in the primal block, whose pivots a factorisation without pivoting
/// then loses to rounding. The others are condensed.
struct ItemForms {
    weight: Vec<f64>,
    row: Vec<f64>,
    dual: Vec<f64>,
    /// `1 − ρ_G D` of row-form items (1 for the others).
    row_scale: Vec<f64>,
}

/// `Σ` above which an item keeps its row, and the row-form weight `ρ_G`
/// (`ρ_G D ≤ 0.1`).
const ROW_FORM_SIGMA: f64 = 10.0;
const ROW_FORM_RHO: f64 = 1.0;

impl ItemForms {
    fn new(s: &[f64], w: &[f64]) -> Self {
        let mut f = Self {
            weight: Vec::with_capacity(s.len()),
            row: Vec::with_capacity(s.len()),
            dual: Vec::with_capacity(s.len()),
            row_scale: Vec::with_capacity(s.len()),
        };
        for (si, wi) in s.iter().zip(w) {
            let sigma = wi / si;
            if sigma > ROW_FORM_SIGMA {
                let d = si / wi;
                let scale = 1.0 - ROW_FORM_RHO * d;
                f.weight.push(ROW_FORM_RHO);
                f.row.push(1.0);
                f.dual.push(-d / scale);
                f.row_scale.push(scale);
            } else {
                f.weight.push(sigma);
                f.row.push(0.0);
                f.dual.push(-1.0);
                f.row_scale.push(1.0);
            }
        }
        f
    }
}

/// The largest step in `(0, 1]` that keeps `x + α dx ≥ (1 − τ) x` for
/// the positive `x`.
fn to_boundary(x: &[f64], dx: &[f64], tau: f64) -> f64 {
    x.iter().zip(dx).fold(1.0f64, |alpha, (a, d)| {
        if *d < 0.0 {
            alpha.min(-tau * a / d)
        } else {
            alpha
        }
    })
}

/// `max |vᵢ|`.
fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nlp::testing::DenseNlp;

    /// `min ½|y|²` s.t. `y₁ + y₂ + y₃ = 3`, `‖(y₁, y₂)‖ ≤ 1`.
    fn on_a_disc() -> DenseNlp {
        let mut nlp = DenseNlp::new(vec![vec![1.0, 1.0, 1.0]], vec![3.0], 3);
        nlp.cones = vec![ConeInstance {
            rows: vec![vec![], vec![(0, 1.0)], vec![(1, 1.0)]],
            constants: vec![1.0, 0.0, 0.0],
        }];
        nlp
    }

    /// The start `(0, 0, 3)` with a zero multiplier.
    const START: WarmStart<'static> = WarmStart {
        y: &[0.0, 0.0, 3.0],
        lambda: &[0.0],
        mu: MU_START,
    };

    /// The cone is active (the unconstrained minimum (1, 1, 1) is outside
    /// it), and by symmetry the minimum is `(1/√2, 1/√2, 3 − √2)`.
    #[test]
    fn the_finish_converges_to_a_known_minimum_on_an_active_cone() {
        let mut nlp = on_a_disc();
        let f = finish(&mut nlp, &START, 1e-9, 100, false, &|| true).expect("converged");
        let a = std::f64::consts::FRAC_1_SQRT_2;
        for (got, want) in f.y.iter().zip([a, a, 3.0 - 2.0 * a]) {
            assert!((got - want).abs() < 1e-7, "{:?}", f.y);
        }
        // The equality multiplier: ∇(½|y|²) + λ ∇(Σy) = 0 on y₃ (free of
        // the cone), so λ = −y₃.
        assert!(
            (f.lambda[0] + (3.0 - 2.0 * a)).abs() < 1e-6,
            "{:?}",
            f.lambda
        );
        assert!(f.residuals.max() <= 1e-9);
    }

    /// From near the minimum and the hand-over's smaller first barrier
    /// parameter, the same minimum, in no more iterations than from the
    /// stall's.
    #[test]
    fn the_hand_over_start_reaches_the_same_minimum_from_near_it() {
        let a = std::f64::consts::FRAC_1_SQRT_2;
        let y = [0.7, 0.7, 1.6];
        let near = |mu| WarmStart {
            y: &y,
            lambda: &[-1.6],
            mu,
        };
        let from_stall = finish(&mut on_a_disc(), &near(MU_START), 1e-9, 100, false, &|| {
            true
        })
        .expect("converged from the stall's barrier parameter");
        let from_near = finish(
            &mut on_a_disc(),
            &near(MU_START_NEAR),
            1e-9,
            100,
            false,
            &|| true,
        )
        .expect("converged from the hand-over's barrier parameter");
        for (got, want) in from_near.y.iter().zip([a, a, 3.0 - 2.0 * a]) {
            assert!((got - want).abs() < 1e-7, "{:?}", from_near.y);
        }
        assert!(
            from_near.iterations <= from_stall.iterations,
            "{} against {}",
            from_near.iterations,
            from_stall.iterations
        );
    }

    /// A finish cut short returns its best iterate, nearer the minimum
    /// than its start, with the iterations of both its tries.
    #[test]
    fn a_finish_cut_short_returns_its_best_iterate() {
        let mut nlp = on_a_disc();
        let u = finish(&mut nlp, &START, 1e-9, 3, false, &|| true).expect_err("cut short");
        assert_eq!(u.spent, 6);
        let best = u.best.expect("a step was taken");
        let a = std::f64::consts::FRAC_1_SQRT_2;
        let distance = |y: &[f64]| {
            y.iter()
                .zip([a, a, 3.0 - 2.0 * a])
                .map(|(g, w)| (g - w).abs())
                .fold(0.0, f64::max)
        };
        assert!(distance(&best.y) < distance(START.y), "{:?}", best.y);
        assert!(best.residuals.max() > 1e-9);
    }

    /// A finish that is told to stop returns no point.
    #[test]
    fn the_finish_stops_when_asked() {
        let mut nlp = on_a_disc();
        let stopped = finish(&mut nlp, &START, 1e-9, 100, false, &|| false);
        assert!(stopped.is_err_and(|u| u.best.is_none() && u.spent == 0));
    }
}
