//! The solve pipeline: plan on a mesh ([`plan`]), sample densely
//! ([`dense`]), verify by propagation ([`verify`], [`propagate`]); from
//! several starts ([`starts`]), the best refined until it is the optimum of
//! the continuous problem ([`refine`]).

pub mod dense;
pub mod drive;
pub mod interrupt;
pub mod limit;
pub mod mirror;
pub mod plan;
pub mod propagate;
pub mod refine;
pub mod screen;
pub mod sensitivity;
pub mod starts;
pub mod status;
pub mod steer;
pub mod verify;

use zpm_solver::{Guess, Interrupt, Mesh, Settings, SolverError};

pub use dense::{DENSE_POINTS, Dense, sample};
pub use plan::Plan;
pub use status::SolveStatus;
pub use verify::Verification;

use crate::analysis::bounds::{self, Bounds};
use crate::ocp::{self, GuessKind, Sense};
use crate::problem::Problem;

/// Everything a solve produced.
#[derive(Clone)]
pub struct Solve {
    /// The problem.
    pub problem: Problem,
    /// The plan.
    pub plan: Plan,
    /// Dense sampling.
    pub dense: Dense,
    /// Propagation check.
    pub verification: Verification,
    /// Outcome.
    pub status: SolveStatus,
    /// Analytic bounds.
    pub bounds: Bounds,
    /// Wall time of the SQP (s): every start and every mesh.
    pub time_s: f64,
    /// The starts tried on the first mesh (empty for a single solve).
    pub starts: Vec<starts::StartRecord>,
    /// The meshes of the refinement, in order (empty for a single solve):
    /// the last one this solve's, unless it ended without a flyable path
    /// after one that had it ([`Solve::answer_mesh`]).
    pub mesh_history: Vec<refine::MeshIteration>,
    /// The steering rounds after the multi-start ([`steer`]; empty when
    /// not steered).
    pub steering: Vec<steer::SteerRound>,
    /// How a momentum limit was settled by the minimum-peak problem, when
    /// the limited solve left it open ([`limit`]).
    pub limit_check: Option<limit::LimitCheck>,
    /// How the drive limits were settled by their least scale, when the
    /// limited solve left them open ([`drive`]).
    pub drive_check: Option<drive::DriveCheck>,
    /// When conservation contradicts the fixed final CMG momentum
    /// (status [`SolveStatus::FinalMomentumUnreachable`]): how the solve
    /// with that momentum free, whose path is reported, ended.
    pub free_final_status: Option<SolveStatus>,
}

/// Solve `p` as `zpm solve` does: the first `solver.starts` starts on the
/// first mesh (`mesh`, default the problem's), the best one refined by
/// the ph method unless `transcription.refine` is false.
///
/// # Errors
/// A [`SolverError`] when the solver refuses the problem's set-up.
pub fn run(p: Problem, mesh: Option<Mesh>, verbose: bool) -> Result<Solve, SolverError> {
    // A verbose log stays readable on one thread.
    let threads = if verbose { 1 } else { parallelism() };
    run_on(p, mesh, verbose, threads)
}

/// What is left of `p`'s time budget under `settings`' deadline (s).
pub(crate) fn remaining_s(p: &Problem, settings: &Settings) -> f64 {
    settings
        .deadline
        .map_or(p.time_limit_s, |d| {
            d.saturating_duration_since(std::time::Instant::now())
                .as_secs_f64()
        })
        .max(1e-3)
        .min(p.time_limit_s)
}

/// [`run`] with its starts on `threads` threads (a sweep runs several
/// solves at once, one thread each).
///
/// # Errors
/// As [`run`].
pub fn run_on(
    p: Problem,
    mesh: Option<Mesh>,
    verbose: bool,
    threads: usize,
) -> Result<Solve, SolverError> {
    run_knowing(p, mesh, verbose, threads, None, true)
}

/// [`run_on`] without the drive check ([`drive::settle`]): for the
/// minimum-peak solve of a problem whose own drive check already ran,
/// whose least-scale problem would be the same one again.
///
/// # Errors
/// As [`run`].
pub(crate) fn run_without_drive_check(
    p: Problem,
    mesh: Option<Mesh>,
    verbose: bool,
    threads: usize,
) -> Result<Solve, SolverError> {
    run_knowing(p, mesh, verbose, threads, None, false)
}

/// [`run`] with the answer of `p`'s minimum-peak problem at hand
/// (`minimum`, the audit's own optimum): a momentum limit is settled by it
/// ([`limit::settle`]) instead of by solving that problem again.
///
/// # Errors
/// As [`run`].
pub fn run_with_minimum_peak(p: Problem, minimum: Solve) -> Result<Solve, SolverError> {
    run_knowing(p, None, false, parallelism(), Some(minimum), true)
}

/// [`run_on`], the limit settled by `minimum` when given, the drive limits
/// by their least scale when `drive_check`.
fn run_knowing(
    p: Problem,
    mesh: Option<Mesh>,
    verbose: bool,
    threads: usize,
    minimum: Option<Solve>,
    drive_check: bool,
) -> Result<Solve, SolverError> {
    let mut settings = ocp::settings(&p, verbose);
    settings.deadline =
        Some(std::time::Instant::now() + std::time::Duration::from_secs_f64(p.time_limit_s));
    settings.interrupt = Some(interrupt::handle());
    let first = mesh.unwrap_or_else(|| Mesh::equal_segments(p.nodes_per_segment.clone()));
    if let Some(proof) =
        bounds::end_momentum_check(&p).filter(bounds::EndMomentumCheck::contradicts)
    {
        return settle_by_conservation(p, first, verbose, threads, &proof);
    }
    if let Some(proof) = limit::below_floor(&p) {
        return limit::settle_by_floor(&p, &first, proof, verbose, threads, minimum);
    }
    let all = ocp::starts(&p);
    let chosen_starts = &all[..p.starts.min(all.len())];
    let mirror_of = starts::mirrors(&p, &first, chosen_starts);
    let solves = starts::solve_all(
        &p,
        &first,
        chosen_starts,
        &mirror_of,
        &settings,
        threads.max(1),
    )?;
    let best = starts::best(&solves);
    let mut records = starts::records(chosen_starts, &solves, &mirror_of, best);
    let starts_s: f64 = solves.iter().map(|r| r.time_s).sum();
    let Some(chosen) = solves.into_iter().nth(best) else {
        unreachable!("at least one start")
    };
    // The refinement of the path that is best when a steering round starts,
    // beside the round (stopped if the round replaces that path).
    let refine_ahead = |i: usize, solve: Solve, stop: Interrupt| {
        let settings = Settings {
            interrupt: Some(stop),
            ..settings.clone()
        };
        refined(&p, solve, chosen_starts[i], &settings)
    };
    let steer::Descent {
        chosen: best,
        best: chosen,
        rounds: steering,
        ahead,
    } = steer::descend(
        &p,
        &first,
        chosen_starts,
        &settings,
        threads.max(1),
        (best, chosen),
        Some(&refine_ahead),
    )?;
    for (i, rec) in records.iter_mut().enumerate() {
        rec.chosen = i == best;
    }
    // The time of every start and steering round, the chosen solve's once.
    let before_s = starts_s + steer::time_s(&steering);
    let start = chosen_starts[best];
    let own = chosen.time_s;
    let mut r = match ahead {
        Some(r) => r?,
        None => refined(&p, chosen, start, &settings)?,
    };
    r.time_s += before_s - own;
    r.starts = records;
    r.steering = steering;
    let r = if drive_check {
        drive::settle(&p, &first, r, &settings, verbose, threads)?
    } else {
        r
    };
    let mut r = limit::settle(&p, &first, r, &settings, verbose, threads, minimum)?;
    explain_miss(&mut r, &settings);
    Ok(r)
}

/// The answer of `p` when conservation of angular momentum contradicts its
/// fixed final CMG momentum (`proof`): no path exists, so the same problem
/// with `h(Δt)` free is solved from `first` instead, to show the path and
/// the final momentum the turn does reach; status
/// [`SolveStatus::FinalMomentumUnreachable`] whatever that solve's outcome
/// (the proof does not depend on it), unless it was interrupted. Why not
/// search `p` itself: an SQP on a problem without a feasible point can
/// only stall or report an infeasible linearisation, after its budget.
///
/// # Errors
/// As [`run`].
fn settle_by_conservation(
    p: Problem,
    first: Mesh,
    verbose: bool,
    threads: usize,
    proof: &bounds::EndMomentumCheck,
) -> Result<Solve, SolverError> {
    if verbose {
        eprintln!(
            "final momentum: the fixed h(Δt) is {:.6e} N·m·s from what conservation demands, more \
             than the environment torques' impulse {:.6e} N·m·s (no path exists); solving with \
             h(Δt) free",
            proof.gap_nms, proof.impulse_nms
        );
    }
    let mut free = p.clone();
    free.maneuver.h_final_nms = None;
    let mut r = run_knowing(free, Some(first), verbose, threads, None, true)?;
    // The answer is read as the problem's own.
    r.problem = p;
    if r.status != SolveStatus::Interrupted {
        r.free_final_status = Some(r.status);
        r.status = SolveStatus::FinalMomentumUnreachable;
    }
    Ok(r)
}

/// Solve `p` from `guess` (nondimensional) toward `start.sense` on the
/// problem's first mesh, then refine it as [`run`] does: for a caller that
/// holds a better start than the multi-start's (a sweep's held path of a
/// shorter case, [`crate::sweep::duration`]). No multi-start, no steering.
///
/// # Errors
/// As [`run`].
pub fn run_seeded(p: Problem, start: ocp::Start, guess: Guess) -> Result<Solve, SolverError> {
    let mut settings = ocp::settings(&p, false);
    settings.deadline =
        Some(std::time::Instant::now() + std::time::Duration::from_secs_f64(p.time_limit_s));
    settings.interrupt = Some(interrupt::handle());
    let first = Mesh::equal_segments(p.nodes_per_segment.clone());
    let solved = run_from(&p, Some(first), start.sense, guess, &settings)?;
    let mut r = refined(&p, solved, start, &settings)?;
    explain_miss(&mut r, &settings);
    Ok(r)
}

/// `solved` refined when the problem asks for it, else as it is with its
/// peak checked between the nodes: nothing else checks it without
/// refinement, and `converged` promises it.
fn refined(
    p: &Problem,
    solved: Solve,
    start: ocp::Start,
    settings: &Settings,
) -> Result<Solve, SolverError> {
    if p.refine {
        return refine::refine(p, solved, start, settings);
    }
    let mut r = solved;
    if r.status == SolveStatus::Converged && !refine::peak_held(&r) {
        r.status = SolveStatus::NotVerified;
    }
    Ok(r)
}

/// For a reported path whose propagation ran to the end and missed the
/// target, its open-loop amplification (the likely cause when it is
/// large); computed once, for the answer only, because it costs a
/// propagation of the 9 × 9 transition matrix.
fn explain_miss(r: &mut Solve, settings: &Settings) {
    let v = &r.verification;
    if v.passed || v.failure.is_some() || v.open_loop_amplification.is_some() {
        return;
    }
    let tf_nd = r.problem.maneuver.duration_s / r.plan.zocp.units.time_s();
    let stop = propagation_stop(settings, r.problem.time_limit_s);
    r.verification.open_loop_amplification = sensitivity::amplification(&r.plan, tf_nd, &stop);
}

/// The share of the time budget a propagation may run past the deadline
/// ([`propagation_stop`]), and the least such grace (s).
pub const PROPAGATION_GRACE: (f64, f64) = (0.1, 1.0);

/// When a propagation stops: at an interrupt, or once the deadline is
/// [`PROPAGATION_GRACE`] of the budget `budget_s` (s) behind. Why not at the
/// deadline: a propagation costs milliseconds (2–7 ms for a 10058 s turn on
/// 255 nodes), and a cut one leaves a budget-cut path without the verdict
/// its user needs most, whether it flies. Why a grace at all: after the
/// deadline every solve still propagates its path, and the grace bounds
/// what they add whatever their step counts.
fn propagation_stop(settings: &Settings, budget_s: f64) -> impl Fn() -> bool + '_ {
    let (share, least_s) = PROPAGATION_GRACE;
    let grace = std::time::Duration::from_secs_f64((share * budget_s).max(least_s));
    let late = settings.deadline.and_then(|d| d.checked_add(grace));
    move || {
        settings
            .interrupt
            .as_ref()
            .is_some_and(Interrupt::is_raised)
            || late.is_some_and(|l| std::time::Instant::now() >= l)
    }
}

/// The cores to run starts on.
fn parallelism() -> usize {
    std::thread::available_parallelism().map_or(1, usize::from)
}

/// One solve on one mesh from a chosen initial guess, direct sense.
///
/// # Errors
/// As [`run`].
pub fn run_with_guess(
    p: &Problem,
    mesh: Option<Mesh>,
    kind: GuessKind,
    verbose: bool,
) -> Result<Solve, SolverError> {
    let units = ocp::Units::of(p);
    let guess = ocp::guess(p, &units, kind, Sense::Direct);
    let mut settings = ocp::settings(p, verbose);
    // The same budget and interrupt as a full solve.
    settings.deadline =
        Some(std::time::Instant::now() + std::time::Duration::from_secs_f64(p.time_limit_s));
    settings.interrupt = Some(interrupt::handle());
    run_from(p, mesh, Sense::Direct, guess, &settings)
}

/// One solve on one mesh toward `sense` from `guess` (nondimensional):
/// planned, sampled, verified. Of a run that did not converge, the path
/// is the interior-point finish's best point where that verifies, holds
/// its peak and has a lower objective (or the run's own point does not
/// verify), else the run's point.
///
/// # Errors
/// As [`run`].
pub fn run_from(
    p: &Problem,
    mesh: Option<Mesh>,
    sense: Sense,
    guess: Guess,
    settings: &Settings,
) -> Result<Solve, SolverError> {
    let mut plan = Plan::solve(p, mesh, sense, Some(guess), settings)?;
    let candidate = plan.solution.unfinished_best.take();
    let own = assess(p, plan, settings);
    let Some(candidate) = candidate else {
        return Ok(own);
    };
    // A run that did not converge: the finish's best point replaces the
    // run's only where it is a better flyable path (it can be a point of
    // the discretisation alone on a coarse mesh, which the propagation or
    // the dense peak catches).
    let zocp = own.plan.zocp.clone();
    let other = assess(
        p,
        Plan {
            zocp,
            solution: *candidate,
        },
        settings,
    );
    let better = refine::flies(&other)
        && (!refine::flies(&own) || other.plan.solution.objective < own.plan.solution.objective);
    Ok(if better { other } else { own })
}

/// `plan`'s dense samples, propagation check and status.
fn assess(p: &Problem, plan: Plan, settings: &Settings) -> Solve {
    let dense = sample(&plan, p.maneuver.duration_s, DENSE_POINTS);
    let stop = propagation_stop(settings, p.time_limit_s);
    let verification = verify::verify(&plan, &dense.t_s, &dense.h_norm_nms, &stop);
    // A budget spent by now is the solve's outcome unless its path
    // verifies (docs/solver.md §14).
    let status = match settings.budget_spent() {
        Some(cut) if !verification.passed => SolveStatus::of_sqp(cut),
        _ => SolveStatus::of(plan.solution.status, verification.passed),
    };
    let bounds = bounds::compute(p);
    let time_s = plan.solution.timing.total;
    Solve {
        problem: p.clone(),
        plan,
        dense,
        verification,
        status,
        bounds,
        time_s,
        starts: Vec::new(),
        mesh_history: Vec::new(),
        steering: Vec::new(),
        limit_check: None,
        drive_check: None,
        free_final_status: None,
    }
}

impl Solve {
    /// Largest `|h|` on the dense grid (N·m·s).
    pub fn peak_dense_nms(&self) -> f64 {
        self.dense.h_norm_nms.iter().copied().fold(0.0, f64::max)
    }

    /// `peak / k_min` (N·m·s per gyro).
    pub fn per_gyro_peak_nms(&self) -> f64 {
        self.peak_dense_nms() / self.problem.cmg.k_min
    }

    /// The analytic bound column of the problem's environment (N·m·s per
    /// gyro).
    pub fn bound_nms(&self) -> f64 {
        if self.problem.gravity_gradient {
            self.bounds.gravity_gradient.h0_min_nms
        } else {
            self.bounds.no_torque.h0_min_nms
        }
    }

    /// The record of the mesh this solve's path is on: the latest of the
    /// history with the path's mesh (`None` without a history). Why not
    /// the last: a refinement that ends on a mesh without a flyable path
    /// keeps the path of the last mesh that had one (docs/solver.md §10).
    pub fn answer_mesh(&self) -> Option<&refine::MeshIteration> {
        let mesh = &self.plan.zocp.mesh;
        self.mesh_history
            .iter()
            .rev()
            .find(|m| m.nodes_per_segment == mesh.nodes && m.breaks == mesh.breaks)
    }

    /// Whether the path shows that the array can fly the maneuver within
    /// its momentum limit (`k_min · cmg.h0_Nms`, `constraints.momentum_max_Nms`),
    /// whatever the SQP's status: verified by propagation, with the dense
    /// and the propagated peak within [`refine::PEAK_TOLERANCE`] of the
    /// limit (as a converged answer's peak is held). Why: existence needs
    /// one flyable path, not a certified optimum; a stall that ends on such
    /// a path has answered the question.
    pub fn flies_within_limit(&self) -> bool {
        let Some(limit) = self.plan.zocp.momentum_limit_nms else {
            return false;
        };
        let within = limit * (1.0 + refine::PEAK_TOLERANCE);
        self.verification.passed
            && self.peak_dense_nms() <= within
            && self.verification.propagated_peak_momentum_nms <= within
    }

    /// The momentum floor of the problem: no path of the model has a
    /// smaller peak `|h|` (N·m·s; docs/model.md §6).
    pub fn momentum_floor_nms(&self) -> f64 {
        self.momentum_floor().floor_nms
    }

    /// The momentum floor of the path's problem: of the problem with
    /// `h(Δt)` free when conservation contradicts the fixed one (the path
    /// shown is that problem's), else of the problem.
    pub fn momentum_floor(&self) -> bounds::MomentumFloor {
        if self.status == SolveStatus::FinalMomentumUnreachable {
            let mut free = self.problem.clone();
            free.maneuver.h_final_nms = None;
            return bounds::momentum_floor(&free);
        }
        bounds::momentum_floor(&self.problem)
    }

    /// Whether the path's peak is within [`refine::PEAK_TOLERANCE`] of the
    /// least any path can have: verified by propagation, with the dense and
    /// the propagated peak within that tolerance of the (positive) momentum
    /// floor on either side, whatever the SQP's status. Why: the floor
    /// bounds every path's peak from below, so a flown path that reaches it
    /// has the minimum peak, even where the rest of the objective (the
    /// torque term) is not converged; a peak below it means the flown path
    /// missed its end state, so it proves nothing.
    pub fn peak_at_floor(&self) -> bool {
        let floor = self.momentum_floor_nms();
        let at = |peak: f64| (peak / floor - 1.0).abs() <= refine::PEAK_TOLERANCE;
        floor > 0.0
            && self.verification.passed
            && at(self.peak_dense_nms())
            && at(self.verification.propagated_peak_momentum_nms)
    }

    /// Whether the path is a verified optimum: of the problem (status
    /// `converged`), or of its minimum peak without the limit (status
    /// `peak-above-limit`, or `below-momentum-floor` when that solve
    /// converged).
    pub fn optimum_verified(&self) -> bool {
        self.status.optimum_verified()
            || (self.status == SolveStatus::BelowMomentumFloor
                && self
                    .limit_check
                    .as_ref()
                    .is_some_and(|c| c.minimum_peak_status == SolveStatus::Converged))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn a_propagation_stops_at_an_interrupt_or_past_the_deadlines_grace() {
        // A 100 s budget: the grace is 10 s; a 1 s budget: the least, 1 s.
        let at = |behind_s: f64, budget_s: f64| {
            let settings = Settings {
                deadline: Instant::now().checked_sub(Duration::from_secs_f64(behind_s)),
                interrupt: Some(Interrupt::new()),
                ..Settings::default()
            };
            let stop = propagation_stop(&settings, budget_s)();
            (stop, settings)
        };
        assert!(!at(5.0, 100.0).0, "5 s past a 100 s budget's deadline");
        assert!(at(11.0, 100.0).0, "11 s past a 100 s budget's deadline");
        assert!(!at(0.5, 1.0).0, "0.5 s past a 1 s budget's deadline");
        assert!(at(1.5, 1.0).0, "1.5 s past a 1 s budget's deadline");
        let (_, settings) = at(0.0, 100.0);
        assert!(!propagation_stop(&settings, 100.0)());
        if let Some(i) = &settings.interrupt {
            i.raise();
        }
        assert!(propagation_stop(&settings, 100.0)(), "an interrupt");
        // Without a deadline only an interrupt stops it.
        let free = Settings::default();
        assert!(!propagation_stop(&free, 100.0)());
    }
}
