//! What an SQP run reports: residuals, the iteration log, the time split.

use std::time::Instant;

use crate::status::Status;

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

/// What kind of step an iteration took.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StepKind {
    /// A conic subproblem's step, possibly corrected.
    #[default]
    Subproblem,
    /// A subproblem with the exact curvature ([`crate::HessianModel::Exact`]).
    ExactCurvature,
    /// An active-set Newton step.
    Newton,
    /// An elastic restoration step.
    Restoration,
    /// None: the iteration found the point converged.
    Converged,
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
    /// Largest KKT residual (NaN where the iteration did not measure it).
    pub kkt: f64,
    /// `‖d‖∞`.
    pub step_norm: f64,
    /// Accepted step length (1 for a second-order correction, 0 when no
    /// step was taken).
    pub step_length: f64,
    /// Interior-point iterations of the subproblem(s).
    pub qp_iterations: u32,
    /// Wall time of the iteration (ms).
    pub milliseconds: f64,
    /// The kind of step.
    pub kind: StepKind,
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
    /// Active-set Newton steps: their Hessians, factorisations, solves
    /// and merit tests, taken or not.
    pub newton: f64,
    /// The interior-point finish.
    pub interior: f64,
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
        self.interior += other.interior;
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
    /// When the run did not converge: the interior-point finish's iterate
    /// of smallest KKT residual, if that is below the residual at `y`. A
    /// second candidate for the caller to check (reason: on a long flat
    /// valley the finish goes much farther along it than the SQP, but on a
    /// coarse discretisation it may reach a point the discretisation
    /// alone allows, which only the caller can tell).
    pub unfinished_best: Option<Candidate>,
}

/// A point the run reached without converging there.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// The point (scaled variables).
    pub y: Vec<f64>,
    /// Multipliers of the constraint rows.
    pub lambda: Vec<f64>,
    /// Objective (scaled).
    pub objective: f64,
    /// Residuals at `y`.
    pub residuals: Residuals,
}

/// The record of one run as it goes.
pub(crate) struct Run {
    pub(crate) start: Instant,
    pub(crate) timing: Timing,
    pub(crate) log: Vec<IterationLog>,
    pub(crate) residuals: Residuals,
    pub(crate) qp_iterations: u64,
    verbose: bool,
}

impl Run {
    pub(crate) fn new(verbose: bool) -> Self {
        Self {
            start: Instant::now(),
            timing: Timing::default(),
            log: Vec::new(),
            residuals: Residuals::default(),
            qp_iterations: 0,
            verbose,
        }
    }

    /// Log an iteration (and print it when verbose).
    pub(crate) fn record(&mut self, entry: IterationLog) {
        if self.verbose {
            print_entry(&entry);
        }
        self.log.push(entry);
    }

    /// Seconds since the run started.
    pub(crate) fn elapsed_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    pub(crate) fn finish(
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
            unfinished_best: None,
        }
    }
}

/// The log's column header.
pub(crate) fn print_header() {
    eprintln!(
        "{:>4} {:>14} {:>10} {:>10} {:>10} {:>9} {:>5} {:>9} {:>2}",
        "iter", "objective", "|c|inf", "kkt", "|d|inf", "alpha", "qp", "ms", "H"
    );
}

fn print_entry(e: &IterationLog) {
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
        if e.kind == StepKind::ExactCurvature {
            "x"
        } else {
            ""
        }
    );
}
