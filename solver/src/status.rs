//! How a solve ended. A leaf module: every layer reports its outcome in
//! these terms, and numerical outcomes are statuses, never errors.

/// How an SQP run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Status {
    /// KKT residuals below tolerance.
    Converged,
    /// Iteration limit reached.
    IterationLimit,
    /// The KKT residual did not halve over
    /// [`crate::Settings::stall_window`] iterations.
    Stalled,
    /// No acceptable step along the search direction.
    LineSearchFailed,
    /// A subproblem was proven infeasible and restoration could not reduce
    /// the violation: the problem is likely infeasible.
    SubproblemInfeasible,
    /// The subproblem solver failed, or the functions returned non-finite
    /// values.
    NumericalError,
    /// The wall-time budget ([`crate::Settings::time_limit_s`]) ran out.
    TimeLimit,
    /// The caller's interrupt flag ([`crate::Settings::interrupt`]) was set.
    Interrupted,
    /// The caller's checkpoint ([`crate::Settings::checkpoint`]) stopped
    /// the run part-way.
    Screened,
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
            Status::TimeLimit => "time-limit",
            Status::Interrupted => "interrupted",
            Status::Screened => "screened",
        }
    }

    /// Whether the run stopped because the caller's budget or interrupt
    /// ended it (not because of the problem).
    pub fn is_cut_short(self) -> bool {
        matches!(self, Status::TimeLimit | Status::Interrupted)
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}
