//! The SQP method on any [`Nlp`]: convexified-Hessian subproblems with
//! exact cones (Clarabel), an ℓ1 exact-penalty merit function with
//! backtracking and second-order corrections, elastic restoration,
//! active-set Newton steps near a solution, and termination on scaled KKT
//! residuals.
//!
//! Layout, as Clarabel splits its core:
//!
//! - [`settings`]: the settings and their validation;
//! - [`workspace`]: what one solve allocates once (backends, patterns,
//!   factorisation structures);
//! - [`subproblem`]: the Hessian model, loading, retries, cone screening;
//! - [`line_search`]: the merit line search with its corrections, and the
//!   proximal damping that follows it;
//! - [`restoration`]: the elastic subproblem when the linearisation is
//!   inconsistent;
//! - [`newton_phase`]: active-set Newton steps;
//! - [`termination`]: residuals, convergence and stall tests;
//! - [`log`]: what a run reports.
//!
//! [`Sqp::iteration`] is one iteration; each step returns a [`Flow`].

mod exact_gate;
mod line_search;
mod log;
mod merit;
mod newton_phase;
mod restoration;
mod screening;
mod settings;
mod subproblem;
mod termination;
mod workspace;

use std::time::Instant;

pub use log::{Candidate, IterationLog, Residuals, SqpResult, StepKind, Timing};
pub use settings::{
    Checkpoint, HessianModel, INTERIOR_ITERATIONS, Interrupt, RESTORATION_STALL_STEPS,
    SecondOrderCorrection, Settings,
};

use crate::error::SolverError;
use crate::nlp::{Evaluation, Nlp};
use crate::qp::QpStatus;
use crate::status::Status;
use log::Run;
use merit::{Merit, inf_norm};
use subproblem::Subproblem;
use workspace::Workspace;

/// Run SQP on `nlp` from the point `y0` (its own scaled variables).
///
/// # Errors
/// [`SolverError::InvalidSettings`] for settings outside their ranges,
/// [`SolverError::InvalidProblem`] for a start point of the wrong length,
/// and [`SolverError::Backend`] when Clarabel refuses a subproblem's set-up.
/// Every numerical outcome, converged or not, is an `Ok` with its
/// [`Status`].
pub fn solve<P: Nlp>(
    nlp: &mut P,
    y0: Vec<f64>,
    settings: &Settings,
) -> Result<SqpResult, SolverError> {
    settings.validate()?;
    let n = nlp.dims().n;
    if y0.len() != n {
        return Err(SolverError::problem(format!(
            "start point of length {} for {n} variables",
            y0.len()
        )));
    }
    let mut sqp = Sqp::new(nlp, y0, settings);
    let (mut status, mut iterations) = sqp.run(1);
    if sqp.handover == Handover::Due {
        sqp.handover = Handover::Tried;
        // The finish does not ask the checkpoint: its decision first.
        if let Some(at) = sqp.checkpoint_decision(true) {
            return sqp.finish(Status::Screened, at);
        }
        let limit = settings
            .interior_finish
            .map(|l| l.min(HANDOVER_INTERIOR_ITERATIONS));
        if let Some(Ok(more)) = sqp.adopt_interior_finish(limit, &[FinishFrom::Near]) {
            return sqp.end(Status::Converged, iterations + more);
        }
        // The finish did not converge: the SQP goes on from its point.
        (status, iterations) = sqp.run(iterations + 1);
    }
    let mut unfinished_best = None;
    if matches!(
        status,
        Status::Stalled | Status::IterationLimit | Status::LineSearchFailed
    ) {
        if let Some(at) = sqp.checkpoint_decision(true) {
            return sqp.finish(Status::Screened, at);
        }
        let froms = finish_starts(sqp.run.residuals.max());
        match sqp.adopt_interior_finish(settings.interior_finish, froms) {
            Some(Ok(more)) => return sqp.end(Status::Converged, iterations + more),
            Some(Err(best)) => unfinished_best = best,
            None => {}
        }
    }
    let mut result = sqp.end(status, iterations)?;
    if result.status != Status::Screened {
        result.unfinished_best = unfinished_best;
    }
    Ok(result)
}

/// The finish's starts after a run that stopped with KKT residual `kkt`:
/// within [`crate::interior::NEAR_KKT`] of a solution the hand-over's
/// start first, then the stall's; otherwise the stall's. Reason: from such
/// a point the stall's higher barrier first moves it along a flat valley,
/// and may not bring it back within the iteration limit, while each start
/// converges points the other does not (docs/solver.md §6a). A residual
/// that is not a number is not near.
fn finish_starts(kkt: f64) -> &'static [FinishFrom] {
    if kkt <= crate::interior::NEAR_KKT {
        &[FinishFrom::Near, FinishFrom::Stall]
    } else {
        &[FinishFrom::Stall]
    }
}

/// Where the interior-point finish takes over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FinishFrom {
    /// A run converging linearly near a solution (the hand-over), or one
    /// that stopped within [`crate::interior::NEAR_KKT`] of one.
    Near,
    /// A run that stalled, hit its iteration limit or failed its line search.
    Stall,
}

/// Interior-point iterations of the hand-over, at most (per attempt: the
/// finish may try both of its shift rules): from near a solution it
/// converges well within this, and one that has not is cheaper left to
/// the SQP (its stall test and the full finish at its end remain).
const HANDOVER_INTERIOR_ITERATIONS: usize = 100;

/// Whether the run hands itself to the interior-point finish when it
/// converges linearly near a solution ([`termination::converging_linearly`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Handover {
    /// Watching for linear convergence.
    Watching,
    /// The main loop stopped for the hand-over.
    Due,
    /// Tried once (or no finish is set): not again.
    Tried,
}

/// What an iteration's step leaves for the loop.
pub(crate) enum Flow {
    /// Go on with the next iteration.
    Next,
    /// Stop with this status after this many iterations.
    Stop(Status, usize),
}

/// Per-iteration state carried from one iteration to the next.
pub(crate) struct State {
    pub(crate) merit: Merit,
    /// Proximal weight on the subproblem Hessian's diagonal.
    pub(crate) prox: f64,
    /// The last iteration's KKT residual (drives the subproblem tolerance).
    pub(crate) last_kkt: f64,
    /// Consecutive restoration steps that reduced the ℓ1 violation by < 0.1 %.
    pub(crate) restoration_stall: usize,
    /// The last subproblem's full dual vector (constraint, bound and cone
    /// rows), kept to test convergence at the point its step reached.
    pub(crate) z_step: Option<Vec<f64>>,
    /// The cones to hold in the next Newton step, with their multipliers.
    pub(crate) newton_set: Option<(Vec<usize>, Vec<f64>)>,
    /// The iteration of the last Newton step not taken.
    pub(crate) newton_failed_at: usize,
    /// The subproblem Hessian's diagonal, the metric of the Newton step's
    /// least-squares corrections.
    pub(crate) newton_metric: Vec<f64>,
    /// The cones the last subproblem held, with their multipliers (for
    /// [`HessianModel::Exact`]).
    pub(crate) held_cones: Vec<(usize, f64)>,
    /// Whether the next iteration solves the elastic subproblem first
    /// (after a restoration step whose linearisation stayed inconsistent).
    pub(crate) elastic_first: bool,
    /// The elastic subproblem solved first at this point, for the
    /// restoration should the normal subproblem be infeasible.
    pub(crate) elastic_step: Option<restoration::ElasticStep>,
}

/// What every step of an iteration reads: its number, its clock and the
/// violation at its start.
pub(crate) struct Start {
    pub(crate) iter: usize,
    pub(crate) clock: Instant,
    pub(crate) viol_l1: f64,
    pub(crate) viol_inf: f64,
}

/// One SQP run.
pub(crate) struct Sqp<'a, P: Nlp> {
    pub(crate) nlp: &'a mut P,
    pub(crate) settings: &'a Settings,
    /// Tight subproblem tolerance.
    pub(crate) qp_tol: f64,
    pub(crate) ws: Workspace,
    /// The current point, its evaluation and constraint multipliers.
    pub(crate) y: Vec<f64>,
    pub(crate) ev: Evaluation,
    pub(crate) lambda: Vec<f64>,
    pub(crate) st: State,
    pub(crate) run: Run,
    /// The hand-over to the interior-point finish.
    pub(crate) handover: Handover,
    /// Where the run stands with the caller's checkpoint.
    pub(crate) checkpoint: CheckpointState,
}

/// A run and the caller's checkpoint ([`Settings::checkpoint`]).
pub(crate) enum CheckpointState {
    /// Not reached.
    Ahead,
    /// Reported; the run goes on while the decision is not made, able to
    /// return to the point it reported at.
    Pending(Box<Reported>),
    /// Decided to go on, or nothing to decide.
    Done,
}

/// The run at its checkpoint, to end there if the caller says stop.
pub(crate) struct Reported {
    /// The objective reported (the problem's units).
    objective: f64,
    /// Iterations done.
    iterations: usize,
    y: Vec<f64>,
    ev: Evaluation,
    lambda: Vec<f64>,
    residuals: log::Residuals,
    log_len: usize,
    qp_iterations: u64,
}

impl<P: Nlp> Sqp<'_, P> {
    /// The main loop: the stop tests, then one iteration, until a step
    /// stops it or the iteration limit is reached.
    fn run(&mut self, first: usize) -> (Status, usize) {
        if !self.ev.is_finite() {
            return (Status::NumericalError, first - 1);
        }
        for iter in first..=self.settings.max_iterations {
            // The checkpoint first: the budget may have run out while the
            // caller held the run there.
            if let Some(at) = self.checkpoint_stop(iter - 1) {
                return (Status::Screened, at);
            }
            if let Some(status) = self.stop_requested() {
                return (status, iter - 1);
            }
            if self.handover == Handover::Watching
                && termination::converging_linearly(&self.run.log, self.settings.tolerance)
            {
                self.handover = Handover::Due;
                return (Status::Stalled, iter - 1);
            }
            match self.iteration(iter) {
                Flow::Next => {}
                Flow::Stop(status, iterations) => return (status, iterations),
            }
        }
        (Status::IterationLimit, self.settings.max_iterations)
    }

    /// A stall, a spent time budget or an interrupt, checked before an
    /// iteration.
    fn stop_requested(&self) -> Option<Status> {
        let s = self.settings;
        if s.stall_window
            .is_some_and(|w| termination::stalled(&self.run.log, w))
        {
            return Some(Status::Stalled);
        }
        if s.restoration_window
            .is_some_and(|w| termination::restoration_wandering(&self.run.log, w))
        {
            return Some(Status::SubproblemInfeasible);
        }
        if s.time_limit_s.is_some_and(|t| self.run.elapsed_s() >= t) {
            return Some(Status::TimeLimit);
        }
        s.budget_spent()
    }

    /// One iteration: after a restoration step, the elastic subproblem
    /// first ([`Settings::elastic_first`]); the subproblem at the current
    /// point (or a Newton step, or a convergence test that ends the run),
    /// restoration if it is infeasible, the termination test, the line
    /// search, the update.
    fn iteration(&mut self, iter: usize) -> Flow {
        let start = self.begin(iter);
        if let Some(flow) = self.elastic_first(&start) {
            return flow;
        }
        let mut sub = match self.subproblem(&start) {
            Ok(sub) => sub,
            Err(flow) => return flow,
        };
        self.run.qp_iterations += u64::from(sub.qp_its);
        if sub.sol.status != QpStatus::Infeasible {
            // An elastic solution solved first and not needed: its
            // iterations (already in the run's count) go to this entry.
            sub.qp_its += self.unused_elastic_iterations();
        }
        match sub.sol.status {
            QpStatus::Infeasible => return self.restoration(&start, sub),
            QpStatus::Solved => {}
            _ => return Flow::Stop(Status::NumericalError, iter),
        }
        let step = self.measure(&start, sub);
        if step.tight && self.run.residuals.max() <= self.settings.tolerance {
            self.record(&start, &step, 0.0);
            let mcon = self.nlp.dims().rows();
            self.lambda.copy_from_slice(&step.z[..mcon]);
            return Flow::Stop(Status::Converged, iter);
        }
        let Some(found) = self.line_search(&start, &step) else {
            return Flow::Stop(Status::LineSearchFailed, iter);
        };
        self.accept(&start, step, found)
    }

    /// The violation at the current point; screened cones near it put back.
    fn begin(&mut self, iter: usize) -> Start {
        let clock = Instant::now();
        let (viol_l1, viol_inf) = Merit::violation(&*self.nlp, &self.ev.constraints, &self.y);
        self.run.residuals.feasibility = viol_inf;
        let released = self.ws.screening.release(&*self.nlp, &self.y);
        if released > 0 {
            self.ws.screening.apply(&mut self.ws.backends);
            if self.settings.verbose {
                eprintln!("     {released} screened cones put back (the iterate came near them)");
            }
        }
        Start {
            iter,
            clock,
            viol_l1,
            viol_inf,
        }
    }

    /// The caller's checkpoint ([`Settings::checkpoint`]), before an
    /// iteration after `iterations`: reported once, when the last
    /// iteration's KKT residual is at or below its tolerance, with the
    /// objective at the point that iteration's step reached, then asked
    /// until it decides. `Some(at)`: the run stops as screened, back at its
    /// checkpoint after `at` iterations.
    fn checkpoint_stop(&mut self, iterations: usize) -> Option<usize> {
        if matches!(self.checkpoint, CheckpointState::Ahead) {
            let c = self.settings.checkpoint.as_ref()?;
            let reached = self
                .run
                .log
                .last()
                .is_some_and(|e| e.kkt.is_finite() && e.kkt <= c.tolerance);
            if !reached {
                return None;
            }
            self.checkpoint = CheckpointState::Pending(Box::new(Reported {
                objective: self.ev.objective / self.nlp.objective_scale(),
                iterations,
                y: self.y.clone(),
                ev: self.ev.clone(),
                lambda: self.lambda.clone(),
                residuals: self.run.residuals,
                log_len: self.run.log.len(),
                qp_iterations: self.run.qp_iterations,
            }));
        }
        self.checkpoint_decision(false)
    }

    /// Ask a pending checkpoint's decision (waiting for it with `wait`): on
    /// "stop", the run is put back at its checkpoint (point, evaluation,
    /// multipliers, residuals, log and subproblem iterations; its time keeps
    /// the iterations past it) and `Some` of the iterations it had done
    /// there.
    pub(crate) fn checkpoint_decision(&mut self, wait: bool) -> Option<usize> {
        let CheckpointState::Pending(r) = &self.checkpoint else {
            return None;
        };
        let c = self.settings.checkpoint.as_ref()?;
        let held = Instant::now();
        let decision = (c.decide)(r.objective, wait);
        debug_assert!(decision.is_some() || !wait, "a decision waited for");
        // The time the caller held the run is not the run's.
        self.run.start += held.elapsed();
        match decision {
            None => None,
            Some(true) => {
                self.checkpoint = CheckpointState::Done;
                None
            }
            Some(false) => {
                let CheckpointState::Pending(r) =
                    std::mem::replace(&mut self.checkpoint, CheckpointState::Done)
                else {
                    return None;
                };
                let r = *r;
                self.y = r.y;
                self.ev = r.ev;
                self.lambda = r.lambda;
                self.run.residuals = r.residuals;
                self.run.log.truncate(r.log_len);
                self.run.qp_iterations = r.qp_iterations;
                Some(r.iterations)
            }
        }
    }

    /// Log a conic iteration's entry for `step` with step length `alpha`.
    fn record(&mut self, start: &Start, step: &Subproblem, alpha: f64) {
        let kind = if step.which == 1 {
            StepKind::ExactCurvature
        } else {
            StepKind::Subproblem
        };
        let entry = self.entry(start, self.run.residuals.max(), kind);
        self.run.record(IterationLog {
            step_norm: step.step_norm,
            step_length: alpha,
            qp_iterations: step.qp_its,
            ..entry
        });
    }

    /// A log entry for this iteration with KKT residual `kkt`, no step yet.
    fn entry(&self, start: &Start, kkt: f64, kind: StepKind) -> IterationLog {
        IterationLog {
            iteration: start.iter,
            objective: self.ev.objective,
            constraint_violation: start.viol_inf,
            kkt,
            step_norm: 0.0,
            step_length: 0.0,
            qp_iterations: 0,
            milliseconds: start.clock.elapsed().as_secs_f64() * 1e3,
            kind,
        }
    }

    /// Evaluate at the current point with derivatives (timed).
    fn reevaluate(&mut self) {
        let clock = Instant::now();
        self.ev = self.nlp.evaluate(&self.y, true);
        self.run.timing.derivatives += clock.elapsed().as_secs_f64();
    }

    /// The interior-point finish from the current point and multipliers,
    /// in at most `limit` iterations, within the run's time budget (timed):
    /// from a smaller barrier parameter near a solution than after a stall.
    fn interior_finish(
        &mut self,
        limit: usize,
        from: FinishFrom,
    ) -> Result<crate::interior::Finish, crate::interior::Unfinished> {
        let clock = Instant::now();
        let mu = match from {
            FinishFrom::Near => crate::interior::MU_START_NEAR,
            FinishFrom::Stall => crate::interior::MU_START,
        };
        let start = crate::interior::WarmStart {
            y: &self.y,
            lambda: &self.lambda,
            mu,
        };
        let (settings, run) = (self.settings, &self.run);
        let go_on = || budget_left(settings, run);
        if settings.verbose {
            eprintln!("interior-point finish");
        }
        let found = crate::interior::finish(
            &mut *self.nlp,
            &start,
            settings.tolerance,
            limit,
            settings.verbose,
            &go_on,
        );
        self.run.timing.interior += clock.elapsed().as_secs_f64();
        found
    }

    /// The interior-point finish from the current point, from each start of
    /// `froms` in turn while the budget lasts, in at most `limit`
    /// iterations each (`None`: the finish is off). Converged, its point is
    /// adopted: `Ok` with the iterations of every attempt. Not converged,
    /// the point is unchanged: `Err` with the attempts' best iterate if that
    /// has a smaller KKT residual than the run's point.
    fn adopt_interior_finish(
        &mut self,
        limit: Option<usize>,
        froms: &[FinishFrom],
    ) -> Option<Result<usize, Option<Candidate>>> {
        let limit = limit?;
        let mut unfinished = crate::interior::Unfinished {
            spent: 0,
            best: None,
        };
        for (k, &from) in froms.iter().enumerate() {
            if k > 0 && !budget_left(self.settings, &self.run) {
                break;
            }
            match self.interior_finish(limit, from) {
                Ok(f) => {
                    self.y = f.y;
                    self.lambda = f.lambda;
                    self.run.residuals = f.residuals;
                    self.reevaluate();
                    return Some(Ok(unfinished.spent + f.iterations));
                }
                Err(u) => unfinished = unfinished.or(u),
            }
        }
        let own = self.run.residuals.max();
        let best = unfinished
            .best
            .filter(|b| b.residuals.max() < own)
            .map(|b| Candidate {
                y: b.y,
                lambda: b.lambda,
                objective: b.objective,
                residuals: b.residuals,
            });
        Some(Err(best))
    }

    /// [`Sqp::finish`], or screened at the checkpoint if a pending decision
    /// (waited for) says stop.
    fn end(mut self, status: Status, iterations: usize) -> Result<SqpResult, SolverError> {
        match self.checkpoint_decision(true) {
            Some(at) => self.finish(Status::Screened, at),
            None => self.finish(status, iterations),
        }
    }

    /// The result, or the backend's set-up error behind a numerical error.
    fn finish(mut self, status: Status, iterations: usize) -> Result<SqpResult, SolverError> {
        if status == Status::NumericalError
            && let Some(e) = self.ws.take_setup_error()
        {
            return Err(SolverError::Backend { source: e });
        }
        let objective = self.ev.objective;
        Ok(self.run.finish(
            status,
            iterations,
            std::mem::take(&mut self.y),
            std::mem::take(&mut self.lambda),
            objective,
        ))
    }
}

/// Whether the run's time budget, the caller's deadline and interrupt
/// leave it time to go on.
fn budget_left(settings: &Settings, run: &Run) -> bool {
    settings.budget_spent().is_none()
        && !settings.time_limit_s.is_some_and(|t| run.elapsed_s() >= t)
}

/// The diagonal (order `n`) of a triplet matrix with values `values`,
/// from its diagonal triplets `(position, row)`.
pub(crate) fn diagonal(n: usize, triplets: &[(usize, usize)], values: &[f64]) -> Vec<f64> {
    let mut d = vec![0.0; n];
    for &(k, r) in triplets {
        d[r] += values[k];
    }
    d
}

/// `y + alpha d`.
pub(crate) fn along(y: &[f64], d: &[f64], alpha: f64) -> Vec<f64> {
    y.iter().zip(d).map(|(a, b)| a + alpha * b).collect()
}

/// `‖d‖∞`, for the log.
pub(crate) fn step_norm(d: &[f64]) -> f64 {
    inf_norm(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stop within the hand-over's first barrier tolerance starts the
    /// finish at that barrier first; one farther away, or with a residual
    /// that is not a number, only at the stall's barrier.
    #[test]
    fn a_stop_near_a_solution_starts_the_finish_at_the_hand_overs_barrier() {
        let near = crate::interior::NEAR_KKT;
        assert_eq!(finish_starts(near), [FinishFrom::Near, FinishFrom::Stall]);
        assert_eq!(finish_starts(1e-9), [FinishFrom::Near, FinishFrom::Stall]);
        assert_eq!(finish_starts(near * 1.01), [FinishFrom::Stall]);
        assert_eq!(finish_starts(f64::NAN), [FinishFrom::Stall]);
    }
}
