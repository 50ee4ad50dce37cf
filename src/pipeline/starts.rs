//! Multi-start: the problem solved on its first mesh from a deterministic
//! set of diverse starts (two at a time on two cores), the best converged
//! one kept for refinement. Why: the ZPM problems have several local
//! optima (the two senses of a 180° turn, paths that use the gravity
//! gradient differently), and an SQP finds the one nearest its start. A
//! reverse-sense start that is the mirror image of a direct one
//! ([`mirror`](crate::pipeline::mirror)) is not solved: its run would be
//! the image of that start's, with the same objective and peak; and a
//! start clearly above the others part-way is stopped there
//! ([`screen`](crate::pipeline::screen)).

use std::sync::Arc;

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
    fn of(start: Start, r: &Solve) -> Self {
        Self {
            start,
            status: r.status,
            objective: r.plan.objective_si(),
            peak_nodes_nms: r.plan.peak_nodes_nms(),
            peak_dense_nms: r.peak_dense_nms(),
            iterations: r.plan.solution.iterations,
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
/// a start far above another at the screening tolerance stops there.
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
    let screen = screening(mirror_of, starts.len(), threads);
    solve_all_on(&screen, p, mesh, starts, mirror_of, settings)
}

/// The starts of `0..n` that are solved: all but the mirror images.
fn solved_starts(mirror_of: &[Option<usize>], n: usize) -> Vec<usize> {
    (0..n)
        .filter(|&i| mirror_of.get(i).copied().flatten().is_none())
        .collect()
}

/// The screening of `n` starts but the mirror images `mirror_of` names, on
/// `threads` slots, for [`solve_all_on`] (a caller may
/// [`Screen::reserve`] a slot of it for other work).
pub fn screening(mirror_of: &[Option<usize>], n: usize, threads: usize) -> Arc<Screen> {
    Screen::new(solved_starts(mirror_of, n).len(), threads)
}

/// [`solve_all`] on the slots of `screen` (from [`screening`] of the same
/// starts).
///
/// # Errors
/// The first [`SolverError`] of any start.
pub fn solve_all_on(
    screen: &Arc<Screen>,
    p: &Problem,
    mesh: &Mesh,
    starts: &[Start],
    mirror_of: &[Option<usize>],
    settings: &Settings,
) -> Result<Vec<Solve>, SolverError> {
    let settings = &Settings {
        stall_window: settings.stall_window.or(Some(START_STALL_WINDOW)),
        ..settings.clone()
    };
    // The screening numbers the solved starts 0, 1, … in start order.
    let solved = solved_starts(mirror_of, starts.len());
    let results: Vec<Result<Solve, SolverError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = solved
            .iter()
            .enumerate()
            .map(|(k, &i)| {
                scope.spawn(move || {
                    let _hold = Hold::take(screen, k);
                    let r = solve_start(p, mesh, starts[i], settings, screen.checkpoint(k));
                    let objective = r
                        .as_ref()
                        .ok()
                        .filter(|r| r.status.sqp_converged())
                        .map(|r| r.plan.solution.objective);
                    screen.report(k, objective);
                    r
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
/// else the first not screened out (a screened-out start was stopped for
/// another's sake, so the other's outcome is the solve's), else the first.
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
            r.status != SolveStatus::ScreenedOut
                && refine::flies(r)
                && r.plan.objective_si().is_finite()
        });
        if let Some((i, _)) =
            flyable.min_by(|a, b| a.1.plan.objective_si().total_cmp(&b.1.plan.objective_si()))
        {
            return i;
        }
        return solves
            .iter()
            .position(|r| r.status != SolveStatus::ScreenedOut)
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
