//! Sweeps: one base problem solved over axes of problem-file key paths
//! ([`spec`]), each case as `zpm solve` solves it, one JSON line per case
//! in `cases.jsonl` ([`record`]), resumable, across the machine's cores,
//! sliced into shards for job arrays ([`shard`]) and merged back; an
//! optional bisection per case ([`search`]); a summary and maps
//! ([`summary`]), with the cases a shorter case proves only local
//! ([`duration`]).

pub mod duration;
pub mod record;
pub mod search;
pub mod shard;
pub mod spec;
pub mod summary;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Instant;

pub use record::{CaseFailure, CaseRecord, CaseStatus};
pub use shard::Shard;
pub use spec::{Case, SweepSpec};

use crate::error::ZpmError;
use crate::pipeline::{self, SolveStatus, interrupt};
use crate::problem::Problem;
use crate::report::{plots, trajectory_file};

/// How a sweep runs.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output folder (a shard writes into `OUT/shard-I-of-N`).
    pub out: PathBuf,
    /// Cases solved at once.
    pub jobs: usize,
    /// The slice of the cases to solve, if sharded.
    pub shard: Option<Shard>,
    /// Keep each case's trajectory files (also the spec's
    /// `keep_trajectories`).
    pub keep_trajectories: bool,
    /// Per-case override of `solver.time_limit_s` (s).
    pub time_limit_s: Option<f64>,
    /// Leave wall times out of the records (for committed results).
    pub deterministic: bool,
    /// Draw a progress bar on stderr.
    pub progress: bool,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The run folder.
    pub dir: PathBuf,
    /// Cases of this run's slice.
    pub cases: usize,
    /// Already in `cases.jsonl` when the run began.
    pub resumed: usize,
    /// Solved by this run.
    pub solved: usize,
    /// Every record of the slice so far, by case.
    pub records: BTreeMap<usize, CaseRecord>,
    /// Whether the run was interrupted (cases in flight are not recorded).
    pub interrupted: bool,
}

/// Run (or resume) `spec` with `opts`: the slice's cases not yet in
/// `cases.jsonl` are solved on `opts.jobs` threads and appended as they
/// end; a finished run rewrites the file in case order and writes the
/// summary.
///
/// # Errors
/// An output folder holding another sweep's records, or a file that cannot
/// be written.
pub fn run(spec: &SweepSpec, opts: &RunOptions) -> Result<RunOutcome, ZpmError> {
    let dir = match opts.shard {
        Some(s) => opts.out.join(s.folder()),
        None => opts.out.clone(),
    };
    let path = record::cases_file(&dir);
    let (mut done, whole) = record::read_done(spec, &path)?;
    let slice: Vec<Case> = spec
        .cases()
        .into_iter()
        .filter(|c| opts.shard.is_none_or(|s| s.holds(c.index)))
        .collect();
    let resumed = done.len();
    let todo: Vec<&Case> = slice
        .iter()
        .filter(|c| !done.contains_key(&c.index))
        .collect();
    let mut appender = record::Appender::open(&path, whole)?;
    let bar = progress_bar(opts.progress, slice.len(), resumed);
    let flag = interrupt::handle();
    let next = AtomicUsize::new(0);
    let jobs = opts.jobs.clamp(1, todo.len().max(1));
    let (tx, rx) = mpsc::channel::<CaseRecord>();
    let mut failed = done.values().filter(|r| !r.converged()).count();
    let mut solved = 0;
    let mut write_error = None;
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            let tx = tx.clone();
            let (todo, next, flag, dir) = (&todo, &next, &flag, &dir);
            scope.spawn(move || {
                while !flag.is_raised() {
                    let Some(case) = todo.get(next.fetch_add(1, Ordering::Relaxed)) else {
                        break;
                    };
                    let rec = solve_case(spec, case, opts, dir);
                    if let Some(rec) = rec
                        && tx.send(rec).is_err()
                    {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for rec in rx {
            if write_error.is_none()
                && let Err(e) = appender.append(&rec)
            {
                write_error = Some(e);
                flag.raise();
            }
            failed += usize::from(!rec.converged());
            solved += 1;
            if let Some(b) = &bar {
                b.inc(1);
                b.set_message(format!("{failed} not converged"));
            }
            done.insert(rec.case, rec);
        }
    });
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if let Some(e) = write_error {
        return Err(e);
    }
    let interrupted = flag.is_raised();
    if !interrupted && done.len() == slice.len() && spec.search.is_none() {
        // The cases a shorter one proves local, re-solved from its path.
        let time_limit = opts.time_limit_s;
        let solve = |mut p: Problem| {
            if let Some(t) = time_limit {
                p.time_limit_s = t;
            }
            pipeline::run_on(p, None, false, 1).ok()
        };
        let keep = opts.keep_trajectories || spec.keep_trajectories;
        for (mut rec, r) in duration::reseed(spec, &done, &solve) {
            if keep && let Err(e) = keep_files(&r, &dir, &spec.case(rec.case)) {
                rec.error = Some(e.to_string());
            }
            appender.append(&rec)?;
            done.insert(rec.case, rec);
        }
    }
    let interrupted = flag.is_raised();
    if !interrupted && done.len() == slice.len() {
        record::write_sorted(&path, &done)?;
        summary::write(spec, &done, &dir)?;
    }
    Ok(RunOutcome {
        dir,
        cases: slice.len(),
        resumed,
        solved,
        records: done,
        interrupted,
    })
}

/// A progress bar over `total` cases, `done` of them already done.
fn progress_bar(show: bool, total: usize, done: usize) -> Option<indicatif::ProgressBar> {
    if !show {
        return None;
    }
    let bar = indicatif::ProgressBar::new(total as u64);
    let style = indicatif::ProgressStyle::with_template(
        "{bar:40} {pos}/{len} cases, {msg}, {elapsed} elapsed, {eta} left",
    )
    .map(|s| s.progress_chars("█▉ "));
    if let Ok(s) = style {
        bar.set_style(s);
    }
    bar.set_position(done as u64);
    bar.set_message("0 not converged");
    Some(bar)
}

/// Solve one case (its search, for a search sweep); `None` when it was
/// interrupted (not recorded: a resumed run solves it again). A panic is
/// caught and recorded, so that one bad case cannot end the sweep.
fn solve_case(spec: &SweepSpec, case: &Case, opts: &RunOptions, dir: &Path) -> Option<CaseRecord> {
    let clock = Instant::now();
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        solve_unguarded(spec, case, opts, dir)
    }));
    let mut rec = match outcome {
        Ok(rec) => rec?,
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| (*s).to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "panic".into());
            CaseRecord::failed(case, CaseFailure::Panic, msg)
        }
    };
    if !opts.deterministic {
        rec.time_s = Some(clock.elapsed().as_secs_f64());
    }
    Some(rec)
}

fn solve_unguarded(
    spec: &SweepSpec,
    case: &Case,
    opts: &RunOptions,
    dir: &Path,
) -> Option<CaseRecord> {
    let mut p = match spec.case_problem(case) {
        Ok(p) => p,
        Err(e) => {
            return Some(CaseRecord::failed(
                case,
                CaseFailure::Invalid,
                e.to_string(),
            ));
        }
    };
    if let Some(t) = opts.time_limit_s {
        p.time_limit_s = t;
    }
    let keep = opts.keep_trajectories || spec.keep_trajectories;
    let Some(search) = &spec.search else {
        let r = match pipeline::run_on(p, None, false, 1) {
            Ok(r) => r,
            Err(e) => {
                return Some(CaseRecord::failed(
                    case,
                    CaseFailure::SolverError,
                    e.to_string(),
                ));
            }
        };
        if r.status == SolveStatus::Interrupted {
            return None;
        }
        let mut rec = CaseRecord::solved(case, &r);
        if keep && let Err(e) = keep_files(&r, dir, case) {
            rec.error = Some(e.to_string());
        }
        return Some(rec);
    };
    let mut solver_error = None;
    let time_limit = opts.time_limit_s;
    let probe = |mut q: Problem| {
        if let Some(t) = time_limit {
            q.time_limit_s = t;
        }
        match pipeline::run_on(q, None, false, 1) {
            Ok(r) if r.status == SolveStatus::Interrupted => None,
            Ok(r) => Some(r),
            Err(e) => {
                solver_error = Some(e);
                None
            }
        }
    };
    let found = search::run(spec, case, search, probe);
    if let Some(e) = solver_error {
        return Some(CaseRecord::failed(
            case,
            CaseFailure::SolverError,
            e.to_string(),
        ));
    }
    let (result, best) = match found {
        Ok(Some(x)) => x,
        Ok(None) => return None,
        Err(e) => {
            return Some(CaseRecord::failed(
                case,
                CaseFailure::Invalid,
                e.to_string(),
            ));
        }
    };
    let mut rec = match &best {
        Some(r) => CaseRecord::solved(case, r),
        None => {
            let status = result
                .probes
                .first()
                .map_or(SolveStatus::NumericalError, |q| q.status);
            CaseRecord::of_problem(case, &p, status)
        }
    };
    if keep
        && let Some(r) = &best
        && let Err(e) = keep_files(r, dir, case)
    {
        rec.error = Some(e.to_string());
    }
    rec.search = Some(result);
    Some(rec)
}

/// A case's trajectory files, in `DIR/cases/INDEX/`.
fn keep_files(r: &pipeline::Solve, dir: &Path, case: &Case) -> Result<(), ZpmError> {
    let out = dir.join("cases").join(case.index.to_string());
    trajectory_file::write(r, &out)?;
    plots::figure(r, &out, "trajectory", &plots::title(r))?;
    Ok(())
}

/// What a merge found.
#[derive(Debug, Clone)]
pub struct MergeOutcome {
    /// The records, by case.
    pub records: BTreeMap<usize, CaseRecord>,
    /// The files read.
    pub files: Vec<PathBuf>,
}

/// Join the `cases.jsonl` files under `dirs` (each folder's own and its
/// `shard-*` folders') into `out`: every case of `spec` exactly once, in
/// case order, then the summary.
///
/// # Errors
/// A [`ZpmError::Usage`] naming the missing or doubled cases; a read or
/// write error.
pub fn merge(spec: &SweepSpec, dirs: &[PathBuf], out: &Path) -> Result<MergeOutcome, ZpmError> {
    let mut files = Vec::new();
    for d in dirs {
        let own = record::cases_file(d);
        if own.exists() {
            files.push(own);
        }
        let mut shards: Vec<PathBuf> = std::fs::read_dir(d)
            .map_err(|e| ZpmError::Usage(format!("--merge: {}: cannot read: {e}", d.display())))?
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| {
                p.is_dir()
                    && p.file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with("shard-"))
            })
            .map(|p| record::cases_file(&p))
            .filter(|p| p.exists())
            .collect();
        shards.sort();
        files.extend(shards);
    }
    let mut records = BTreeMap::new();
    let mut doubled = Vec::new();
    for f in &files {
        let (done, _) = record::read_done(spec, f)?;
        for (k, rec) in done {
            if records.insert(k, rec).is_some() {
                doubled.push(k);
            }
        }
    }
    let missing: Vec<usize> = (0..spec.case_count())
        .filter(|k| !records.contains_key(k))
        .collect();
    if !missing.is_empty() || !doubled.is_empty() {
        return Err(ZpmError::Usage(format!(
            "--merge: {} of {} cases missing{}, {} doubled{} (in {} files)",
            missing.len(),
            spec.case_count(),
            list(&missing),
            doubled.len(),
            list(&doubled),
            files.len()
        )));
    }
    record::write_sorted(&record::cases_file(out), &records)?;
    summary::write(spec, &records, out)?;
    Ok(MergeOutcome { records, files })
}

/// ` (1, 5, 9, …)` for a non-empty list.
fn list(v: &[usize]) -> String {
    if v.is_empty() {
        return String::new();
    }
    let shown: Vec<String> = v.iter().take(10).map(usize::to_string).collect();
    let more = if v.len() > 10 { ", …" } else { "" };
    format!(" ({}{more})", shown.join(", "))
}
