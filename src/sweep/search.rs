//! Bisection searches: the shortest duration, or the largest angle, at
//! which a case has a verified path with the gyros' momentum `cmg.h0_Nms`.
//!
//! Feasibility is taken as monotone in the searched value (a longer
//! duration, a smaller angle, never needs more momentum), which the
//! bracket ends confirm: the search first solves at both ends. A probe
//! "has a path" when its solve converges and propagation verifies it;
//! any other status counts as no path found (which is not a proof that
//! none exists: each probe's status is kept).

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::pipeline::{Solve, SolveStatus};
use crate::problem::Problem;
use crate::sweep::spec::{Case, Search, SearchKind, SweepSpec, set_key};

/// How a search ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SearchOutcome {
    /// A bracket narrower than the tolerance: a path at `feasible_at`,
    /// none found at `infeasible_at`.
    Found,
    /// A path already at the easy end of the interval's other side (the
    /// shortest duration's `from`, the largest angle's `to`).
    AtLimit,
    /// No path found even at the interval's easy end.
    NoneInInterval,
}

/// One solve of a search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Probe {
    /// The searched key's value (s or deg).
    pub value: f64,
    /// Its solve's status.
    pub status: SolveStatus,
    /// Peak `|h|` on the dense grid (N·m·s), when the solve produced a
    /// path.
    #[serde(rename = "peak_Nms")]
    pub peak_nms: Option<f64>,
}

/// A search's answer and its evidence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchResult {
    /// The searched key.
    pub key: String,
    /// How it ended.
    pub outcome: SearchOutcome,
    /// The value of the path found closest to the limit (the answer).
    pub feasible_at: Option<f64>,
    /// The value next to it where no path was found.
    pub infeasible_at: Option<f64>,
    /// The bracket's width goal.
    pub tolerance: f64,
    /// Every probe, in the order solved.
    pub probes: Vec<Probe>,
}

/// What a probe function returns: the solve (`None` when interrupted).
pub type ProbeSolve = Option<Solve>;

/// Run `search` on `case`: `solve` is called with each probe's problem
/// and returns its solve (or `None` when interrupted, which ends the
/// search with `None`). Returns the result and the solve at the answer.
///
/// # Errors
/// A problem-file error of a probe's value (named as the case).
pub fn run(
    spec: &SweepSpec,
    case: &Case,
    search: &Search,
    mut solve: impl FnMut(Problem) -> ProbeSolve,
) -> Result<Option<(SearchResult, Option<Solve>)>, crate::error::InputError> {
    let base = spec.case_json(case)?;
    let mut probes = Vec::new();
    let mut probe = |value: f64| -> Result<Option<(bool, Solve)>, crate::error::InputError> {
        let mut v = base.clone();
        set_key(&mut v, search.key(), Value::from(value))
            .map_err(|m| crate::error::InputError::new(&spec.case_path(case), search.key(), m))?;
        let p = Problem::from_json_str(&spec.case_path(case), &v.to_string())?;
        let Some(r) = solve(p) else {
            return Ok(None);
        };
        let feasible = r.status == SolveStatus::Converged;
        probes.push(Probe {
            value,
            status: r.status,
            peak_nms: (r.status.sqp_converged()).then(|| r.peak_dense_nms()),
        });
        Ok(Some((feasible, r)))
    };
    // The easy end has the most room (longest duration, smallest angle).
    let (easy, hard) = match search.kind {
        SearchKind::ShortestDuration => (search.to, search.from),
        SearchKind::LargestAngle => (search.from, search.to),
    };
    let Some((ok_easy, r_easy)) = probe(easy)? else {
        return Ok(None);
    };
    let result = |outcome, feasible_at, infeasible_at, probes| SearchResult {
        key: search.key().into(),
        outcome,
        feasible_at,
        infeasible_at,
        tolerance: search.tolerance,
        probes,
    };
    if !ok_easy {
        return Ok(Some((
            result(SearchOutcome::NoneInInterval, None, Some(easy), probes),
            None,
        )));
    }
    let Some((ok_hard, r_hard)) = probe(hard)? else {
        return Ok(None);
    };
    if ok_hard {
        return Ok(Some((
            result(SearchOutcome::AtLimit, Some(hard), None, probes),
            Some(r_hard),
        )));
    }
    // Invariant: a path at `good`, none found at `bad`.
    let (mut good, mut bad, mut best) = (easy, hard, r_easy);
    while (good - bad).abs() > search.tolerance {
        let mid = 0.5 * (good + bad);
        // Adjacent doubles: a tolerance below their spacing cannot be met,
        // and bisecting further would probe the same value for ever.
        if mid == good || mid == bad {
            break;
        }
        let Some((ok, r)) = probe(mid)? else {
            return Ok(None);
        };
        if ok {
            good = mid;
            best = r;
        } else {
            bad = mid;
        }
    }
    Ok(Some((
        result(SearchOutcome::Found, Some(good), Some(bad), probes),
        Some(best),
    )))
}
