//! A momentum limit (`k_min · cmg.h0_Nms`, `constraints.momentum_max_Nms`)
//! settled by the same problem without it: when the limited solve ends
//! without a verified optimum, the minimum-peak problem without the limit
//! is solved. Why: the minimum peak `p*` decides the limited problem. If
//! `p* ≤ limit`, the limit is inactive at that optimum, so for the
//! peak-momentum objective it is the limited problem's optimum too (the
//! same KKT point with a zero multiplier on the limit), and for any other
//! objective it is a feasible start. If `p* > limit`, no path of that
//! basin fits the array, and `p*` says by how much. An SQP on a limited
//! problem near the edge of feasibility has the limit and the peak cones
//! active together (degenerate), or no feasible point at all, and stalls
//! or reports an infeasible linearisation; the problem without the limit
//! has neither defect.
//!
//! A limit below the momentum floor (`analysis::bounds::momentum_floor`,
//! what conservation of angular momentum proves every path needs) is
//! settled before any search: no path exists, so only the minimum-peak
//! problem is solved, to show how much the turn needs.

use serde::Serialize;
use zpm_solver::{Mesh, Settings, SolverError};

use crate::analysis::bounds;
use crate::ocp;
use crate::pipeline::{Solve, SolveStatus, refine, run_from, run_on};
use crate::problem::{ObjectiveKind, Problem};

/// Relative margin by which `p*` must exceed the limit to count as above
/// it: the SQP's tolerance leaves this much noise.
pub const ABOVE_LIMIT: f64 = 1e-6;

/// What settling the limit did.
#[derive(Debug, Clone, Serialize)]
pub struct LimitCheck {
    /// The momentum limit (N·m·s).
    #[serde(rename = "limit_Nms")]
    pub limit_nms: f64,
    /// How the solve with the limit ended.
    pub limited_status: SolveStatus,
    /// How the minimum-peak solve without the limit ended.
    pub minimum_peak_status: SolveStatus,
    /// Its optimised peak `p*` (N·m·s), when it converged and verified.
    #[serde(rename = "minimum_peak_Nms")]
    pub minimum_peak_nms: Option<f64>,
    /// The momentum floor every path obeys (N·m·s; docs/model.md §6).
    #[serde(rename = "momentum_floor_Nms")]
    pub momentum_floor_nms: f64,
    /// What decided the answer.
    pub outcome: LimitOutcome,
    /// Wall time of the minimum-peak solve (none when the caller had its
    /// answer) and any re-solve (s).
    pub time_s: f64,
}

/// What the minimum-peak solve decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LimitOutcome {
    /// `p* ≤ limit`: the minimum-peak optimum is the answer.
    Inactive,
    /// `p* ≤ limit`: the limited problem re-solved from it.
    Resolved,
    /// `p* > limit`: no path of that basin within the limit.
    Above,
    /// The minimum-peak solve did not decide (not converged, or `p*`
    /// within [`ABOVE_LIMIT`] of the limit): the limited solve stands.
    Undecided,
    /// The limit is below the momentum floor: no path exists (a proof),
    /// and the limited problem was not solved.
    BelowFloor,
}

/// The limit and the momentum floor of `p` (N·m·s) when the floor exceeds
/// the limit by more than [`ABOVE_LIMIT`]: then no path exists.
pub fn below_floor(p: &Problem) -> Option<(f64, f64)> {
    let limit = ocp::momentum_limit_nms(p)?;
    floor_above(p, limit).map(|floor| (limit, floor))
}

/// The momentum floor of `p` (N·m·s) when it exceeds `limit_nms` (N·m·s)
/// by more than [`ABOVE_LIMIT`]: then no path exists within that limit.
pub fn floor_above(p: &Problem, limit_nms: f64) -> Option<f64> {
    let floor = bounds::momentum_floor(p).floor_nms;
    (floor > limit_nms * (1.0 + ABOVE_LIMIT)).then_some(floor)
}

/// The answer of `p` when its limit is below the momentum floor (the limit
/// and the floor, N·m·s, from [`below_floor`]): the minimum-peak problem's
/// solve from `first` (or `known`, when the caller has it), with status
/// [`SolveStatus::BelowMomentumFloor`] whatever that solve's outcome (the
/// proof does not depend on it), unless it was interrupted.
///
/// # Errors
/// A [`SolverError`] when the solver refuses a set-up.
pub(crate) fn settle_by_floor(
    p: &Problem,
    first: &Mesh,
    (limit, floor): (f64, f64),
    verbose: bool,
    threads: usize,
    known: Option<Solve>,
) -> Result<Solve, SolverError> {
    if verbose {
        eprintln!(
            "limit: |h| ≤ {limit:.3} N·m·s is below the momentum floor {floor:.3} N·m·s \
             (no path exists); solving the minimum peak without it"
        );
    }
    let (mut m, spent_s, p_star) =
        minimum_peak(p, first, verbose, threads, known, (p.time_limit_s, false))?;
    m.limit_check = Some(LimitCheck {
        limit_nms: limit,
        limited_status: SolveStatus::BelowMomentumFloor,
        minimum_peak_status: m.status,
        minimum_peak_nms: p_star,
        momentum_floor_nms: floor,
        outcome: LimitOutcome::BelowFloor,
        time_s: spent_s,
    });
    m.time_s = spent_s;
    // The answer is read as the limited problem's.
    m.problem = p.clone();
    m.plan.zocp.momentum_limit_nms = Some(limit);
    if m.status != SolveStatus::Interrupted {
        m.status = SolveStatus::BelowMomentumFloor;
    }
    Ok(m)
}

/// The minimum-peak problem of `p` solved from `first` within `budget_s`
/// (s, what is left of the solve's budget), without a drive check of its
/// own when `drive_checked` (`p`'s ran, on the same least-scale problem),
/// or `known` when the caller has it; with the wall time spent on it (s)
/// and its optimised peak `p*` (N·m·s) when it converged and verified.
fn minimum_peak(
    p: &Problem,
    first: &Mesh,
    verbose: bool,
    threads: usize,
    known: Option<Solve>,
    (budget_s, drive_checked): (f64, bool),
) -> Result<(Solve, f64, Option<f64>), SolverError> {
    let (m, spent_s) = match known {
        Some(m) => (m, 0.0),
        None => {
            let mut free = minimum_peak_problem(p);
            free.time_limit_s = budget_s;
            let first = Some(first.clone());
            let m = if drive_checked {
                crate::pipeline::run_without_drive_check(free, first, verbose, threads)?
            } else {
                run_on(free, first, verbose, threads)?
            };
            let t = m.time_s;
            (m, t)
        }
    };
    let p_star = m
        .plan
        .optimised_peak_nms()
        .filter(|_| m.status == SolveStatus::Converged);
    Ok((m, spent_s, p_star))
}

/// Whether `r` leaves a limit to be settled: it ended with neither a
/// verified optimum, nor drive limits shown too tight
/// ([`crate::pipeline::drive`]), nor a spent budget.
pub(crate) fn unsettled(r: &Solve, settings: &Settings) -> bool {
    let cut = matches!(
        r.status,
        SolveStatus::Converged
            | SolveStatus::Interrupted
            | SolveStatus::TimeLimit
            | SolveStatus::DriveAboveLimit
    );
    !cut && settings.budget_spent().is_none()
}

/// Whether `p` is its own minimum-peak problem ([`minimum_peak_problem`]):
/// the peak-momentum objective and no momentum limit.
pub fn is_minimum_peak_problem(p: &Problem) -> bool {
    p.objective == ObjectiveKind::PeakMomentum && ocp::momentum_limit_nms(p).is_none()
}

/// `p` without its momentum limit, with the peak-momentum objective.
fn minimum_peak_problem(p: &Problem) -> Problem {
    let mut free = p.clone();
    free.cmg.h0_nms = None;
    free.constraints.momentum_max_nms = None;
    free.objective = ObjectiveKind::PeakMomentum;
    free
}

/// Settle `r`, the solve of `p` from `first` (the first mesh), when it
/// ended without a verified optimum under a momentum limit: the minimum
/// peak decides it (see the module doc). Returns `r` unchanged otherwise.
/// `known`: the minimum-peak problem's answer when the caller has it (the
/// audit's own optimum), used instead of solving it again.
///
/// # Errors
/// A [`SolverError`] when the solver refuses a set-up.
pub fn settle(
    p: &Problem,
    first: &Mesh,
    r: Solve,
    settings: &Settings,
    verbose: bool,
    threads: usize,
    known: Option<Solve>,
) -> Result<Solve, SolverError> {
    let Some(limit) = ocp::momentum_limit_nms(p).filter(|_| unsettled(&r, settings)) else {
        return Ok(r);
    };
    if verbose {
        eprintln!(
            "limit: the solve within |h| ≤ {limit:.3} N·m·s ended {}; solving the minimum peak without it",
            r.status
        );
    }
    let budget = (
        crate::pipeline::remaining_s(p, settings),
        r.drive_check.is_some(),
    );
    let (m, spent_s, p_star) = minimum_peak(p, first, verbose, threads, known, budget)?;
    let limited_s = r.time_s;
    let drive_check = r.drive_check.clone();
    let mut check = LimitCheck {
        limit_nms: limit,
        limited_status: r.status,
        minimum_peak_status: m.status,
        minimum_peak_nms: p_star,
        momentum_floor_nms: bounds::momentum_floor(p).floor_nms,
        outcome: LimitOutcome::Undecided,
        time_s: spent_s,
    };
    let decided = match decide(p_star, limit, p.objective == ObjectiveKind::PeakMomentum) {
        // A limited path that flies within the limit shows existence; a
        // minimum peak above it (a local optimum, or within the 0.1 % a
        // peak is held to) does not overrule that path.
        LimitOutcome::Above if r.flies_within_limit() => LimitOutcome::Undecided,
        d => d,
    };
    let (mut out, status) = match decided {
        LimitOutcome::Above => (m, SolveStatus::PeakAboveLimit),
        LimitOutcome::Inactive => (m, SolveStatus::Converged),
        LimitOutcome::Resolved => {
            let s = resolve_from(p, &m, settings, false)?;
            check.time_s += s.time_s;
            if s.status == SolveStatus::Converged {
                (s, SolveStatus::Converged)
            } else {
                let st = r.status;
                (r, st)
            }
        }
        // A budget cut or an interrupt of the minimum-peak solve is the
        // answer's: the limit was not settled for want of time.
        LimitOutcome::Undecided if m.status.is_cut_short() => {
            let st = m.status;
            (r, st)
        }
        LimitOutcome::Undecided | LimitOutcome::BelowFloor => {
            let st = r.status;
            (r, st)
        }
    };
    check.outcome = match decided {
        LimitOutcome::Resolved if status != SolveStatus::Converged => LimitOutcome::Undecided,
        d => d,
    };
    // Every solve's time once: the limited one, the minimum peak's, any
    // re-solve's.
    out.time_s = limited_s + check.time_s;
    if check.outcome != LimitOutcome::Undecided {
        // The answer is read as the limited problem's.
        out.problem = p.clone();
        out.plan.zocp.momentum_limit_nms = Some(limit);
    }
    out.status = status;
    out.limit_check = Some(check);
    // The limited solve's drive check stays in the answer.
    out.drive_check = out.drive_check.take().or(drive_check);
    Ok(out)
}

/// What a minimum peak `p_star` (N·m·s; `None` when its solve did not
/// converge and verify) decides for a `limit` (N·m·s): above it, inactive
/// (for the peak-momentum objective), a re-solve from it (for another
/// objective, shown as `Resolved`), or nothing.
pub fn decide(p_star: Option<f64>, limit: f64, peak_objective: bool) -> LimitOutcome {
    match p_star {
        Some(ps) if ps > limit * (1.0 + ABOVE_LIMIT) => LimitOutcome::Above,
        Some(ps) if ps <= limit && peak_objective => LimitOutcome::Inactive,
        Some(ps) if ps <= limit => LimitOutcome::Resolved,
        _ => LimitOutcome::Undecided,
    }
}

/// The limited problem `p` solved from the minimum-peak solve `m` (a
/// feasible start) on `m`'s final mesh, then refined; with the peak
/// parameter started at `m`'s path's peak when `peak_from_path` (`m`'s
/// parameter is not a peak), else at `m`'s parameter.
pub(crate) fn resolve_from(
    p: &Problem,
    m: &Solve,
    settings: &Settings,
    peak_from_path: bool,
) -> Result<Solve, SolverError> {
    let start = m.starts.iter().find(|s| s.chosen).map_or(
        ocp::Start {
            guess: ocp::GuessKind::SmoothEigenAxis,
            sense: ocp::Sense::Direct,
        },
        |s| s.start,
    );
    let mut guess = m
        .plan
        .solution
        .as_guess()
        .unwrap_or_else(|| ocp::guess(p, &ocp::Units::of(p), start.guess, start.sense));
    if peak_from_path {
        // `m`'s parameter means something else (the least drive scale):
        // the peak starts at the path's own.
        let peak = m.plan.peak_nodes_nms() / m.plan.zocp.units.momentum_nms();
        guess.params = vec![if p.objective.has_peak() { peak } else { 0.0 }];
    }
    let mesh = m.plan.zocp.mesh.clone();
    let first = run_from(p, Some(mesh), start.sense, guess, settings)?;
    if p.refine {
        refine::refine(p, first, start, settings)
    } else {
        Ok(first)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_minimum_peak_decides_the_limit() {
        let limit = 1000.0;
        assert_eq!(decide(Some(1000.01), limit, true), LimitOutcome::Above);
        assert_eq!(decide(Some(1500.0), limit, false), LimitOutcome::Above);
        assert_eq!(decide(Some(999.0), limit, true), LimitOutcome::Inactive);
        assert_eq!(decide(Some(1000.0), limit, true), LimitOutcome::Inactive);
        assert_eq!(decide(Some(999.0), limit, false), LimitOutcome::Resolved);
        // Within the SQP's noise of the limit, or no verified optimum: the
        // limited solve stands.
        assert_eq!(
            decide(Some(1000.0005), limit, true),
            LimitOutcome::Undecided
        );
        assert_eq!(decide(None, limit, true), LimitOutcome::Undecided);
    }
}
