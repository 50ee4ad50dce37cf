//! The SQP loop: convexified exact-Hessian subproblems with exact cones,
//! an ℓ1 exact-penalty merit function with backtracking and second-order
//! corrections (least squares first, then by subproblem), and termination
//! on scaled KKT residuals.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::correction::{LeastSquaresCorrection, Step};
use crate::exact_curvature::ExactCurvature;
use crate::multipliers::EqualityFit;
use crate::newton::{NewtonFailure, NewtonSolver, NewtonStep};
use crate::presolve::Presolve;
use crate::problem::Derivatives;
use crate::qp::{KktSolver, QpBackend, QpStatus};
use crate::transcription::{ConeInstance, Evaluation, Transcription};

/// SQP settings: one flat struct with defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Tolerance on the scaled KKT residuals (feasibility, stationarity,
    /// complementarity).
    pub tolerance: f64,
    /// Iteration limit (subproblems solved).
    pub max_iterations: usize,
    /// Print the iteration log to stderr.
    pub verbose: bool,
    /// Clarabel's KKT factorisation.
    pub kkt_solver: KktSolver,
    /// Clarabel's iterative refinement of its KKT solves. Off, each
    /// interior-point iteration costs ≈ 30 % less (its triangular solves
    /// and mat-vecs are ≈ 29 % of a 40/8 ZPM solve) at the same
    /// interior-point iteration counts on most ZPM meshes (README).
    pub kkt_refinement: bool,
    /// Armijo constant η of the line search.
    pub armijo: f64,
    /// Smallest step length before the line search fails.
    pub min_step: f64,
    /// Smallest diagonal added to the convexified Hessian (scaled
    /// variables). It is multiplied by `damping_increase` after a step cut
    /// below one half (capped at 1e3) and divided by `damping_decrease`
    /// after a longer one, as in Levenberg–Marquardt.
    pub proximal: f64,
    /// Factor on the proximal weight after a cut step.
    pub damping_increase: f64,
    /// Divisor of the proximal weight after a long step.
    pub damping_decrease: f64,
    /// The second-order correction tried when the full step is rejected.
    pub second_order_correction: SecondOrderCorrection,
    /// Choose objective and row scales from the initial guess's derivatives.
    pub autoscale: bool,
    /// Start from least-squares multipliers (else zero). Only the
    /// Lagrangian and exact-curvature Hessians use multipliers before the
    /// first subproblem's duals replace them, so the objective-curvature
    /// model skips the fit (one sparse structure and factorisation: 2.3 ms
    /// of a 65 ms yaw 90° solve on 40 nodes and 8 segments).
    pub initial_multipliers: bool,
    /// While the last KKT residual is above 1e-4, solve subproblems to 0.1 %
    /// of it (within [0.1·tolerance, 1e-6]) instead of to 0.1·tolerance;
    /// convergence is only declared on a tightly solved subproblem.
    pub inexact_subproblems: bool,
    /// Which curvature the subproblem Hessian carries.
    pub hessian: HessianModel,
    /// Stop with [`Status::Stalled`] when no KKT residual of the last this
    /// many iterations is below half the one before them: for callers that
    /// have something better to do with a stalled run (a mesh ladder tries
    /// the next mesh). `None`: run to the iteration limit.
    pub stall_window: Option<usize>,
    /// Solve first on a coarser mesh and start from its solution (grid
    /// sequencing, [`crate::presolve`]). `None`: start from the guess.
    pub presolve: Option<Presolve>,
    /// Take active-set Newton steps ([`crate::newton`]) on the cones a
    /// subproblem with a KKT residual below this held, when it held no
    /// inequality or bound; back to the conic subproblem when a step
    /// fails, and after a failed step the next iteration is conic too.
    /// `None` (the default): conic subproblems only. Measured in the
    /// README: on the ZPM problems (1e-2) a third fewer iterations.
    pub newton_kkt: Option<f64>,
    /// Leave out of the subproblems the cones with a constant bound
    /// (`‖v‖ ≤ t`, `t` a constant) that sit well inside it at the initial
    /// guess (at most half the bound), and put them back once an iterate
    /// or a subproblem's step brings one near it (above 0.9 of the bound;
    /// a subproblem whose step did is solved again with them)
    /// ([`QpBackend::set_screened`]). A subproblem's step that leaves such
    /// a cone strictly inside is the full subproblem's step too, so the
    /// iterates are the same to the subproblems' accuracy, with smaller
    /// factorisations (the ZPM problems' `|σ| ≤ 1` cones are a quarter of
    /// the subproblem's rows).
    pub cone_screening: bool,
}

/// Tight subproblem tolerance relative to the SQP tolerance (0.01 cost
/// iterations on yaw 180°: Clarabel often stops at "almost solved").
const QP_TOL_FACTOR: f64 = 0.1;

/// Loosest interior-point tolerance of an inexact subproblem.
const INEXACT_QP_TOL_MAX: f64 = 1e-6;
/// Inexact subproblem tolerance relative to the last KKT residual. With
/// 1e-1 the subproblem error feeds the KKT residual back and the iteration
/// stalls (measured on the ZPM problems); 1e-2 costs iterations on yaw
/// 180°; 1e-3 saves interior-point iterations without costing SQP ones.
const INEXACT_QP_FACTOR: f64 = 1e-3;
/// Below this KKT residual every subproblem is solved tightly: inexact
/// multipliers near the solution made Bryson–Denham stall at 1e-6.
const INEXACT_KKT_MIN: f64 = 1e-4;

/// A cone with a constant bound `t` is left out of the subproblems when
/// `‖v‖ ≤ SCREEN_FRACTION · t` at the initial guess
/// ([`Settings::cone_screening`]) ...
const SCREEN_FRACTION: f64 = 0.5;
/// ... until an iterate or a subproblem's step reaches
/// `‖v‖ > RELEASE_FRACTION · t` on one of them; then every screened cone
/// above `SCREEN_FRACTION · t` there is put back, so that its neighbours,
/// on their way up too, do not each cost a rebuild.
const RELEASE_FRACTION: f64 = 0.9;

/// Least-squares corrections of a Newton step, at most: each one from
/// the point the last reached, with the same factors (a simplified Newton
/// iteration on the constraints). One leaves most of the defects' curvature
/// on the ZPM problems (roll 90° on 40 nodes and 8 segments: violation
/// 1.1e-6 → 7e-8, and the merit rejects the step); three remove it (2.5e-5
/// → 1.2e-7 → 6.6e-10); five took as many iterations as three.
const NEWTON_CORRECTIONS: usize = 3;

/// A taken Newton step has stalled when the violation it leaves is above
/// the tolerance, at least this share of it on cones it did not hold, and
/// no smaller than the violation before it: those cones are not in its
/// system, so more Newton steps cannot remove it, and the next iteration
/// is a conic subproblem, which holds them. Without this, yaw 90° on 60
/// nodes and 12 segments took two Newton steps (of 1e-6 and 4e-11) at a
/// violation of 6.4e-8 on a cone a step had released, then the conic
/// iteration that converged (17 iterations; 15 with it). The 24 solves of
/// the README's family: 549 → 541 iterations; `reproduce`'s studies 1304
/// → 1290. Also stopping a step that cut the violation less than tenfold
/// saved more on the family (536) but misfired where the next Newton step
/// would have finished (yaw 180° gg 80/16: 8 → 19 iterations).
const NEWTON_STALL_SHARE: f64 = 0.5;

/// The curvature in the subproblem Hessian (always convexified per node
/// block by eigenvalue clipping).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HessianModel {
    /// The exact Lagrangian Hessian: objective and constraint curvature.
    #[default]
    Lagrangian,
    /// The objective's curvature only (a Gauss–Newton-like model). Node
    /// clipping adds the full magnitude of every node's indefinite
    /// constraint curvature, which can far exceed the small curvature that
    /// survives in the reduced space; where that happens this model
    /// converges much faster.
    Objective,
    /// The exact Lagrangian Hessian with the curvature of the cones the
    /// last subproblem held, those cones linearised
    /// ([`crate::exact_curvature`]): in iterations where that Hessian is
    /// positive definite on the null space of the equality Jacobian; the
    /// objective's curvature in the others.
    Exact,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            tolerance: 1e-8,
            max_iterations: 200,
            verbose: false,
            kkt_solver: KktSolver::Qdldl,
            kkt_refinement: true,
            armijo: 1e-4,
            min_step: 1e-10,
            // Well above Clarabel's static regularisation (1e-8), so that the
            // subproblem's curvature, not the regularisation, sets its KKT
            // solves: at 1e-8 the flat subproblems near a ZPM solution often
            // ended "almost solved" with poor steps (see the README).
            proximal: 1e-6,
            // Chosen on the ZPM problem set (×3/÷1.5 beat ×10/÷3, ×4/÷2 and
            // ×10/÷10 on yaw 90° with 1 and 8 segments, roll 90°, yaw 180°).
            damping_increase: 3.0,
            damping_decrease: 1.5,
            second_order_correction: SecondOrderCorrection::default(),
            autoscale: true,
            initial_multipliers: true,
            inexact_subproblems: true,
            hessian: HessianModel::default(),
            stall_window: None,
            presolve: None,
            newton_kkt: None,
            cone_screening: true,
        }
    }
}

/// The second-order correction of a rejected full step (the Maratos
/// effect): the constraints re-linearised at `y + d` with the Jacobian at `y`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SecondOrderCorrection {
    /// The least-squares correction over the subproblem's active rows (one
    /// sparse factorisation, [`crate::correction`]); if the merit function
    /// rejects it too, the corrected subproblem.
    #[default]
    LeastSquares,
    /// The corrected subproblem only (an interior-point solve).
    Subproblem,
    /// None.
    Off,
}

/// How an SQP run ended: numerical outcomes are statuses, never errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// KKT residuals below tolerance.
    Converged,
    /// Iteration limit reached.
    IterationLimit,
    /// The KKT residual did not halve over [`Settings::stall_window`]
    /// iterations.
    Stalled,
    /// No acceptable step along the search direction.
    LineSearchFailed,
    /// A subproblem was proven infeasible: the problem is likely infeasible.
    SubproblemInfeasible,
    /// The subproblem solver failed, or the functions returned non-finite values.
    NumericalError,
}

impl Status {
    /// Lower-case name for logs and files.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::IterationLimit => "iteration-limit",
            Status::Stalled => "stalled",
            Status::LineSearchFailed => "line-search-failed",
            Status::SubproblemInfeasible => "subproblem-infeasible",
            Status::NumericalError => "numerical-error",
        }
    }
}

/// Scaled KKT residuals at the returned point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Residuals {
    /// Largest constraint violation (equalities, inequalities, bounds, cones).
    pub feasibility: f64,
    /// `‖∇f + Aᵀz‖∞ / s_d`.
    pub stationarity: f64,
    /// Largest `|zᵢ sᵢ|` (and `zᵀs` per cone) `/ s_d`.
    pub complementarity: f64,
}

impl Residuals {
    /// The largest of the three.
    pub fn max(&self) -> f64 {
        self.feasibility
            .max(self.stationarity)
            .max(self.complementarity)
    }
}

/// One line of the iteration log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationLog {
    /// Iteration (1-based).
    pub iteration: usize,
    /// Objective (scaled) at the start of the iteration.
    pub objective: f64,
    /// `‖c‖∞` (scaled).
    pub constraint_violation: f64,
    /// Largest KKT residual.
    pub kkt: f64,
    /// `‖d‖∞`.
    pub step_norm: f64,
    /// Accepted step length (1 for a second-order correction).
    pub step_length: f64,
    /// Interior-point iterations of the subproblem(s).
    pub qp_iterations: u32,
    /// Wall time of the iteration (ms).
    pub milliseconds: f64,
    /// The subproblem carried the exact curvature ([`HessianModel::Exact`]).
    pub exact_curvature: bool,
}

/// Where the time went (s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timing {
    /// Function values, gradients and Jacobians.
    pub derivatives: f64,
    /// Hessians and their convexification.
    pub hessian: f64,
    /// Subproblem assembly (values into the QP).
    pub assembly: f64,
    /// Subproblem solves.
    pub qp: f64,
    /// Line search function evaluations.
    pub line_search: f64,
    /// Active-set Newton steps ([`crate::newton`]): their Hessians,
    /// factorisations, solves and merit tests, taken or not.
    pub newton: f64,
    /// Everything.
    pub total: f64,
}

impl Timing {
    /// Add another run's times (a presolve's) to these.
    pub fn add(&mut self, other: &Timing) {
        self.derivatives += other.derivatives;
        self.hessian += other.hessian;
        self.assembly += other.assembly;
        self.qp += other.qp;
        self.line_search += other.line_search;
        self.newton += other.newton;
        self.total += other.total;
    }
}

/// Result of an SQP run.
#[derive(Debug, Clone)]
pub struct SqpResult {
    /// Outcome.
    pub status: Status,
    /// Subproblems solved.
    pub iterations: usize,
    /// Final point (scaled variables).
    pub y: Vec<f64>,
    /// Multipliers of the constraint rows (equalities, then inequalities).
    pub lambda: Vec<f64>,
    /// Objective (scaled).
    pub objective: f64,
    /// Residuals at `y`.
    pub residuals: Residuals,
    /// Log.
    pub log: Vec<IterationLog>,
    /// Timing.
    pub timing: Timing,
    /// Total interior-point iterations.
    pub qp_iterations: u64,
}

struct Merit {
    rho: f64,
}

impl Merit {
    /// The penalty for multipliers whose largest magnitude is `zmax`: kept
    /// while above 1.1 `zmax`, otherwise raised to 2 `zmax`.
    fn for_multipliers(&self, zmax: f64) -> Self {
        Self {
            rho: if self.rho < 1.1 * zmax {
                2.0 * zmax
            } else {
                self.rho
            },
        }
    }

    fn violation<D: Derivatives>(tr: &Transcription<'_, D>, c: &[f64], y: &[f64]) -> (f64, f64) {
        let mut l1 = 0.0;
        let mut linf: f64 = 0.0;
        for (r, v) in c.iter().enumerate() {
            let viol = if r < tr.m_eq { v.abs() } else { v.max(0.0) };
            l1 += viol;
            linf = linf.max(viol);
        }
        for i in 0..y.len() {
            let viol = (tr.lower[i] - y[i]).max(y[i] - tr.upper[i]).max(0.0);
            l1 += viol;
            linf = linf.max(viol);
        }
        for cone in &tr.cones {
            let (vals, norm) = cone.values(y);
            let viol = (norm - vals[0]).max(0.0);
            l1 += viol;
            linf = linf.max(viol);
        }
        (l1, linf)
    }

    fn value(&self, f: f64, viol_l1: f64) -> f64 {
        f + self.rho * viol_l1
    }

    /// The merit at `y` (function values only), with the objective and
    /// the largest violation there.
    fn at<D: Derivatives>(&self, tr: &mut Transcription<'_, D>, y: &[f64]) -> Trial {
        let ev = tr.evaluate(y, false);
        self.of(tr, &ev, y)
    }

    /// The merit at `y` from its evaluation `ev`.
    fn of<D: Derivatives>(&self, tr: &Transcription<'_, D>, ev: &Evaluation, y: &[f64]) -> Trial {
        let (viol, viol_inf) = Self::violation(tr, &ev.constraints, y);
        Trial {
            merit: self.value(ev.objective, viol),
            objective: ev.objective,
            viol_inf,
        }
    }
}

/// A trial point as the line search judges it.
struct Trial {
    /// Merit value.
    merit: f64,
    /// Objective.
    objective: f64,
    /// Largest constraint violation.
    viol_inf: f64,
}

/// The line search's acceptance test for a point on the search line (with
/// `target` its Armijo level) or a corrected point (judged as a full step).
struct Acceptance {
    /// Violation at the current point.
    viol_inf: f64,
    /// Objective at the current point.
    objective: f64,
    /// Directional derivative of the objective along the step.
    gd: f64,
    armijo: f64,
    /// Violations at or below this count as feasible.
    feasible: f64,
    /// Merit and objective changes at the level of rounding.
    noise: f64,
}

impl Acceptance {
    /// The test for a step from a point with violation `viol_inf`,
    /// objective `objective` and merit `phi0`, along which the objective's
    /// directional derivative is `gd`: rounding-level changes (1e-13 of the
    /// merit) are noise, points feasible to 0.1 × tolerance are judged by
    /// the objective.
    fn new(viol_inf: f64, objective: f64, gd: f64, phi0: f64, settings: &Settings) -> Self {
        Self {
            viol_inf,
            objective,
            gd,
            armijo: settings.armijo,
            feasible: 0.1 * settings.tolerance,
            noise: 1e-13 * phi0.abs().max(1.0),
        }
    }

    /// Sufficient merit decrease to `target`, or — feasible at both ends,
    /// where the ℓ1 sum of tiny residuals times the penalty can exceed the
    /// objective's decrease — a sufficient decrease of the objective alone,
    /// for step length `alpha`.
    fn accepts(&self, trial: &Trial, target: f64, alpha: f64) -> bool {
        let feasible_pair = self.viol_inf <= self.feasible && trial.viol_inf <= self.feasible;
        let objective_ok =
            trial.objective <= self.objective + self.armijo * alpha * self.gd.min(0.0) + self.noise;
        trial.merit.is_finite() && (trial.merit <= target || (feasible_pair && objective_ok))
    }
}

/// The rounding error of the constraint values at `y`, largest over the
/// rows: a row evaluated as a sum of `n` terms of sizes `|J_rk y_k|` (its
/// linearisation's terms) errs by up to `n ε Σ_k |J_rk y_k|`.
fn rounding_level<D: Derivatives>(tr: &Transcription<'_, D>, ev: &Evaluation, y: &[f64]) -> f64 {
    let rows = tr.m_eq + tr.m_ineq;
    let mut size = vec![0.0; rows];
    let mut terms = vec![0usize; rows];
    for ((&r, &c), j) in tr.jac_rows.iter().zip(&tr.jac_cols).zip(&ev.jacobian) {
        size[r] += (j * y[c]).abs();
        terms[r] += 1;
    }
    size.iter()
        .zip(&terms)
        .zip(&ev.constraints)
        .map(|((s, &n), c)| (n as f64 + 1.0) * f64::EPSILON * (s + c.abs()))
        .fold(0.0, f64::max)
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, x| a.max(x.abs()))
}

fn all_finite(ev: &Evaluation) -> bool {
    ev.objective.is_finite()
        && ev.constraints.iter().all(|v| v.is_finite())
        && ev.gradient.iter().all(|v| v.is_finite())
        && ev.jacobian.iter().all(|v| v.is_finite())
}

/// The elastic (ℓ1-relaxed) subproblem used when the linearisation is
/// inconsistent: slacks `v, w ≥ 0` on the equalities and `t ≥ 0` on the
/// inequalities, `min ½dᵀPd + gᵀd + ρ_e Σ(v + w + t)`; bounds and cones stay
/// exact. Its optimal slack sum is the least linearised violation.
struct Elastic {
    qp: QpBackend,
    n: usize,
    n_slack: usize,
    slack_jac: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl Elastic {
    fn new<D: Derivatives>(
        tr: &Transcription<'_, D>,
        p_rows: &[usize],
        p_cols: &[usize],
        kkt: KktSolver,
        tol: f64,
    ) -> Self {
        let n = tr.n;
        let n_slack = 2 * tr.m_eq + tr.m_ineq;
        let mut rows = tr.jac_rows.clone();
        let mut cols = tr.jac_cols.clone();
        let mut slack_jac = Vec::with_capacity(n_slack);
        for r in 0..tr.m_eq {
            rows.extend([r, r]);
            cols.extend([n + r, n + tr.m_eq + r]);
            slack_jac.extend([-1.0, 1.0]);
        }
        for i in 0..tr.m_ineq {
            rows.push(tr.m_eq + i);
            cols.push(n + 2 * tr.m_eq + i);
            slack_jac.push(-1.0);
        }
        let mut lower = tr.lower.clone();
        let mut upper = tr.upper.clone();
        lower.extend(std::iter::repeat_n(0.0, n_slack));
        upper.extend(std::iter::repeat_n(f64::INFINITY, n_slack));
        let mut hr = p_rows.to_vec();
        let mut hc = p_cols.to_vec();
        hr.extend(n..n + n_slack);
        hc.extend(n..n + n_slack);
        let qp = QpBackend::new(
            n + n_slack,
            tr.m_eq,
            tr.m_ineq,
            &rows,
            &cols,
            &lower,
            &upper,
            &tr.cones,
            &hr,
            &hc,
            kkt,
            tol,
            false,
        );
        Self {
            qp,
            n,
            n_slack,
            slack_jac,
            lower,
            upper,
        }
    }

    /// Solve at `y`; returns the step, the duals of the constraint rows and
    /// the least linearised ℓ1 violation.
    fn solve(
        &mut self,
        hess: &[f64],
        gradient: &[f64],
        ev: &Evaluation,
        y: &[f64],
        rho: f64,
        prox: f64,
    ) -> Option<(Vec<f64>, Vec<f64>, f64, u32)> {
        let mut h = hess.to_vec();
        h.extend(std::iter::repeat_n(prox, self.n_slack));
        let mut g = gradient.to_vec();
        g.extend(std::iter::repeat_n(rho, self.n_slack));
        let mut j = ev.jacobian.clone();
        j.extend_from_slice(&self.slack_jac);
        let mut ye = y.to_vec();
        ye.extend(std::iter::repeat_n(0.0, self.n_slack));
        self.qp
            .load(&h, &g, &j, &ev.constraints, &ye, &self.lower, &self.upper);
        let sol = self.qp.solve();
        if sol.status != QpStatus::Solved {
            return None;
        }
        let slack: f64 = sol.d[self.n..].iter().map(|v| v.max(0.0)).sum();
        Some((sol.d[..self.n].to_vec(), sol.z, slack, sol.iterations))
    }
}

/// Mutable state of one SQP run.
struct Run {
    start: Instant,
    timing: Timing,
    log: Vec<IterationLog>,
    residuals: Residuals,
    qp_iterations: u64,
}

impl Run {
    fn finish(
        self,
        status: Status,
        iterations: usize,
        y: Vec<f64>,
        lambda: Vec<f64>,
        objective: f64,
    ) -> SqpResult {
        let mut timing = self.timing;
        timing.total = self.start.elapsed().as_secs_f64();
        SqpResult {
            status,
            iterations,
            y,
            lambda,
            objective,
            residuals: self.residuals,
            log: self.log,
            timing,
            qp_iterations: self.qp_iterations,
        }
    }

    fn record(&mut self, entry: IterationLog, verbose: bool) {
        if verbose {
            print_log(&entry);
        }
        self.log.push(entry);
    }
}

/// Run SQP on a transcription from the scaled point `y0`.
pub fn solve<D: Derivatives>(
    tr: &mut Transcription<'_, D>,
    y0: Vec<f64>,
    settings: &Settings,
) -> SqpResult {
    let mut run = Run {
        start: Instant::now(),
        timing: Timing::default(),
        log: Vec::new(),
        residuals: Residuals::default(),
        qp_iterations: 0,
    };
    let mut y = y0;
    if settings.autoscale {
        tr.autoscale(&y);
    }
    let clock = Instant::now();
    let mut ev = tr.evaluate(&y, true);
    run.timing.derivatives += clock.elapsed().as_secs_f64();
    let mcon = tr.m_eq + tr.m_ineq;
    let qp_tol = (QP_TOL_FACTOR * settings.tolerance).clamp(1e-12, 1e-8);
    let mut exact_curvature =
        (settings.hessian == HessianModel::Exact).then(|| ExactCurvature::new(tr));
    // The subproblem backends: [0] on the transcription's Hessian pattern,
    // [1] on the exact-curvature one (`HessianModel::Exact`), whose KKT
    // factorisation costs about twice as much: kept apart so that the
    // iterations that fall back to the objective's curvature cost what
    // they do without it.
    let patterns: Vec<(&[usize], &[usize])> = std::iter::once((&tr.hess_rows, &tr.hess_cols))
        .chain(exact_curvature.as_ref().map(|ec| (&ec.rows, &ec.cols)))
        .map(|(r, c)| (r.as_slice(), c.as_slice()))
        .collect();
    let mut backends: Vec<QpBackend> = patterns
        .iter()
        .enumerate()
        .map(|(b, (p_rows, p_cols))| {
            let mut qp = QpBackend::new(
                tr.n,
                tr.m_eq,
                tr.m_ineq,
                &tr.jac_rows,
                &tr.jac_cols,
                &tr.lower,
                &tr.upper,
                &tr.cones,
                p_rows,
                p_cols,
                settings.kkt_solver,
                qp_tol,
                b == 1,
            );
            qp.set_refinement(settings.kkt_refinement);
            qp
        })
        .collect();
    // Each backend's diagonal triplets `(position, row)`, for the
    // least-squares correction's metric.
    let diagonals: Vec<Vec<(usize, usize)>> = patterns
        .iter()
        .map(|(rows, cols)| {
            (0..rows.len())
                .filter(|&k| rows[k] == cols[k])
                .map(|k| (k, rows[k]))
                .collect()
        })
        .collect();
    let mut elastic: Option<Elastic> = None;
    let mut correction = LeastSquaresCorrection::default();
    if settings.second_order_correction == SecondOrderCorrection::LeastSquares
        || settings.newton_kkt.is_some()
    {
        correction.prepare(tr);
    }
    let mut lambda = vec![0.0; mcon];
    // The least-squares fit of the equality multipliers, built at its first
    // use (`None` inside: the symbolic factorisation failed): the initial
    // multipliers, then the convergence test at the accepted point.
    let mut fit: Option<Option<EqualityFit>> = None;
    if settings.initial_multipliers
        && settings.hessian != HessianModel::Objective
        && let Some(l) = fit
            .get_or_insert_with(|| EqualityFit::new(tr))
            .as_ref()
            .and_then(|f| f.fit(&ev.jacobian, &ev.gradient))
    {
        lambda[..tr.m_eq].copy_from_slice(&l);
    }
    let mut merit = Merit { rho: 1.0 };
    let mut prox = settings.proximal;
    // The last iteration's KKT residual (drives the subproblem tolerance).
    let mut last_kkt = f64::INFINITY;
    // Consecutive restoration steps that reduced the ℓ1 violation by < 0.1 %.
    let mut restoration_stall = 0;
    // The last subproblem's full dual vector (constraint, bound and cone
    // rows), kept to test convergence at the point its step reached.
    let mut z_step: Option<Vec<f64>> = None;
    // The cones to hold in the next Newton step, with their multipliers.
    let mut newton_set: Option<(Vec<usize>, Vec<f64>)> = None;
    // The iteration of the last Newton step not taken, and whether the
    // next one follows a conic iteration.
    let mut newton_failed_at = 0usize;
    let mut newton_after_conic = false;
    // The subproblem Hessian's diagonal, the metric of the Newton step's
    // least-squares corrections.
    let mut newton_metric: Vec<f64> = Vec::new();
    let mut newton = NewtonSolver::new(settings.tolerance);
    if settings.newton_kkt.is_some() {
        newton.prepare(tr, &ev, &y);
    }
    // The cones the last subproblem held, with their multipliers (for
    // the exact curvature, `HessianModel::Exact`).
    let mut held_cones: Vec<(usize, f64)> = Vec::new();
    let mut exact_gate = ExactGate::default();
    let mut screening = Screening::new(tr, &y, settings.cone_screening);
    screening.apply(&mut backends);
    if settings.verbose {
        let k = screening.screened.iter().filter(|&&s| s).count();
        if k > 0 {
            eprintln!(
                "screened {k} of {} cones (constant bound, well inside it)",
                tr.cones.len()
            );
        }
        eprintln!(
            "{:>4} {:>14} {:>10} {:>10} {:>10} {:>9} {:>5} {:>9} {:>2}",
            "iter", "objective", "|c|inf", "kkt", "|d|inf", "alpha", "qp", "ms", "H"
        );
    }
    if !all_finite(&ev) {
        return run.finish(Status::NumericalError, 0, y, lambda, ev.objective);
    }

    'sqp: for iter in 1..=settings.max_iterations {
        if settings.stall_window.is_some_and(|w| stalled(&run.log, w)) {
            return run.finish(Status::Stalled, iter - 1, y, lambda, ev.objective);
        }
        let it_clock = Instant::now();
        let (viol_l1, viol_inf) = Merit::violation(tr, &ev.constraints, &y);
        run.residuals.feasibility = viol_inf;
        let released = screening.release(tr, &y);
        if released > 0 {
            screening.apply(&mut backends);
            if settings.verbose {
                eprintln!("     {released} screened cones put back (the iterate came near them)");
            }
        }

        // Subproblem at y with the current multiplier estimate; an unbounded
        // or failed subproblem is retried with more proximal weight, up to
        // three times.
        let lam_h: Vec<f64> = match settings.hessian {
            HessianModel::Lagrangian => lambda.clone(),
            HessianModel::Objective | HessianModel::Exact => vec![0.0; lambda.len()],
        };
        let mut q = ev.gradient.clone();
        // Inexact subproblems far from the solution: the interior-point
        // tolerance follows the last KKT residual, down to the final one.
        if settings.inexact_subproblems {
            let loose = if last_kkt >= INEXACT_KKT_MIN {
                (INEXACT_QP_FACTOR * last_kkt).clamp(qp_tol, INEXACT_QP_TOL_MAX)
            } else {
                qp_tol
            };
            for qp in &mut backends {
                qp.set_tolerance(loose);
            }
        }
        let mut qp_its = 0;
        let mut retries = 0;
        // The backend of this iteration's subproblem.
        let mut which;
        let (hess, sol) = loop {
            let clock = Instant::now();
            let exact = match exact_curvature.as_mut() {
                Some(ec) if exact_gate.open() => {
                    let c = ec.values(tr, &ev, &y, &lambda, &held_cones, prox);
                    exact_gate.tested(c.is_some());
                    c
                }
                _ => None,
            };
            let hess = match exact {
                Some(curvature) => {
                    which = 1;
                    for ((qi, g), s) in q
                        .iter_mut()
                        .zip(&ev.gradient)
                        .zip(&curvature.gradient_shift)
                    {
                        *qi = g + s;
                    }
                    curvature.hessian
                }
                None => {
                    which = 0;
                    q.copy_from_slice(&ev.gradient);
                    tr.hessian(&y, &lam_h, prox, true)
                }
            };
            if settings.newton_kkt.is_some() {
                newton_metric = diagonal(tr.n, &diagonals[which], &hess);
            }
            let qp = &mut backends[which];
            if which == 1 {
                let held: Vec<usize> = held_cones.iter().map(|&(j, _)| j).collect();
                qp.set_linearized(&held);
            }
            run.timing.hessian += clock.elapsed().as_secs_f64();
            let clock = Instant::now();
            qp.load(
                &hess,
                &q,
                &ev.jacobian,
                &ev.constraints,
                &y,
                &tr.lower,
                &tr.upper,
            );
            run.timing.assembly += clock.elapsed().as_secs_f64();
            // Convergence at the point the last step reached, with that
            // step's subproblem multipliers (equality ones refitted by least
            // squares): a KKT residual of the problem itself at (y, z), so
            // no further subproblem is needed to confirm it.
            if let Some(zs) = z_step.take()
                && let Some((kkt, zc)) =
                    converged_at_step(tr, &mut fit, qp, &ev, zs, viol_inf, settings)
            {
                run.residuals = kkt;
                let entry = IterationLog {
                    iteration: iter,
                    objective: ev.objective,
                    constraint_violation: viol_inf,
                    kkt: kkt.max(),
                    step_norm: 0.0,
                    step_length: 0.0,
                    qp_iterations: 0,
                    milliseconds: it_clock.elapsed().as_secs_f64() * 1e3,
                    exact_curvature: false,
                };
                run.record(entry, settings.verbose);
                lambda.copy_from_slice(&zc[..mcon]);
                return run.finish(Status::Converged, iter - 1, y, lambda, ev.objective);
            }
            // A subproblem solved alongside a Newton step, with its time.
            let mut solved_alongside = None;
            if retries == 0
                && let Some((held, mu)) = newton_set.take()
            {
                let clock = Instant::now();
                let mut attempt = || {
                    newton_iteration(
                        tr,
                        &mut newton,
                        &ev,
                        &y,
                        &lambda,
                        (&held, &mu),
                        (viol_l1, viol_inf),
                        &mut merit,
                        settings,
                        (&mut correction, &newton_metric),
                    )
                };
                let taken = if newton_after_conic {
                    // The first step after conic iterations often fails
                    // (the held set is still wrong): the subproblem is
                    // solved alongside it on this thread, and stopped if
                    // the step is taken.
                    let flag = Arc::new(AtomicBool::new(false));
                    qp.set_cancel(Some(Arc::clone(&flag)));
                    let (taken, newton_s, sol) = std::thread::scope(|scope| {
                        let step = scope.spawn(|| {
                            let clock = Instant::now();
                            let taken = attempt();
                            if taken.is_some() {
                                flag.store(true, Ordering::Relaxed);
                            }
                            (taken, clock.elapsed().as_secs_f64())
                        });
                        let sol = qp.solve();
                        match step.join() {
                            Ok((taken, newton_s)) => (taken, newton_s, sol),
                            Err(panic) => std::panic::resume_unwind(panic),
                        }
                    });
                    qp.set_cancel(None);
                    run.timing.newton += newton_s;
                    solved_alongside = Some((sol, clock.elapsed().as_secs_f64()));
                    taken
                } else {
                    let taken = attempt();
                    run.timing.newton += clock.elapsed().as_secs_f64();
                    taken
                };
                if taken.is_none() {
                    newton_failed_at = iter;
                }
                if let Some((y_new, step, held)) = taken {
                    // The stopped subproblem's interior-point iterations.
                    if let Some((sol, _)) = &solved_alongside {
                        run.qp_iterations += u64::from(sol.iterations);
                    }
                    run.record(
                        IterationLog {
                            iteration: iter,
                            objective: ev.objective,
                            constraint_violation: viol_inf,
                            kkt: f64::NAN,
                            step_norm: inf_norm(&step.d),
                            step_length: 1.0,
                            qp_iterations: 0,
                            milliseconds: it_clock.elapsed().as_secs_f64() * 1e3,
                            exact_curvature: false,
                        },
                        settings.verbose,
                    );
                    y = y_new;
                    lambda[..tr.m_eq].copy_from_slice(&step.lambda);
                    z_step = Some(newton_duals(qp, tr, &y, &step.lambda, &held, &step.mu));
                    newton_after_conic = false;
                    let clock = Instant::now();
                    ev = tr.evaluate(&y, true);
                    run.timing.derivatives += clock.elapsed().as_secs_f64();
                    if !all_finite(&ev) {
                        return run.finish(Status::NumericalError, iter, y, lambda, ev.objective);
                    }
                    // A Newton step that leaves the violation mostly on
                    // cones it does not hold, without reducing it, has
                    // stalled: the next iteration is conic.
                    let unheld = unheld_cone_violation(tr, &y, &held);
                    let (_, viol_new) = Merit::violation(tr, &ev.constraints, &y);
                    let stalled = newton_stalled(unheld, viol_new, viol_inf, settings.tolerance);
                    newton_set = (!stalled).then_some((held, step.mu));
                    continue 'sqp;
                }
            }
            let clock = Instant::now();
            let mut sol = match solved_alongside.take() {
                Some((sol, qp_s)) => {
                    run.timing.qp += qp_s;
                    sol
                }
                None => qp.solve(),
            };
            qp.exact_form_duals(&y, &mut sol.z);
            run.timing.qp += clock.elapsed().as_secs_f64();
            qp_its += sol.iterations;
            if sol.status == QpStatus::Solved {
                let reached: Vec<f64> = y.iter().zip(&sol.d).map(|(a, b)| a + b).collect();
                let released = screening.release(tr, &reached);
                if released > 0 {
                    // The step comes near cones it left out: solved again
                    // with them.
                    screening.apply(&mut backends);
                    if settings.verbose {
                        eprintln!(
                            "     {released} screened cones put back (the step came near them), \
                             subproblem solved again"
                        );
                    }
                    continue;
                }
            }
            if !matches!(sol.status, QpStatus::Unbounded | QpStatus::Failed) || retries == 3 {
                break (hess, sol);
            }
            prox = (prox * 1e3).max(1e-6);
            retries += 1;
        };
        run.qp_iterations += u64::from(qp_its);
        let qp = &mut backends[which];

        if sol.status == QpStatus::Infeasible {
            // Inconsistent linearisation: restoration by the elastic subproblem.
            let clock = Instant::now();
            let el = elastic.get_or_insert_with(|| {
                let mut el = Elastic::new(
                    tr,
                    &tr.hess_rows,
                    &tr.hess_cols,
                    settings.kkt_solver,
                    qp_tol,
                );
                el.qp.set_refinement(settings.kkt_refinement);
                el
            });
            // On the transcription's pattern (the objective's curvature
            // when the subproblem had the exact one).
            let hess = if which == 0 {
                hess
            } else {
                tr.hessian(&y, &vec![0.0; mcon], prox, true)
            };
            let rho_e = 1e3 * merit.rho.max(1.0);
            let Some((d, z, lin_viol, its)) = el.solve(&hess, &ev.gradient, &ev, &y, rho_e, prox)
            else {
                return run.finish(Status::NumericalError, iter, y, lambda, ev.objective);
            };
            run.timing.qp += clock.elapsed().as_secs_f64();
            run.qp_iterations += u64::from(its);
            // No first-order reduction of the violation is possible: a
            // stationary point of the infeasibility.
            if lin_viol >= (1.0 - 1e-6) * viol_l1 {
                return run.finish(Status::SubproblemInfeasible, iter, y, lambda, ev.objective);
            }
            let pred = viol_l1 - lin_viol;
            let mut alpha = 1.0;
            let mut accepted = None;
            while alpha >= settings.min_step {
                let trial: Vec<f64> = y.iter().zip(&d).map(|(a, b)| a + alpha * b).collect();
                let te = tr.evaluate(&trial, false);
                let (tv, _) = Merit::violation(tr, &te.constraints, &trial);
                if tv.is_finite() && tv <= viol_l1 - settings.armijo * alpha * pred {
                    accepted = Some(trial);
                    break;
                }
                alpha *= 0.5;
            }
            let Some(y_new) = accepted else {
                return run.finish(Status::SubproblemInfeasible, iter, y, lambda, ev.objective);
            };
            // Restoration that no longer reduces the violation has found a
            // local minimiser of the infeasibility.
            let te = tr.evaluate(&y_new, false);
            let (new_l1, _) = Merit::violation(tr, &te.constraints, &y_new);
            restoration_stall = if new_l1 > (1.0 - 1e-3) * viol_l1 {
                restoration_stall + 1
            } else {
                0
            };
            if restoration_stall >= 5 {
                return run.finish(
                    Status::SubproblemInfeasible,
                    iter,
                    y_new,
                    lambda,
                    te.objective,
                );
            }
            run.record(
                IterationLog {
                    iteration: iter,
                    objective: ev.objective,
                    constraint_violation: viol_inf,
                    kkt: f64::NAN,
                    step_norm: inf_norm(&d),
                    step_length: alpha,
                    qp_iterations: qp_its + its,
                    milliseconds: it_clock.elapsed().as_secs_f64() * 1e3,
                    exact_curvature: false,
                },
                settings.verbose,
            );
            y = y_new;
            lambda.copy_from_slice(&z[..mcon]);
            ev = tr.evaluate(&y, true);
            if !all_finite(&ev) {
                return run.finish(Status::NumericalError, iter, y, lambda, ev.objective);
            }
            continue;
        }
        if sol.status != QpStatus::Solved {
            return run.finish(Status::NumericalError, iter, y, lambda, ev.objective);
        }
        let (mut d, mut z) = (sol.d, sol.z);
        let mut kkt = kkt_residuals(qp, &ev.gradient, &z, viol_inf);
        // An inexactly solved subproblem that looks converged is solved
        // again tightly before convergence is declared.
        let mut tight = qp.tolerance() <= qp_tol;
        if !tight && kkt.max() <= 10.0 * settings.tolerance {
            qp.set_tolerance(qp_tol);
            let again = qp.solve();
            qp_its += again.iterations;
            run.qp_iterations += u64::from(again.iterations);
            if again.status == QpStatus::Solved {
                (d, z) = (again.d, again.z);
                kkt = kkt_residuals(qp, &ev.gradient, &z, viol_inf);
                tight = true;
            }
        }
        run.residuals = kkt;
        let step_norm = inf_norm(&d);
        last_kkt = run.residuals.max();
        exact_gate.record(which == 1, last_kkt);
        // A Newton step at the next iteration on the cones this subproblem
        // holds, if it holds no inequality or bound and this iteration did
        // not follow a failed Newton step.
        let newton_next = settings.newton_kkt.and_then(|t| {
            let active = qp.active_set(&d, &z);
            let held: Vec<usize> = (0..active.cones.len())
                .filter(|&i| active.cones[i])
                .collect();
            let ready = last_kkt < t && iter > newton_failed_at && !active.rows.iter().any(|&a| a);
            ready.then(|| {
                let blocks = qp.cone_blocks();
                let mu = held.iter().map(|&i| z[blocks[i].start]).collect();
                (held, mu)
            })
        });
        if tight && run.residuals.max() <= settings.tolerance {
            let entry = IterationLog {
                iteration: iter,
                objective: ev.objective,
                constraint_violation: viol_inf,
                kkt: run.residuals.max(),
                step_norm,
                step_length: 0.0,
                qp_iterations: qp_its,
                milliseconds: it_clock.elapsed().as_secs_f64() * 1e3,
                exact_curvature: which == 1,
            };
            run.record(entry, settings.verbose);
            lambda.copy_from_slice(&z[..mcon]);
            return run.finish(Status::Converged, iter, y, lambda, ev.objective);
        }

        // Penalty: ρ above the largest constraint multiplier.
        merit = merit.for_multipliers(inf_norm(&z));
        let phi0 = merit.value(ev.objective, viol_l1);
        let gd: f64 = ev.gradient.iter().zip(&d).map(|(g, di)| g * di).sum();
        let dphi = gd - merit.rho * viol_l1;

        // Line search on the merit function.
        let clock = Instant::now();
        // Merit changes at the level of rounding are not evidence against
        // a step; points on the line count as feasible at 0.1 × tolerance.
        let acceptance = Acceptance::new(viol_inf, ev.objective, gd, phi0, settings);
        let noise = acceptance.noise;
        // A corrected point is judged as a full step.
        let corrected_target = phi0 + settings.armijo * dphi.min(0.0) + noise;
        // Corrected points only at the constraints' rounding level: judged by
        // the objective alone at tolerance level, they let the iterates drift
        // along the tolerance (yaw 180° over eight meshes: median 119 SQP
        // iterations against 87.5), while at the rounding level they end the
        // stall of the one-segment meshes, whose dense differentiation matrix
        // makes every defect's rounding error ≈ 3e-13 (40 nodes: 50
        // iterations against 91).
        let corrected_acceptance = Acceptance {
            feasible: rounding_level(tr, &ev, &y).min(acceptance.feasible),
            ..acceptance
        };
        let mut alpha = 1.0;
        let mut accepted: Option<(Vec<f64>, f64)> = None;
        let mut trial = vec![0.0; y.len()];
        loop {
            for i in 0..y.len() {
                trial[i] = y[i] + alpha * d[i];
            }
            let te = tr.evaluate(&trial, false);
            let (tv, tv_inf) = Merit::violation(tr, &te.constraints, &trial);
            let phi = merit.value(te.objective, tv);
            let on_line = Trial {
                merit: phi,
                objective: te.objective,
                viol_inf: tv_inf,
            };
            if acceptance.accepts(
                &on_line,
                phi0 + settings.armijo * alpha * dphi.min(0.0) + noise,
                alpha,
            ) {
                accepted = Some((trial.clone(), alpha));
                break;
            }
            let soc = settings.second_order_correction;
            if alpha == 1.0 && soc == SecondOrderCorrection::LeastSquares && phi.is_finite() {
                let hessian_diagonal = diagonal(tr.n, &diagonals[which], &hess);
                let step = Step {
                    y: &y,
                    d: &d,
                    z: &z,
                    jacobian: &ev.jacobian,
                    hessian_diagonal: &hessian_diagonal,
                };
                if let Some(delta) = correction.correct(tr, qp, &step, &te.constraints) {
                    let yc: Vec<f64> = trial.iter().zip(&delta).map(|(a, b)| a + b).collect();
                    if corrected_acceptance.accepts(&merit.at(tr, &yc), corrected_target, 1.0) {
                        accepted = Some((yc, 1.0));
                        break;
                    }
                }
            }
            if alpha == 1.0 && soc != SecondOrderCorrection::Off && phi.is_finite() {
                // The corrected subproblem: re-linearise at y + d, keep J at y.
                let ad = qp.a_times(&d);
                let corrected: Vec<f64> = (0..mcon).map(|r| te.constraints[r] - ad[r]).collect();
                qp.set_rhs(&corrected, &y, &tr.lower, &tr.upper);
                let soc = qp.solve();
                qp_its += soc.iterations;
                run.qp_iterations += u64::from(soc.iterations);
                if soc.status == QpStatus::Solved {
                    let yc: Vec<f64> = y.iter().zip(&soc.d).map(|(a, b)| a + b).collect();
                    if corrected_acceptance.accepts(&merit.at(tr, &yc), corrected_target, 1.0) {
                        accepted = Some((yc, 1.0));
                        break;
                    }
                }
            }
            alpha *= 0.5;
            if alpha < settings.min_step {
                break;
            }
        }
        run.timing.line_search += clock.elapsed().as_secs_f64();

        let Some((y_new, alpha)) = accepted else {
            return run.finish(Status::LineSearchFailed, iter, y, lambda, ev.objective);
        };
        if which == 1 && alpha < 1.0 {
            exact_gate.pause();
        }
        run.record(
            IterationLog {
                iteration: iter,
                objective: ev.objective,
                constraint_violation: viol_inf,
                kkt: run.residuals.max(),
                step_norm,
                step_length: alpha,
                qp_iterations: qp_its,
                milliseconds: it_clock.elapsed().as_secs_f64() * 1e3,
                exact_curvature: which == 1,
            },
            settings.verbose,
        );
        if exact_curvature.is_some() {
            let active = qp.active_set(&d, &z);
            let blocks = qp.cone_blocks();
            held_cones = (0..active.cones.len())
                .filter(|&i| active.cones[i] && z[blocks[i].start] > 0.0)
                .filter(|&i| tr.cones[i].values(&y_new).1 > 1e-12)
                .map(|i| (i, z[blocks[i].start]))
                .collect();
        }
        y = y_new;
        lambda.copy_from_slice(&z[..mcon]);
        z_step = Some(z);
        if newton_next.is_some() {
            newton_set = newton_next;
            newton_after_conic = true;
        }
        let clock = Instant::now();
        ev = tr.evaluate(&y, true);
        run.timing.derivatives += clock.elapsed().as_secs_f64();
        if !all_finite(&ev) {
            return run.finish(Status::NumericalError, iter, y, lambda, ev.objective);
        }
        // Levenberg–Marquardt-style damping: a step the line search had to
        // cut asks for more proximal weight, a full step for less.
        // Asymmetric, so that it settles instead of alternating between
        // long and cut steps.
        // A cut step whose predicted merit change is at the subproblem's
        // accuracy is noise, not evidence that the model is too optimistic:
        // more damping would only inflate the KKT residual (it is ‖(H + prox)d‖).
        let noise_step = dphi.abs() <= 10.0 * qp_tol * phi0.abs().max(1.0);
        prox = if alpha < 0.5 && !noise_step {
            (prox * settings.damping_increase).clamp(1e-6, 1e3)
        } else {
            (prox / settings.damping_decrease).max(settings.proximal)
        };
    }
    let iters = settings.max_iterations;
    let objective = ev.objective;
    run.finish(Status::IterationLimit, iters, y, lambda, objective)
}

/// When [`HessianModel::Exact`] tries the exact curvature. Each try costs
/// the exact Hessian and up to three sparse Cholesky factorisations
/// (yaw 90° gg 40/8: 5 ms and 0.7–0.9 ms each, against ≈ 10 ms for the
/// subproblem), and a step the line search cuts says the held cones'
/// model is wrong (roll 90°, one held cone: cut steps for 55 iterations
/// without the gate), as do exact iterations that stop reducing the KKT
/// residual (yaw 90° gg on 2 × 20 nodes, warm-started: the residual stays
/// at 9e-5 for 65 exact iterations whose steps grow as the proximal weight
/// falls, along a direction of almost no curvature). So after two failed
/// tests in a row, one cut exact step, or five exact iterations that did
/// not halve the KKT residual, the gate closes until the KKT residual
/// falls tenfold, a hundredfold the second time, and so on (yaw 90° gg
/// 40/8, never convex: the residual falls tenfold per iteration).
#[derive(Debug, Clone)]
struct ExactGate {
    /// The last KKT residual of an objective-curvature iteration.
    kkt: f64,
    /// Closed until `kkt` is below this.
    closed_above: Option<f64>,
    /// Failed convexity tests in a row.
    failures: usize,
    /// Times closed.
    closures: i32,
    /// KKT residuals of the current run of exact-curvature iterations.
    run: Vec<f64>,
}

impl Default for ExactGate {
    fn default() -> Self {
        Self {
            kkt: f64::INFINITY,
            closed_above: None,
            failures: 0,
            closures: 0,
            run: Vec::new(),
        }
    }
}

impl ExactGate {
    /// Whether to try the exact curvature now (reopening a closed gate once
    /// the KKT residual has fallen far enough).
    fn open(&mut self) -> bool {
        if self.closed_above.is_some_and(|b| self.kkt < b) {
            self.closed_above = None;
        }
        self.closed_above.is_none()
    }

    /// Record a convexity test's outcome.
    fn tested(&mut self, convex: bool) {
        self.failures = if convex { 0 } else { self.failures + 1 };
        if self.failures >= 2 {
            self.pause();
        }
    }

    /// Record an iteration's KKT residual (`exact`: with the exact
    /// curvature): closes the gate after [`STALL_RUN`] exact iterations that
    /// did not halve it.
    fn record(&mut self, exact: bool, kkt: f64) {
        if !exact {
            self.kkt = kkt;
            self.run.clear();
            return;
        }
        self.run.push(kkt);
        let n = self.run.len();
        if n > STALL_RUN && self.run[n - 1] > 0.5 * self.run[n - 1 - STALL_RUN] {
            self.pause();
        }
    }

    /// Close until the KKT residual falls by `10^closures` from the last
    /// objective-curvature iteration's (or the last exact one's, if lower).
    fn pause(&mut self) {
        let reference = self.run.last().map_or(self.kkt, |&k| k.min(self.kkt));
        self.failures = 0;
        self.closures += 1;
        self.run.clear();
        self.closed_above = Some(reference * 0.1f64.powi(self.closures));
    }
}

/// Exact-curvature iterations over which the KKT residual must halve.
const STALL_RUN: usize = 5;

/// Whether a taken Newton step has stalled: it leaves a violation
/// `viol_new` (∞-norm; `viol_before` before it) above `tolerance`, mostly
/// `unheld`, on cones it did not hold, and no smaller than before
/// ([`NEWTON_STALL_SHARE`]).
fn newton_stalled(unheld: f64, viol_new: f64, viol_before: f64, tolerance: f64) -> bool {
    unheld > tolerance && unheld >= NEWTON_STALL_SHARE * viol_new && viol_new >= viol_before
}

/// The largest violation `‖v‖ − t` of the cones not in `held` at `y`.
fn unheld_cone_violation<D: Derivatives>(
    tr: &Transcription<'_, D>,
    y: &[f64],
    held: &[usize],
) -> f64 {
    tr.cones
        .iter()
        .enumerate()
        .filter(|(j, _)| !held.contains(j))
        .map(|(_, c)| {
            let (vals, norm) = c.values(y);
            (norm - vals[0]).max(0.0)
        })
        .fold(0.0, f64::max)
}

/// The cones the subproblems leave out ([`Settings::cone_screening`]).
struct Screening {
    screened: Vec<bool>,
}

impl Screening {
    /// Screen the cones with a constant bound `t > 0` (row 0 has no
    /// variable) that are well inside it at `y`.
    fn new<D: Derivatives>(tr: &Transcription<'_, D>, y: &[f64], on: bool) -> Self {
        let screened = tr
            .cones
            .iter()
            .map(|c| {
                on && c.rows[0].is_empty()
                    && c.constants[0] > 0.0
                    && bound_fraction(c, y) <= SCREEN_FRACTION
            })
            .collect();
        Self { screened }
    }

    /// If a screened cone reaches `RELEASE_FRACTION` of its bound at
    /// `point`, put back every screened one above `SCREEN_FRACTION` there;
    /// how many.
    fn release<D: Derivatives>(&mut self, tr: &Transcription<'_, D>, point: &[f64]) -> usize {
        let fraction = |j: usize| bound_fraction(&tr.cones[j], point);
        let screened = || (0..tr.cones.len()).filter(|&j| self.screened[j]);
        if !screened().any(|j| fraction(j) > RELEASE_FRACTION) {
            return 0;
        }
        let put_back: Vec<usize> = screened()
            .filter(|&j| fraction(j) > SCREEN_FRACTION)
            .collect();
        for &j in &put_back {
            self.screened[j] = false;
        }
        put_back.len()
    }

    fn apply(&self, backends: &mut [QpBackend]) {
        for qp in backends {
            qp.set_screened(&self.screened);
        }
    }
}

/// `‖v(y)‖ / t(y)`: how far a cone is towards its bound.
fn bound_fraction(cone: &ConeInstance, y: &[f64]) -> f64 {
    let (vals, norm) = cone.values(y);
    norm / vals[0]
}

/// The diagonal (order `n`) of a triplet matrix with values `values`,
/// from its diagonal triplets `(position, row)`.
fn diagonal(n: usize, triplets: &[(usize, usize)], values: &[f64]) -> Vec<f64> {
    let mut d = vec![0.0; n];
    for &(k, r) in triplets {
        d[r] += values[k];
    }
    d
}

/// No finite KKT residual of the last `window` iterations is below half
/// the one `window + 1` iterations back.
fn stalled(log: &[IterationLog], window: usize) -> bool {
    let Some(then) = log.len().checked_sub(window + 1).map(|i| log[i].kkt) else {
        return false;
    };
    let best = log[log.len() - window..]
        .iter()
        .map(|e| e.kkt)
        .filter(|k| k.is_finite())
        .fold(f64::INFINITY, f64::min);
    then.is_finite() && best > 0.5 * then
}

/// One Newton iteration at `y` (ℓ1 and ∞-norm violations `viol_l1`,
/// `viol_inf`) on the cones `held` with multipliers `mu`:
/// the full step, or the point its least-squares corrections reach (in the
/// metric `metric` of the last subproblem, up to [`NEWTON_CORRECTIONS`]),
/// if the merit accepts it (as a full subproblem step is judged). `None`
/// sends the iteration back to the conic subproblem, with `penalty`
/// unchanged; a step taken raises it to what the step's multipliers ask.
#[allow(clippy::too_many_arguments)]
fn newton_iteration<D: Derivatives>(
    tr: &mut Transcription<'_, D>,
    newton: &mut NewtonSolver,
    ev: &Evaluation,
    y: &[f64],
    lambda: &[f64],
    (held, mu): (&[usize], &[f64]),
    (viol_l1, viol_inf): (f64, f64),
    penalty: &mut Merit,
    settings: &Settings,
    (correction, metric): (&mut LeastSquaresCorrection, &[f64]),
) -> Option<(Vec<f64>, NewtonStep, Vec<usize>)> {
    // Cones whose multipliers come out negative are released once (the
    // weakly held ones at the ends of an arc), and the step recomputed.
    let mut held = held.to_vec();
    let mut step = newton.step(tr, ev, y, lambda, &held, mu);
    if let Err(NewtonFailure::NegativeMultipliers(negative)) = &step {
        let keep: Vec<usize> = (0..held.len()).filter(|i| !negative.contains(i)).collect();
        let mu: Vec<f64> = keep.iter().map(|&i| mu[i]).collect();
        held = keep.iter().map(|&i| held[i]).collect();
        step = newton.step(tr, ev, y, lambda, &held, &mu);
    }
    let step = step.ok()?;
    // The penalty this step's multipliers ask for, kept only if the step is
    // taken: a rejected Newton step must leave the conic iteration's line
    // search as it found it (a raised penalty there cut steps the plain
    // solve takes whole: roll 90° on 20 nodes and 4 segments went from 74
    // iterations to the limit of 200).
    let merit = penalty.for_multipliers(inf_norm(&step.lambda).max(inf_norm(&step.mu)));
    let phi0 = merit.value(ev.objective, viol_l1);
    let gd: f64 = ev.gradient.iter().zip(&step.d).map(|(g, d)| g * d).sum();
    let dphi = gd - merit.rho * viol_l1;
    let acceptance = Acceptance::new(viol_inf, ev.objective, gd, phi0, settings);
    let target = phi0 + settings.armijo * dphi.min(0.0) + acceptance.noise;
    let trial: Vec<f64> = y.iter().zip(&step.d).map(|(a, b)| a + b).collect();
    let te = tr.evaluate(&trial, false);
    let point = if acceptance.accepts(&merit.of(tr, &te, &trial), target, 1.0) {
        trial
    } else {
        // Second-order corrections over the equalities and the held cones.
        let cones: Vec<bool> = (0..tr.cones.len()).map(|c| held.contains(&c)).collect();
        let step_at = Step {
            y,
            d: &step.d,
            z: &[],
            jacobian: &ev.jacobian,
            hessian_diagonal: metric,
        };
        let mut delta = correction.correct_on_cones(tr, &cones, &step_at, &te.constraints)?;
        let mut corrected = trial;
        let mut accepted = false;
        for k in 1..=NEWTON_CORRECTIONS {
            corrected.iter_mut().zip(&delta).for_each(|(a, b)| *a += b);
            let ce = tr.evaluate(&corrected, false);
            if acceptance.accepts(&merit.of(tr, &ce, &corrected), target, 1.0) {
                accepted = true;
                break;
            }
            if k < NEWTON_CORRECTIONS {
                delta = correction.repeat(tr, &corrected, &ce.constraints)?;
            }
        }
        if !accepted {
            return None;
        }
        corrected
    };
    *penalty = merit;
    Some((point, step, held))
}

/// Subproblem-format duals (all rows of `qp`) for a Newton step's
/// multipliers at `y`: the equality rows' `lambda`, zero on inequality and
/// bound rows, and `μ (1, −v/‖v‖)` on each held cone's block (zero on the
/// others), so that `∇f + Aᵀz` is the Lagrangian gradient with
/// `μ (‖v‖ − t)`.
fn newton_duals<D: Derivatives>(
    qp: &QpBackend,
    tr: &Transcription<'_, D>,
    y: &[f64],
    lambda: &[f64],
    held: &[usize],
    mu: &[f64],
) -> Vec<f64> {
    let mut z = vec![0.0; qp.rows()];
    z[..lambda.len()].copy_from_slice(lambda);
    let blocks = qp.cone_blocks();
    for (&c, &m) in held.iter().zip(mu) {
        let (vals, norm) = tr.cones[c].values(y);
        let b = &blocks[c];
        z[b.start] = m;
        if norm > 0.0 {
            for (k, r) in (b.start + 1..b.end).enumerate() {
                z[r] = -m * vals[k + 1] / norm;
            }
        }
    }
    z
}

/// The KKT residuals at the loaded point `y` with the previous step's
/// subproblem duals `z`, their equality part refitted by least squares
/// (`argmin ‖∇f + Aᵀz‖₂` over the free-signed equality multipliers, the
/// bound and cone duals kept): `Some` with the residuals and the multipliers
/// when they meet the tolerance. Without the refit, the step's stationarity
/// error `(H − P) d` — the constraint curvature the subproblem Hessian
/// leaves out — stays in the residual (yaw 90° 40/8 near its solution:
/// 2e-6 before, 4e-9 after). The refit (one sparse Cholesky of `J_E J_Eᵀ`)
/// is only tried when feasibility and complementarity already pass.
fn converged_at_step<D: Derivatives>(
    tr: &Transcription<'_, D>,
    fit: &mut Option<Option<EqualityFit>>,
    qp: &QpBackend,
    ev: &Evaluation,
    mut z: Vec<f64>,
    feasibility: f64,
    settings: &Settings,
) -> Option<(Residuals, Vec<f64>)> {
    let tol = settings.tolerance;
    let first = kkt_residuals(qp, &ev.gradient, &z, feasibility);
    if first.feasibility > tol || first.complementarity > tol {
        return None;
    }
    if first.stationarity <= tol {
        return Some((first, z));
    }
    let r = qp.lagrangian_gradient(&ev.gradient, &z);
    let dl = fit
        .get_or_insert_with(|| EqualityFit::new(tr))
        .as_ref()?
        .fit(&ev.jacobian, &r)?;
    for (zi, di) in z.iter_mut().zip(&dl) {
        *zi += di;
    }
    let kkt = kkt_residuals(qp, &ev.gradient, &z, feasibility);
    (kkt.max() <= tol).then_some((kkt, z))
}

/// Scaled KKT residuals at the current point with the subproblem's
/// multipliers `z`.
fn kkt_residuals(qp: &QpBackend, gradient: &[f64], z: &[f64], feasibility: f64) -> Residuals {
    let sd = (inf_norm(z).max(100.0)) / 100.0;
    let stat = inf_norm(&qp.lagrangian_gradient(gradient, z)) / sd;
    let mut comp: f64 = 0.0;
    for r in qp.ineq_rows() {
        comp = comp.max((z[r] * qp.b[r]).abs());
    }
    for blk in qp.cone_blocks() {
        let s: f64 = blk.clone().map(|r| z[r] * qp.b[r]).sum();
        comp = comp.max(s.abs());
    }
    Residuals {
        feasibility,
        stationarity: stat,
        complementarity: comp / sd,
    }
}

fn print_log(e: &IterationLog) {
    eprintln!(
        "{:>4} {:>14.7e} {:>10.3e} {:>10.3e} {:>10.3e} {:>9.2e} {:>5} {:>9.2} {:>2}",
        e.iteration,
        e.objective,
        e.constraint_violation,
        e.kkt,
        e.step_norm,
        e.step_length,
        e.qp_iterations,
        e.milliseconds,
        if e.exact_curvature { "x" } else { "" }
    );
}

#[cfg(test)]
mod tests {
    use super::{Acceptance, ExactGate, IterationLog, STALL_RUN, Trial, newton_stalled, stalled};

    fn log(kkt: &[f64]) -> Vec<IterationLog> {
        kkt.iter()
            .enumerate()
            .map(|(i, &k)| IterationLog {
                iteration: i + 1,
                objective: 0.0,
                constraint_violation: 0.0,
                kkt: k,
                step_norm: 0.0,
                step_length: 1.0,
                qp_iterations: 0,
                milliseconds: 0.0,
                exact_curvature: false,
            })
            .collect()
    }

    #[test]
    fn a_run_is_stalled_when_its_kkt_residual_does_not_halve_over_the_window() {
        // Too short to judge.
        assert!(!stalled(&log(&[1.0, 1.0, 1.0]), 3));
        // Flat over the window.
        assert!(stalled(&log(&[1.0, 0.9, 0.8, 0.7]), 3));
        // Halved once in the window (a later rise does not matter).
        assert!(!stalled(&log(&[1.0, 0.9, 0.4, 0.8]), 3));
        // Restoration steps (no KKT residual) are no progress.
        assert!(stalled(&log(&[1.0, f64::NAN, f64::NAN, 0.6]), 3));
        // Judged on the last window only.
        assert!(stalled(&log(&[10.0, 1.0, 0.9, 0.8, 0.7]), 3));
    }

    #[test]
    fn the_exact_curvature_gate_closes_on_failures_and_stalls_and_backs_off() {
        let mut g = ExactGate::default();
        g.record(false, 1e-2);
        assert!(g.open());
        // One failed test keeps it open, two close it until KKT < 1e-3.
        g.tested(false);
        assert!(g.open());
        g.tested(false);
        assert!(!g.open());
        g.record(false, 2e-3);
        assert!(!g.open());
        g.record(false, 9e-4);
        assert!(g.open());
        // Exact iterations that do not halve the residual over the run
        // close it again, now until a hundredfold fall (from 8e-4).
        for _ in 0..STALL_RUN {
            g.record(true, 8e-4);
            assert!(g.open());
        }
        g.record(true, 8e-4);
        assert!(!g.open());
        g.record(false, 1e-5);
        assert!(!g.open());
        g.record(false, 7e-6);
        assert!(g.open());
        // A run that keeps halving stays open.
        let mut k = 7e-6;
        for _ in 0..3 * STALL_RUN {
            k *= 0.5;
            g.record(true, k);
        }
        assert!(g.open());
    }

    /// At a feasible point with objective 1 and a descent step (gd = −1e-9).
    fn acceptance() -> Acceptance {
        Acceptance {
            viol_inf: 1e-13,
            objective: 1.0,
            gd: -1e-9,
            armijo: 1e-4,
            feasible: 1e-9,
            noise: 1e-13,
        }
    }

    #[test]
    fn feasible_points_are_judged_by_the_objective_alone() {
        let a = acceptance();
        // The penalty times rounding-level residuals puts the merit above
        // the target, but the point is feasible and the objective falls.
        let trial = Trial {
            merit: 1.0 + 1e-8,
            objective: 1.0 - 1e-9,
            viol_inf: 1e-12,
        };
        assert!(a.accepts(&trial, 1.0 - 1e-13, 1.0));
        // The same objective with a violation above the feasibility level.
        let infeasible = Trial {
            viol_inf: 1e-8,
            ..trial
        };
        assert!(!a.accepts(&infeasible, 1.0 - 1e-13, 1.0));
        // Feasible, but the objective rises.
        let rising = Trial {
            merit: 1.0 + 1e-8,
            objective: 1.0 + 1e-9,
            viol_inf: 1e-12,
        };
        assert!(!a.accepts(&rising, 1.0 - 1e-13, 1.0));
        // Sufficient merit decrease is enough on its own.
        let merit_ok = Trial {
            merit: 1.0 - 1e-6,
            objective: 1.0 + 1e-9,
            viol_inf: 1e-8,
        };
        assert!(a.accepts(&merit_ok, 1.0 - 1e-13, 1.0));
        let not_finite = Trial {
            merit: f64::NAN,
            ..merit_ok
        };
        assert!(!a.accepts(&not_finite, 1.0 - 1e-13, 1.0));
    }

    /// A Newton step has stalled only when the violation it leaves is
    /// above the tolerance, mostly on cones it did not hold, and no smaller
    /// than the one before (yaw 90° 60/12: 6.4e-8 on an unheld cone after
    /// 2.5e-8).
    #[test]
    fn a_newton_step_stalls_on_unheld_cones_it_does_not_reduce() {
        let tol = 1e-8;
        assert!(newton_stalled(6.4e-8, 6.4e-8, 2.5e-8, tol));
        assert!(newton_stalled(6.4e-8, 6.4e-8, 6.4e-8, tol));
        // Reduced: the next Newton step may finish it (yaw 180° gg 80/16,
        // 3.7e-5 after 4.8e-5; yaw 90° 40/8, 4.4e-5 after 4.6e-4).
        assert!(!newton_stalled(3.7e-5, 3.7e-5, 4.8e-5, tol));
        assert!(!newton_stalled(4.4e-5, 4.4e-5, 4.6e-4, tol));
        // Mostly on held rows or equalities: the Newton step's own business.
        assert!(!newton_stalled(1e-7, 1e-6, 1e-6, tol));
        // Within the tolerance.
        assert!(!newton_stalled(5e-9, 5e-9, 5e-9, tol));
    }
}
