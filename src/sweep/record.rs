//! One line of `cases.jsonl` per case, and the file itself: appended and
//! flushed one whole line at a time, so that a killed sweep loses only the
//! cases in flight; read back to resume (a torn last line is dropped).

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::analysis::bounds;
use crate::error::{InputError, ZpmError};
use crate::pipeline::{Solve, SolveStatus};
use crate::problem::Problem;
use crate::report::audit::Verdict;
use crate::sweep::search::SearchResult;
use crate::sweep::spec::{Case, SweepSpec};

/// How a case that produced no solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CaseFailure {
    /// The case's problem is not a valid problem file (exit code 2 of a
    /// `zpm solve`).
    Invalid,
    /// The solver refused the transcription's set-up.
    SolverError,
    /// The solve panicked (a bug: the message is kept).
    Panic,
}

/// A case's outcome: the solve's status, or why there was none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum CaseStatus {
    /// The solve ended with this status.
    Solve(SolveStatus),
    /// No solve.
    Failure(CaseFailure),
}

impl CaseStatus {
    /// The status word.
    pub fn as_str(self) -> &'static str {
        match self {
            CaseStatus::Solve(s) => s.as_str(),
            CaseStatus::Failure(CaseFailure::Invalid) => "invalid",
            CaseStatus::Failure(CaseFailure::SolverError) => "solver-error",
            CaseStatus::Failure(CaseFailure::Panic) => "panic",
        }
    }
}

/// One case's line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseRecord {
    /// The case's index in the sweep's order.
    pub case: usize,
    /// Its axis values (key path → value).
    pub values: Value,
    /// Outcome.
    pub status: CaseStatus,
    /// Whether propagation verified the path.
    pub verified: bool,
    /// The objective of the solve (SI, unit as the trajectory file's).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub objective: Option<f64>,
    /// Peak `|h|` on the dense grid (N·m·s).
    #[serde(rename = "peak_Nms")]
    pub peak_nms: Option<f64>,
    /// Peak `|h|` of the propagated path (N·m·s).
    #[serde(rename = "propagated_peak_Nms")]
    pub propagated_peak_nms: Option<f64>,
    /// `peak / k_min` (N·m·s per gyro).
    #[serde(rename = "per_gyro_peak_Nms")]
    pub per_gyro_peak_nms: Option<f64>,
    /// `k_min` of the case's array.
    pub k_min: Option<f64>,
    /// The array's capacity `k_min h0` when `cmg.h0_Nms` is set (N·m·s).
    #[serde(rename = "capacity_Nms")]
    pub capacity_nms: Option<f64>,
    /// Analytic per-gyro bound without torque (N·m·s).
    #[serde(rename = "bound_no_torque_Nms")]
    pub bound_no_torque_nms: Option<f64>,
    /// Analytic per-gyro bound with gravity gradient (N·m·s).
    #[serde(rename = "bound_gravity_gradient_Nms")]
    pub bound_gravity_gradient_nms: Option<f64>,
    /// The analytic per-gyro bound of the case's own column (N·m·s).
    #[serde(rename = "bound_Nms")]
    pub bound_nms: Option<f64>,
    /// `per_gyro_peak / bound` on the case's own column.
    pub ratio: Option<f64>,
    /// The audit's verdict on the bound (`undecided` without a verified
    /// path).
    pub verdict: Option<Verdict>,
    /// SQP iterations, all starts and meshes.
    pub iterations: Option<usize>,
    /// LG nodes of the final mesh.
    pub nodes: Option<usize>,
    /// Wall time of the case (s); left out of deterministic outputs.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub time_s: Option<f64>,
    /// The search's result, for a search sweep.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub search: Option<SearchResult>,
    /// Why the case failed, for `invalid`, `solver-error` and `panic`.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub error: Option<String>,
    /// Set when the case was re-solved from a shorter case's held path
    /// ([`crate::sweep::duration::reseed`]).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub seeded: Option<crate::sweep::duration::Seeded>,
}

/// `Some(x)` for a finite `x`: no NaN or ∞ reaches a file.
pub fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

impl CaseRecord {
    /// Whether the case's solve converged and propagation verified it (a
    /// `verified` path of another status is feasible, its optimality not
    /// certified).
    pub fn converged(&self) -> bool {
        self.status == CaseStatus::Solve(SolveStatus::Converged)
    }

    /// A case without a solve.
    pub fn failed(case: &Case, failure: CaseFailure, error: String) -> Self {
        Self {
            case: case.index,
            values: case.values_json(),
            status: CaseStatus::Failure(failure),
            verified: false,
            objective: None,
            peak_nms: None,
            propagated_peak_nms: None,
            per_gyro_peak_nms: None,
            k_min: None,
            capacity_nms: None,
            bound_no_torque_nms: None,
            bound_gravity_gradient_nms: None,
            bound_nms: None,
            ratio: None,
            verdict: None,
            iterations: None,
            nodes: None,
            time_s: None,
            search: None,
            error: Some(error),
            seeded: None,
        }
    }

    /// A case's bounds and array, before (or without) a solve.
    pub fn of_problem(case: &Case, p: &Problem, status: SolveStatus) -> Self {
        let b = bounds::compute(p);
        let mut r = Self::failed(case, CaseFailure::Invalid, String::new());
        r.status = CaseStatus::Solve(status);
        r.error = None;
        r.k_min = finite(p.cmg.k_min);
        r.capacity_nms = p.cmg.h0_nms.and_then(|h0| finite(h0 * p.cmg.k_min));
        r.bound_no_torque_nms = finite(b.no_torque.h0_min_nms);
        r.bound_gravity_gradient_nms = finite(b.gravity_gradient.h0_min_nms);
        r.bound_nms = if p.gravity_gradient {
            r.bound_gravity_gradient_nms
        } else {
            r.bound_no_torque_nms
        };
        r
    }

    /// A solved case.
    pub fn solved(case: &Case, r: &Solve) -> Self {
        let mut rec = Self::of_problem(case, &r.problem, r.status);
        let verified = r.optimum_verified();
        rec.verified = r.verification.passed;
        rec.objective = finite(r.plan.objective_si());
        rec.peak_nms = finite(r.peak_dense_nms());
        rec.propagated_peak_nms = finite(r.verification.propagated_peak_momentum_nms);
        rec.per_gyro_peak_nms = finite(r.per_gyro_peak_nms());
        rec.ratio = finite(r.per_gyro_peak_nms() / r.bound_nms());
        rec.verdict = Some(Verdict::classify(rec.ratio.unwrap_or(f64::NAN), verified));
        let meshes: usize = r.mesh_history.iter().map(|m| m.iterations).sum();
        let starts: usize = r
            .starts
            .iter()
            .filter(|s| !s.chosen)
            .map(|s| s.iterations)
            .sum();
        rec.iterations = Some(if r.mesh_history.is_empty() {
            r.plan.solution.iterations
        } else {
            meshes + starts
        });
        rec.nodes = Some(r.plan.zocp.mesh.total_nodes());
        rec
    }
}

/// The `cases.jsonl` of a run folder.
pub fn cases_file(dir: &Path) -> PathBuf {
    dir.join("cases.jsonl")
}

/// The records of a `cases.jsonl`, one per line, and the byte length of
/// its whole lines (a torn last line, from a kill during its write, is not
/// counted). A missing file has none.
///
/// # Errors
/// An [`InputError`] for a line that is whole but not a record.
pub fn read(path: &Path) -> Result<(Vec<CaseRecord>, u64), InputError> {
    let text = match std::fs::read(path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), 0)),
        Err(e) => return Err(InputError::new(path, "(file)", format!("cannot read: {e}"))),
    };
    let whole = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let body = std::str::from_utf8(&text[..whole])
        .map_err(|_| InputError::new(path, "(file)", "expected UTF-8 JSON lines"))?;
    let mut records = Vec::new();
    for (n, line) in body.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let rec: CaseRecord = serde_json::from_str(line).map_err(|e| {
            InputError::new(
                path,
                format!("line {}", n + 1),
                format!("not a case record: {e}"),
            )
        })?;
        records.push(rec);
    }
    Ok((records, whole as u64))
}

/// The records of a run folder that belong to `spec`, by case index; a
/// record whose values differ from the spec's case says the folder holds
/// another sweep.
///
/// # Errors
/// As [`read`], and for a record of another sweep.
pub fn read_done(
    spec: &SweepSpec,
    path: &Path,
) -> Result<(BTreeMap<usize, CaseRecord>, u64), InputError> {
    let (records, whole) = read(path)?;
    let mut done = BTreeMap::new();
    for rec in records {
        let same = rec.case < spec.case_count() && spec.case(rec.case).values_json() == rec.values;
        if !same {
            return Err(InputError::new(
                path,
                format!("case {}", rec.case),
                format!(
                    "holds values {} that are not case {} of {}: another sweep's output (use another --out)",
                    rec.values,
                    rec.case,
                    spec.path.display()
                ),
            ));
        }
        done.insert(rec.case, rec);
    }
    Ok((done, whole))
}

/// Appends records to a `cases.jsonl`, one whole line per write.
pub struct Appender {
    path: PathBuf,
    file: std::fs::File,
}

impl Appender {
    /// Open `path` for appending after its first `whole` bytes (dropping a
    /// torn last line).
    ///
    /// # Errors
    /// A [`ZpmError::Write`] when the file cannot be opened.
    pub fn open(path: &Path, whole: u64) -> Result<Self, ZpmError> {
        let wrap = |source| ZpmError::Write {
            path: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(wrap)?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(wrap)?;
        if file.metadata().map_err(wrap)?.len() > whole {
            file.set_len(whole).map_err(wrap)?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Append one record as one line and flush it to the file.
    ///
    /// # Errors
    /// A [`ZpmError::Write`].
    pub fn append(&mut self, rec: &CaseRecord) -> Result<(), ZpmError> {
        let wrap = |source| ZpmError::Write {
            path: self.path.clone(),
            source,
        };
        let mut line =
            serde_json::to_string(rec).map_err(|e| wrap(std::io::Error::other(e.to_string())))?;
        line.push('\n');
        self.file.write_all(line.as_bytes()).map_err(wrap)?;
        self.file.flush().map_err(wrap)
    }
}

/// Rewrite `path` with `records` in case order (atomically): a finished
/// run's file does not depend on which case ended first.
///
/// # Errors
/// A [`ZpmError::Write`].
pub fn write_sorted(path: &Path, records: &BTreeMap<usize, CaseRecord>) -> Result<(), ZpmError> {
    let mut text = String::new();
    for rec in records.values() {
        let line = serde_json::to_string(rec).map_err(|e| ZpmError::Write {
            path: path.to_path_buf(),
            source: std::io::Error::other(e.to_string()),
        })?;
        text.push_str(&line);
        text.push('\n');
    }
    crate::report::output::write_atomic(path, text.as_bytes())
}
