//! The outcome of a solve as a user reads it first.

use serde::{Deserialize, Serialize};

/// How a solve ended: converged and verified, or why not.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SolveStatus {
    /// The SQP converged and propagation confirms the path.
    Converged,
    /// The SQP converged but propagation misses the target (or the peak
    /// does not hold between the nodes) on every mesh tried.
    NotVerified,
    /// A verified path, but the mesh refinement's node budget ran out before
    /// every segment met the error tolerance.
    MeshBudget,
    /// A subproblem was proven infeasible: no path found (likely none exists).
    SubproblemInfeasible,
    /// Without the momentum limit, the minimum-peak optimum (converged and
    /// verified) needs more momentum than the limit: no path within it
    /// was found, and the path reported is that optimum.
    PeakAboveLimit,
    /// The drive limits (`|u| ≤ u_max`, `|ḣ| ≤ ḣ_max`) are too tight for the
    /// turn: the least scale `s*` of them at which it has a path (converged
    /// and verified, without the momentum limit) is above 1; no path within
    /// them was found, and the path reported is that least-scale optimum
    /// ([`crate::pipeline::drive`]).
    DriveAboveLimit,
    /// The momentum limit is below the momentum floor that conservation of
    /// angular momentum proves every path needs
    /// ([`crate::analysis::bounds::MomentumFloor`]): no path exists, and
    /// none was searched for; the path reported is the minimum-peak
    /// solve's without the limit (its own status in `limit_check`).
    BelowMomentumFloor,
    /// The fixed final CMG momentum contradicts conservation of angular
    /// momentum by more than the environment torques' largest impulse
    /// ([`crate::analysis::bounds::EndMomentumCheck`]): no path exists, and
    /// none was searched for; the path reported is the same problem's
    /// solve with the final momentum free.
    FinalMomentumUnreachable,
    /// The SQP reached its iteration limit.
    IterationLimit,
    /// The SQP's KKT residual stopped falling (a stage with a next mesh).
    Stalled,
    /// No acceptable step along the search direction.
    LineSearchFailed,
    /// The subproblem solver failed or the functions became non-finite.
    NumericalError,
    /// The time budget ran out.
    TimeLimit,
    /// The user interrupted the solve.
    Interrupted,
    /// A start of the multi-start stopped part-way: at the screening
    /// tolerance its objective was too far above the lowest start's
    /// ([`crate::pipeline::screen`]). Never the status of a whole solve
    /// (the start that beat it gives the solve its outcome).
    ScreenedOut,
    /// A start of the multi-start whose result is not used, whether or not
    /// it finished: the first start's converged path has its peak at the
    /// momentum floor, which no path can go below
    /// ([`crate::pipeline::starts::settles`]). Never the status of a whole
    /// solve.
    Skipped,
}

impl SolveStatus {
    /// The status of an SQP outcome, before verification.
    pub fn of_sqp(s: zpm_solver::Status) -> Self {
        use zpm_solver::Status as S;
        match s {
            S::Converged => SolveStatus::Converged,
            S::IterationLimit => SolveStatus::IterationLimit,
            S::Stalled => SolveStatus::Stalled,
            S::LineSearchFailed => SolveStatus::LineSearchFailed,
            S::SubproblemInfeasible => SolveStatus::SubproblemInfeasible,
            S::NumericalError => SolveStatus::NumericalError,
            S::TimeLimit => SolveStatus::TimeLimit,
            S::Interrupted => SolveStatus::Interrupted,
            S::Screened => SolveStatus::ScreenedOut,
        }
    }

    /// The status of a solve: the SQP's, with a converged one that
    /// propagation does not confirm downgraded to `not-verified`.
    pub fn of(s: zpm_solver::Status, verified: bool) -> Self {
        match Self::of_sqp(s) {
            SolveStatus::Converged if !verified => SolveStatus::NotVerified,
            other => other,
        }
    }

    /// The `status` string of the trajectory file.
    pub fn as_str(self) -> &'static str {
        match self {
            SolveStatus::Converged => "converged",
            SolveStatus::NotVerified => "not-verified",
            SolveStatus::MeshBudget => "mesh-budget",
            SolveStatus::SubproblemInfeasible => "subproblem-infeasible",
            SolveStatus::PeakAboveLimit => "peak-above-limit",
            SolveStatus::DriveAboveLimit => "drive-above-limit",
            SolveStatus::BelowMomentumFloor => "below-momentum-floor",
            SolveStatus::FinalMomentumUnreachable => "final-momentum-unreachable",
            SolveStatus::IterationLimit => "iteration-limit",
            SolveStatus::Stalled => "stalled",
            SolveStatus::LineSearchFailed => "line-search-failed",
            SolveStatus::NumericalError => "numerical-error",
            SolveStatus::TimeLimit => "time-limit",
            SolveStatus::Interrupted => "interrupted",
            SolveStatus::ScreenedOut => "screened-out",
            SolveStatus::Skipped => "skipped",
        }
    }

    /// Whether the budget ran out or the user interrupted the solve.
    pub fn is_cut_short(self) -> bool {
        matches!(self, SolveStatus::TimeLimit | SolveStatus::Interrupted)
    }

    /// Whether the SQP itself converged (verified or not).
    pub fn sqp_converged(self) -> bool {
        matches!(
            self,
            SolveStatus::Converged | SolveStatus::NotVerified | SolveStatus::MeshBudget
        )
    }

    /// Whether a start of the multi-start was stopped for another start's
    /// sake (`screened-out`, `skipped`): the other's outcome is the solve's.
    pub fn stopped_for_another(self) -> bool {
        matches!(self, SolveStatus::ScreenedOut | SolveStatus::Skipped)
    }

    /// Whether the path is a verified optimum: of the problem, or (for a
    /// peak above the limit) of its minimum peak without the limit.
    pub fn optimum_verified(self) -> bool {
        matches!(self, SolveStatus::Converged | SolveStatus::PeakAboveLimit)
    }

    /// Whether the solve ended the search: a verified optimum, an
    /// infeasible subproblem, a minimum peak above the limit, drive limits
    /// below the least scale the turn needs, a limit below the momentum
    /// floor, or a final momentum that conservation contradicts.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            SolveStatus::Converged
                | SolveStatus::SubproblemInfeasible
                | SolveStatus::PeakAboveLimit
                | SolveStatus::DriveAboveLimit
                | SolveStatus::BelowMomentumFloor
                | SolveStatus::FinalMomentumUnreachable
        )
    }
}

impl std::fmt::Display for SolveStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}
