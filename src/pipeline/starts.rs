//! Multi-start: the problem solved on its first mesh from a deterministic
//! set of diverse starts (two at a time on two cores), the best converged
//! one kept for refinement. Why: the ZPM problems have several local
//! optima (the two senses of a 180° turn, paths that use the gravity
//! gradient differently), and an SQP finds the one nearest its start. A
//! reverse-sense start that is the mirror image of a direct one
//! ([`mirror`](crate::pipeline::mirror)) is not solved: its run would be
//! the image of that start's, with the same objective and peak; and a
//! start clearly above the others part-way is stopped there
//! ([`screen`](crate::pipeline::screen)). Once the first start's path has
//! its peak at the momentum floor, the others are not solved to their end
//! ([`settles`]).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use serde::Serialize;
use zpm_solver::{Checkpoint, Mesh, Settings, SolverError};

use crate::ocp::{self, GuessKind, Sense, Start};
use crate::pipeline::screen::{Hold, Screen};
use crate::pipeline::{Solve, SolveStatus, mirror, refine, run_from};
use crate::problem::Problem;

/// What one start reached on the first mesh.
#[derive(Debug, Clone, Serialize)]
pub struct StartRecord {
    /// The start.
    #[serde(flatten)]
    pub start: Start,
    /// Its outcome on the first mesh (verification included).
    pub status: SolveStatus,
    /// Its objective (SI).
    pub objective: f64,
    /// Its peak `|h|` at the state points (N·m·s).
    #[serde(rename = "peak_nodes_Nms")]
    pub peak_nodes_nms: f64,
    /// Its peak `|h|` on the dense grid (N·m·s).
    #[serde(rename = "peak_dense_Nms")]
    pub peak_dense_nms: f64,
    /// SQP iterations.
    pub iterations: usize,
    /// SQP wall time (s), without the time it waited at the screening (with
    /// the iterations a screened-out start ran past its checkpoint).
    pub time_s: f64,
    /// Whether the refinement continued from it.
    pub chosen: bool,
    /// The start (index in `solver.starts`) whose mirror image this start
    /// is: not solved, its outcome that start's by symmetry (iterations
    /// and time 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mirror_of: Option<usize>,
}

impl StartRecord {
    /// The record of start `start`'s solve `r`; a skipped start's has no
    /// objective, peaks or iterations (`NaN`, written `null`, and 0): it
    /// was stopped wherever it had got to.
    fn of(start: Start, r: &Solve) -> Self {
        let skipped = r.status == SolveStatus::Skipped;
        let value = |v: f64| if skipped { f64::NAN } else { v };
        Self {
            start,
            status: r.status,
            objective: value(r.plan.objective_si()),
            peak_nodes_nms: value(r.plan.peak_nodes_nms()),
            peak_dense_nms: value(r.peak_dense_nms()),
            iterations: if skipped {
                0
            } else {
                r.plan.solution.iterations
            },
            time_s: r.time_s,
            chosen: false,
            mirror_of: None,
        }
    }
}

/// For each start, the earlier direct-sense start of the same guess whose
/// mirror image it is ([`mirror::is_mirror`]), if any.
pub fn mirrors(p: &Problem, mesh: &Mesh, starts: &[Start]) -> Vec<Option<usize>> {
    starts
        .iter()
        .enumerate()
        .map(|(j, s)| {
            if s.sense != Sense::Reverse {
                return None;
            }
            let i = starts[..j]
                .iter()
                .position(|d| d.sense == Sense::Direct && d.guess == s.guess)?;
            mirror::is_mirror(p, mesh, s.guess).then_some(i)
        })
        .collect()
}

/// Solve one start on `mesh`: the analytic guess, or for the torque-free
/// start the same problem without environment torques first, whose
/// optimum is the guess; `checkpoint` (the screening) in the start's own
/// solve only.
fn solve_start(
    p: &Problem,
    mesh: &Mesh,
    start: Start,
    settings: &Settings,
    checkpoint: Checkpoint,
) -> Result<Solve, SolverError> {
    let units = ocp::Units::of(p);
    let mut spent_s = 0.0;
    let guess = if start.guess == GuessKind::TorqueFree {
        // Torque-free: no environment torque of any kind.
        let mut free = p.clone();
        free.gravity_gradient = false;
        free.aero = None;
        free.disturbance_torque_nm = nalgebra::Vector3::zeros();
        let g = ocp::guess(&free, &units, GuessKind::SmoothEigenAxis, start.sense);
        let r = run_from(&free, Some(mesh.clone()), start.sense, g, settings)?;
        spent_s = r.time_s;
        r.plan.solution.as_guess()
    } else {
        None
    };
    let guess = guess.unwrap_or_else(|| ocp::guess(p, &units, start.guess, start.sense));
    let screened = Settings {
        checkpoint: Some(checkpoint),
        ..settings.clone()
    };
    let mut r = run_from(p, Some(mesh.clone()), start.sense, guess, &screened)?;
    // The torque-free solve is part of this start's cost.
    r.time_s += spent_s;
    Ok(r)
}

/// Solve every start on `mesh` but the mirror images `mirror_of` names,
/// on up to `threads` threads, screened ([`screen`](crate::pipeline::screen)):
/// a start far above another at the screening tolerance stops there; when
/// the first start [`settles`] the multi-start, the others are `skipped`.
/// Each start's KKT residual must halve within `settings.stall_window`
/// iterations, [`START_STALL_WINDOW`] when that is unset.
/// Each solve and each screening decision is deterministic, so the
/// results do not depend on the scheduling. The solves in start order, a mirror image's the solve
/// of the start it mirrors with no time.
///
/// # Errors
/// The first [`SolverError`] of any start.
pub fn solve_all(
    p: &Problem,
    mesh: &Mesh,
    starts: &[Start],
    mirror_of: &[Option<usize>],
    settings: &Settings,
    threads: usize,
) -> Result<Vec<Solve>, SolverError> {
    let screen = screening(p, mirror_of, starts.len(), threads);
    solve_all_on(&screen, p, mesh, starts, mirror_of, settings, true)
}

/// The objective (SI) a start that [`settles`] the multi-start may carry
/// above the momentum floor, as a share of it. Why a bound: no start's
/// objective is below `1 − PEAK_FLOOR_MARGIN` times the floor, so the
/// other starts could lower the objective by at most this share and that
/// margin.
pub const SETTLE_SHARE: f64 = 1e-2;

/// Whether `first`, the first start's solve of `p`, settles the
/// multi-start: the objective is the peak momentum (its torque term a
/// regulariser), the momentum floor is positive, the SQP converged, the
/// optimised peak is within [`refine::PEAK_TOLERANCE`] of the floor and the
/// objective within [`SETTLE_SHARE`] of it. Why: no path has a peak below
/// the floor, so the other starts could lower only the torque regulariser
/// (docs/solver.md §11).
pub fn settles(p: &Problem, first: &Solve) -> bool {
    if ocp::objective_floor(p) <= 0.0 || !first.status.sqp_converged() {
        return false;
    }
    let floor_nms = crate::analysis::bounds::momentum_floor(p).floor_nms;
    first.plan.optimised_peak_nms().is_some_and(|peak| {
        peak <= floor_nms * (1.0 + refine::PEAK_TOLERANCE)
            && first.plan.objective_si() <= floor_nms * (1.0 + SETTLE_SHARE)
    })
}

/// The starts of `0..n` that are solved: all but the mirror images.
fn solved_starts(mirror_of: &[Option<usize>], n: usize) -> Vec<usize> {
    (0..n)
        .filter(|&i| mirror_of.get(i).copied().flatten().is_none())
        .collect()
}

/// The screening of `n` starts of `p` but the mirror images `mirror_of`
/// names, on `threads` slots, for [`solve_all_on`] (a caller may
/// [`Screen::reserve`] a slot of it for other work), with `p`'s
/// objective floor ([`ocp::objective_floor`]).
pub fn screening(
    p: &Problem,
    mirror_of: &[Option<usize>],
    n: usize,
    threads: usize,
) -> Arc<Screen> {
    Screen::above(
        solved_starts(mirror_of, n).len(),
        threads,
        ocp::objective_floor(p),
    )
}

/// [`solve_all`] on the slots of `screen` (from [`screening`] of the same
/// starts); with `settle`, the first solved start may settle the others
/// ([`settles`]).
///
/// # Errors
/// The first [`SolverError`] of any start (of the first alone when it
/// settles the others).
pub fn solve_all_on(
    screen: &Arc<Screen>,
    p: &Problem,
    mesh: &Mesh,
    starts: &[Start],
    mirror_of: &[Option<usize>],
    settings: &Settings,
    settle: bool,
) -> Result<Vec<Solve>, SolverError> {
    let settings = &Settings {
        stall_window: settings.stall_window.or(Some(START_STALL_WINDOW)),
        ..settings.clone()
    };
    // The screening numbers the solved starts 0, 1, … in start order.
    let solved = solved_starts(mirror_of, starts.len());
    let settle = settle && solved.len() > 1 && ocp::objective_floor(p) > 0.0;
    // The later starts stop once the first settles them; the outcome
    // depends on the first start's solve alone, never on the timing.
    let settled = &AtomicBool::new(false);
    let rest = settings.interrupt.clone().unwrap_or_default().child();
    let later = &Settings {
        interrupt: Some(rest.clone()),
        ..settings.clone()
    };
    let rest = &rest;
    let results: Vec<Option<Result<Solve, SolverError>>> = std::thread::scope(|scope| {
        let handles: Vec<_> = solved
            .iter()
            .enumerate()
            .map(|(k, &i)| {
                scope.spawn(move || {
                    let _hold = Hold::take(screen, k);
                    if k > 0 && settled.load(Ordering::SeqCst) {
                        return None;
                    }
                    let own = if settle && k > 0 { later } else { settings };
                    let r = solve_start(p, mesh, starts[i], own, screen.checkpoint(k));
                    if settle && k == 0 && r.as_ref().is_ok_and(|r| settles(p, r)) {
                        settled.store(true, Ordering::SeqCst);
                        rest.raise();
                    }
                    let objective = r
                        .as_ref()
                        .ok()
                        .filter(|r| r.status.sqp_converged())
                        .map(|r| r.plan.solution.objective);
                    screen.report(k, objective);
                    Some(r)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
            })
            .collect()
    });
    let results = if settled.load(Ordering::SeqCst) {
        skip_later(results)?
    } else {
        results
            .into_iter()
            .map(|r| {
                r.unwrap_or_else(|| {
                    Err(SolverError::InvalidProblem {
                        what: "a start was skipped unsettled".into(),
                    })
                })
            })
            .collect()
    };
    // The solved starts' results in start order, the mirrors between them.
    let mut results = results.into_iter();
    let mut solves: Vec<Solve> = Vec::with_capacity(starts.len());
    for j in 0..starts.len() {
        let solve = match mirror_of.get(j).copied().flatten() {
            // Invariant: a mirror names an earlier start, solved above.
            Some(i) if i < j => Solve {
                time_s: 0.0,
                ..solves[i].clone()
            },
            Some(_) => Err(SolverError::InvalidProblem {
                what: "a mirror image of a later start".into(),
            })?,
            None => results.next().ok_or_else(|| SolverError::InvalidProblem {
                what: "a start was not solved".into(),
            })??,
        };
        solves.push(solve);
    }
    Ok(solves)
}

/// The results of a settled multi-start ([`settles`]): the first start's
/// solve, then the others `skipped` (a copy of the first's where a start
/// never ran), each with the time it ran.
///
/// # Errors
/// The first start's [`SolverError`].
fn skip_later(
    results: Vec<Option<Result<Solve, SolverError>>>,
) -> Result<Vec<Result<Solve, SolverError>>, SolverError> {
    let mut results = results.into_iter();
    let first = results
        .next()
        .flatten()
        .ok_or_else(|| SolverError::InvalidProblem {
            what: "the settling start was not solved".into(),
        })??;
    let skipped = |r: Option<Result<Solve, SolverError>>| {
        let (base, time_s) = match r {
            Some(Ok(r)) => {
                let t = r.time_s;
                (r, t)
            }
            _ => (first.clone(), 0.0),
        };
        Ok(Solve {
            status: SolveStatus::Skipped,
            time_s,
            ..base
        })
    };
    let rest: Vec<_> = results.map(skipped).collect();
    Ok(std::iter::once(Ok(first)).chain(rest).collect())
}

/// Objectives within this relative amount are the same optimum: the
/// earlier start is kept (the SQP's tolerance leaves this much noise).
pub const SAME_OPTIMUM: f64 = 1e-6;

/// A start that has not halved its KKT residual in this many SQP iterations
/// stops as stalled: it is heading for a poor basin or none, and the other
/// starts are the better use of the time.
pub const START_STALL_WINDOW: usize = 50;

/// The index of the best start: the lowest objective among those whose SQP
/// converged (the earliest of those within [`SAME_OPTIMUM`] of it); else
/// the lowest objective among the flyable paths (verified by propagation,
/// the peak held: a stall can still end on a better path than another);
/// else the first not stopped for another start's sake
/// ([`SolveStatus::stopped_for_another`]), else the first.
pub fn best(solves: &[Solve]) -> usize {
    let converged = || {
        solves
            .iter()
            .enumerate()
            .filter(|(_, r)| r.status.sqp_converged())
    };
    let Some(lowest) = converged()
        .map(|(_, r)| r.plan.objective_si())
        .min_by(f64::total_cmp)
    else {
        let flyable = solves.iter().enumerate().filter(|(_, r)| {
            !r.status.stopped_for_another() && refine::flies(r) && r.plan.objective_si().is_finite()
        });
        if let Some((i, _)) =
            flyable.min_by(|a, b| a.1.plan.objective_si().total_cmp(&b.1.plan.objective_si()))
        {
            return i;
        }
        return solves
            .iter()
            .position(|r| !r.status.stopped_for_another())
            .unwrap_or(0);
    };
    let close = SAME_OPTIMUM * lowest.abs().max(f64::MIN_POSITIVE);
    converged()
        .find(|(_, r)| r.plan.objective_si() <= lowest + close)
        .map_or(0, |(i, _)| i)
}

/// The records of `solves`, `chosen` marking the start that was refined
/// and `mirror_of` the mirror images (not solved: no iterations, no time).
pub fn records(
    starts: &[Start],
    solves: &[Solve],
    mirror_of: &[Option<usize>],
    chosen: usize,
) -> Vec<StartRecord> {
    starts
        .iter()
        .zip(solves)
        .enumerate()
        .map(|(i, (&s, r))| {
            let mirror = mirror_of.get(i).copied().flatten();
            let base = StartRecord::of(s, r);
            StartRecord {
                chosen: i == chosen,
                mirror_of: mirror,
                iterations: if mirror.is_some() { 0 } else { base.iterations },
                ..base
            }
        })
        .collect()
}
