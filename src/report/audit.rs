//! `zpm check`: the audit the paper invites. For each maneuver the verified
//! optimal peak `|h|`, the implied minimum per-gyro momentum
//! `h0* = peak / k_min`, the analytic bound of both columns, their ratio and
//! a verdict on the problem's own column:
//!
//! - `tight`: `h0*` within 0.5 % of the bound;
//! - `conservative`: `h0*` below the bound (smaller gyros would do);
//! - `not-sufficient`: `h0*` above the bound, so gyros sized to the bound
//!   cannot fly the maneuver; a feasibility solve with `cmg.h0_Nms` set to
//!   the bound is run to confirm.
//!
//! A solution is used only once propagation verifies it (the solve refines
//! its mesh until it does, or reports why not).

use serde::{Deserialize, Serialize};
use zpm_solver::SolverError;

use crate::pipeline::{self, Solve, SolveStatus};
use crate::problem::Problem;

/// Relative band within which a bound counts as tight.
pub const TIGHT_BAND: f64 = 0.005;

/// The audit's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// Within [`TIGHT_BAND`].
    Tight,
    /// The bound exceeds the need.
    Conservative,
    /// The bound is below the need.
    NotSufficient,
    /// No verified optimum was found.
    Undecided,
}

impl Verdict {
    /// The verdict on a per-gyro `ratio = h0* / bound` of a path that
    /// propagation verified (`verified`), or not.
    pub fn classify(ratio: f64, verified: bool) -> Self {
        if !verified || !ratio.is_finite() {
            Verdict::Undecided
        } else if (ratio - 1.0).abs() <= TIGHT_BAND {
            Verdict::Tight
        } else if ratio < 1.0 {
            Verdict::Conservative
        } else {
            Verdict::NotSufficient
        }
    }
}

/// One audited maneuver.
#[derive(Debug, Clone, Serialize)]
pub struct AuditRow {
    /// Problem name.
    pub problem: String,
    /// Solve outcome (`converged` when verified).
    pub status: SolveStatus,
    /// LG nodes per segment of the solution used.
    pub nodes_per_segment: Vec<usize>,
    /// Verified optimal peak (N·m·s), dense sampling.
    #[serde(rename = "peak_Nms")]
    pub peak_nms: f64,
    /// Propagated peak (N·m·s).
    #[serde(rename = "propagated_peak_Nms")]
    pub propagated_peak_nms: f64,
    /// Peak at the state points (N·m·s).
    #[serde(rename = "peak_nodes_Nms")]
    pub peak_nodes_nms: f64,
    /// The optimised peak `p` (N·m·s).
    #[serde(rename = "optimised_peak_Nms")]
    pub optimised_peak_nms: Option<f64>,
    /// `peak / k_min` (N·m·s).
    #[serde(rename = "h0_star_Nms")]
    pub h0_star_nms: f64,
    /// Analytic bound, no torque (N·m·s).
    #[serde(rename = "bound_no_torque_Nms")]
    pub bound_no_torque_nms: f64,
    /// Analytic bound, gravity gradient (N·m·s).
    #[serde(rename = "bound_gravity_gradient_Nms")]
    pub bound_gravity_gradient_nms: f64,
    /// `h0* / bound` on the problem's own column.
    pub ratio: f64,
    /// Verdict.
    pub verdict: Verdict,
    /// `|h0* − bound| / bound` (percent).
    pub percent: f64,
    /// For `not-sufficient`: the outcome of the solve with `h0 = bound`.
    pub confirmation: Option<String>,
    /// SQP iterations of the solution used.
    pub iterations: usize,
    /// The meshes of the refinement (see [`crate::pipeline::refine`]).
    pub mesh_history: Vec<crate::pipeline::refine::MeshIteration>,
    /// The starts tried on the first mesh.
    pub starts: Vec<crate::pipeline::starts::StartRecord>,
    /// The steering rounds after them (see [`crate::pipeline::steer`]).
    pub steering: Vec<crate::pipeline::steer::SteerRound>,
}

/// The verified optimum of `p` as `zpm solve` finds it (multi-start and
/// ph refinement).
///
/// # Errors
/// A [`SolverError`] when the solver refuses a solve's set-up.
pub fn verified_solve(p: &Problem) -> Result<Solve, SolverError> {
    pipeline::run(p.clone(), None, false)
}

/// Solve `p` at `h0 = bound` (N·m·s) as a user would: from the problem's
/// own mesh, adapting it, the limit settled by the minimum peak. Where `p`
/// is that minimum-peak problem (the peak objective, no limit of its own)
/// its optimum `r` settles the limit without being solved again.
fn confirm(p: &Problem, r: &Solve, bound: f64) -> Result<Solve, SolverError> {
    let mut q = p.clone();
    q.cmg.h0_nms = Some(bound);
    let own_minimum =
        pipeline::limit::is_minimum_peak_problem(p) && r.status == SolveStatus::Converged;
    if own_minimum {
        pipeline::run_with_minimum_peak(q, r.clone())
    } else {
        pipeline::run(q, None, false)
    }
}

/// Audit one problem.
///
/// # Errors
/// As [`verified_solve`].
pub fn audit(p: &Problem) -> Result<(AuditRow, Solve), SolverError> {
    let r = verified_solve(p)?;
    let bound = r.bound_nms();
    let h0_star = r.per_gyro_peak_nms();
    let ratio = h0_star / bound;
    let verified = r.optimum_verified();
    let verdict = Verdict::classify(ratio, verified);
    let confirmation = if verdict == Verdict::NotSufficient {
        let c = confirm(p, &r, bound)?;
        Some(match c.status {
            SolveStatus::Converged => format!(
                "a path was found at h0 = bound (peak {:.2} N·m·s): the verdict is contradicted",
                c.peak_dense_nms()
            ),
            SolveStatus::SubproblemInfeasible => {
                "no path at h0 = bound (subproblems infeasible)".into()
            }
            SolveStatus::PeakAboveLimit => format!(
                "no path at h0 = bound: without the limit the minimum peak is {:.2} N·m·s",
                c.plan.optimised_peak_nms().unwrap_or(f64::NAN)
            ),
            SolveStatus::BelowMomentumFloor => format!(
                "no path at h0 = bound: conservation proves every path needs {:.2} N·m·s",
                c.limit_check
                    .as_ref()
                    .map_or(f64::NAN, |l| l.momentum_floor_nms)
            ),
            o => format!("no path found at h0 = bound ({o})"),
        })
    } else {
        None
    };
    let row = AuditRow {
        problem: p.name.clone(),
        status: r.status,
        nodes_per_segment: r.plan.zocp.mesh.nodes.clone(),
        peak_nms: r.peak_dense_nms(),
        propagated_peak_nms: r.verification.propagated_peak_momentum_nms,
        peak_nodes_nms: r.plan.peak_nodes_nms(),
        optimised_peak_nms: r.plan.optimised_peak_nms(),
        h0_star_nms: h0_star,
        bound_no_torque_nms: r.bounds.no_torque.h0_min_nms,
        bound_gravity_gradient_nms: r.bounds.gravity_gradient.h0_min_nms,
        ratio,
        verdict,
        percent: 100.0 * (ratio - 1.0).abs(),
        confirmation,
        iterations: r.plan.solution.iterations,
        mesh_history: r.mesh_history.clone(),
        starts: r.starts.clone(),
        steering: r.steering.clone(),
    };
    Ok((row, r))
}

/// Text table.
pub fn table(rows: &[AuditRow]) -> String {
    let mut s = format!(
        "{:<20} {:<16} {:>5} {:>10} {:>9} {:>9} {:>9} {:>7}  {}\n",
        "problem", "status", "N", "peak", "h0*", "bound nt", "bound gg", "ratio", "verdict"
    );
    for r in rows {
        let n: usize = r.nodes_per_segment.iter().sum();
        s += &format!(
            "{:<20} {:<16} {:>5} {:>10.2} {:>9.2} {:>9.2} {:>9.2} {:>7.4}  {}\n",
            r.problem,
            r.status,
            n,
            r.peak_nms,
            r.h0_star_nms,
            r.bound_no_torque_nms,
            r.bound_gravity_gradient_nms,
            r.ratio,
            verdict_text(r)
        );
    }
    s
}

/// `tight`, `conservative by X %`, `not sufficient by X % (…)`, `undecided`.
pub fn verdict_text(r: &AuditRow) -> String {
    match r.verdict {
        Verdict::Tight => format!("tight ({:.2} %)", r.percent),
        Verdict::Conservative => format!("conservative by {:.1} %", r.percent),
        Verdict::NotSufficient => format!(
            "not sufficient by {:.1} % ({})",
            r.percent,
            r.confirmation.as_deref().unwrap_or("unconfirmed")
        ),
        Verdict::Undecided => "undecided (no verified optimum)".into(),
    }
}
