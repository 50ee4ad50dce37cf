//! The drive limits (`constraints.torque_max_Nm`, `|u| ≤ u_max`, and
//! `constraints.momentum_rate_max_Nm`, `|ḣ| ≤ ḣ_max`) settled by the
//! least drive scale: when the limited solve ends without a verified
//! optimum and without a feasible point, the same turn is solved for the
//! least scale `s` of both limits
//! (`|u| ≤ s u_max`, `|ḣ| ≤ s ḣ_max`) at which it has a path, without the
//! momentum limit and whatever the objective. Why: a turn too fast for its
//! drive limits has no feasible point, and an SQP on it can only wander
//! until its linearisations fail (a 120° turn in 850 s under
//! `|ḣ| ≤ 20.6 N·m` ended `numerical-error` from all nine starts); the
//! least-scale problem always has a feasible point (a large enough `s`),
//! and its optimum `s*` answers the question. If `s* > 1`, no path of that
//! basin keeps within the limits, and `s*` says by how much they would
//! have to grow. If `s* ≤ 1`, its path keeps within them (not
//! necessarily within the momentum limit): the limited problem is solved
//! again from it.

use serde::Serialize;
use zpm_solver::{Mesh, Settings, SolverError};

use crate::ocp;
use crate::pipeline::{Solve, SolveStatus, limit, refine, remaining_s, run_on};
use crate::problem::{ObjectiveKind, Problem};

/// Relative margin by which `s*` must exceed 1 to count as above the
/// limits: near `s = 1`, a hundred times the share of `s` that the
/// least-scale objective's torque term takes ([`ocp::LEAST_DRIVE_WEIGHT`]),
/// and the 0.1 % within which the tool holds a peak to its bound elsewhere.
pub const ABOVE_LIMIT: f64 = 1e-3;

/// What settling the drive limits did.
#[derive(Debug, Clone, Serialize)]
pub struct DriveCheck {
    /// The torque limit `u_max` (N·m), if set.
    #[serde(rename = "torque_max_Nm")]
    pub torque_max_nm: Option<f64>,
    /// The momentum-rate limit `ḣ_max` (N·m), if set.
    #[serde(rename = "momentum_rate_max_Nm")]
    pub momentum_rate_max_nm: Option<f64>,
    /// How the solve within the limits ended.
    pub limited_status: SolveStatus,
    /// How the least-scale solve ended.
    pub least_scale_status: SolveStatus,
    /// Its least scale `s*` of the limits (dimensionless), when it
    /// converged and verified.
    pub least_scale: Option<f64>,
    /// What decided the answer.
    pub outcome: DriveOutcome,
    /// Wall time of the least-scale solve and any re-solve (s).
    pub time_s: f64,
}

/// What the least drive scale decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DriveOutcome {
    /// `s* > 1 + ABOVE_LIMIT`: no path of that basin within the limits.
    Above,
    /// `s* ≤ 1`: the limited problem re-solved from the least-scale path,
    /// to a verified optimum.
    Resolved,
    /// The least-scale solve did not decide (not converged, `s*` within
    /// [`ABOVE_LIMIT`] above 1, or the re-solve did not converge): the
    /// limited solve stands.
    Undecided,
}

/// Whether `p` limits the drive (torque or momentum rate) and is not
/// itself the least-scale problem.
pub fn has_drive_limits(p: &Problem) -> bool {
    let c = &p.constraints;
    p.objective != ObjectiveKind::LeastDriveScale
        && (c.torque_max_nm.is_some() || c.momentum_rate_max_nm.is_some())
}

/// `p` posed for its least drive scale: the least-drive objective, without
/// the momentum limit (its own check, [`limit`]), within what is left of
/// the budget `settings` run on.
fn least_drive_problem(p: &Problem, settings: &Settings) -> Problem {
    let mut q = p.clone();
    q.objective = ObjectiveKind::LeastDriveScale;
    q.cmg.h0_nms = None;
    q.constraints.momentum_max_nms = None;
    q.time_limit_s = remaining_s(p, settings);
    q
}

/// Whether `r` ended without a path of its transcription: its SQP did not
/// converge, at a point farther from feasible than a stall the refinement
/// goes on from ([`refine::STALL_FEASIBILITY`]). Why only then: a limited
/// solve that found a path (one that is not mesh-converged, say) shows
/// the limits can be kept, and the least scale would only say so again.
fn without_a_path(r: &Solve) -> bool {
    !r.status.sqp_converged() && r.plan.solution.residuals.feasibility > refine::STALL_FEASIBILITY
}

/// What a least drive scale `s_star` (`None` when its solve did not
/// converge and verify) decides: above the limits, within them (a re-solve
/// from its path, shown as `Resolved`), or nothing.
pub fn decide(s_star: Option<f64>) -> DriveOutcome {
    match s_star {
        Some(s) if s > 1.0 + ABOVE_LIMIT => DriveOutcome::Above,
        Some(s) if s <= 1.0 => DriveOutcome::Resolved,
        _ => DriveOutcome::Undecided,
    }
}

/// Settle `r`, the solve of `p` from `first` (the first mesh), when it
/// ended without a verified optimum under drive limits: the least drive
/// scale decides it (see the module doc). Returns `r` unchanged otherwise.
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
) -> Result<Solve, SolverError> {
    if !has_drive_limits(p) || !limit::unsettled(&r, settings) || !without_a_path(&r) {
        return Ok(r);
    }
    if verbose {
        eprintln!(
            "drive: the solve within the torque and momentum-rate limits ended {}; solving for \
             their least scale",
            r.status
        );
    }
    let m = run_on(
        least_drive_problem(p, settings),
        Some(first.clone()),
        verbose,
        threads,
    )?;
    let s_star = m
        .plan
        .solution
        .params
        .first()
        .copied()
        .filter(|_| m.status == SolveStatus::Converged);
    let mut check = DriveCheck {
        torque_max_nm: p.constraints.torque_max_nm,
        momentum_rate_max_nm: p.constraints.momentum_rate_max_nm,
        limited_status: r.status,
        least_scale_status: m.status,
        least_scale: s_star,
        outcome: DriveOutcome::Undecided,
        time_s: m.time_s,
    };
    let mut total_s = r.time_s + m.time_s;
    let mut out = match decide(s_star) {
        DriveOutcome::Above => {
            check.outcome = DriveOutcome::Above;
            let mut m = m;
            m.status = SolveStatus::DriveAboveLimit;
            // The answer is read as the limited problem's.
            m.problem = p.clone();
            m.plan.zocp.momentum_limit_nms = ocp::momentum_limit_nms(p);
            m
        }
        DriveOutcome::Resolved => {
            let s = limit::resolve_from(p, &m, settings, true)?;
            check.time_s += s.time_s;
            total_s += s.time_s;
            if s.status == SolveStatus::Converged {
                check.outcome = DriveOutcome::Resolved;
                s
            } else {
                r
            }
        }
        // A budget cut or an interrupt of the least-scale solve is the
        // answer's: the limits were not settled for want of time.
        DriveOutcome::Undecided if m.status.is_cut_short() => {
            let mut r = r;
            r.status = m.status;
            r
        }
        DriveOutcome::Undecided => r,
    };
    out.time_s = total_s;
    out.drive_check = Some(check);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_least_scale_decides_the_drive_limits() {
        assert_eq!(decide(Some(1.5)), DriveOutcome::Above);
        assert_eq!(decide(Some(1.0011)), DriveOutcome::Above);
        assert_eq!(decide(Some(1.0)), DriveOutcome::Resolved);
        assert_eq!(decide(Some(0.3)), DriveOutcome::Resolved);
        // Within the margin above 1, or no verified optimum: undecided.
        assert_eq!(decide(Some(1.0005)), DriveOutcome::Undecided);
        assert_eq!(decide(None), DriveOutcome::Undecided);
    }
}
