//! Steering out of a basin: after the multi-start, its starts are solved
//! again on the first mesh within a momentum limit `|h| ≤ α·p`
//! ([`STEER_FRACTION`] of the best start's optimised peak `p`), and the
//! best path that converges there is released (the problem without that
//! limit solved from it), and before it the lowest that stalled there.
//! Where a released optimum's objective is lower, it replaces the best
//! start's and the steering goes on from it.
//!
//! Why: an SQP goes to the basin nearest its start, and a start can
//! reach a poor basin although a path of far lower peak lies near it
//! (the paper's gravity-gradient 90° yaw: 1115.5 N·m·s from every start,
//! 733.9 through the yaw half turn). The limit makes the current basin
//! infeasible, so a start that can reach a lower basin must; a path found
//! within the limit has a peak at least `1 − α` below the best's, and its
//! release is a local optimum of the problem itself. Only the objectives
//! with a peak are steered: for the others a lower peak says nothing of
//! the objective.

use std::sync::Arc;

use serde::Serialize;
use zpm_solver::{Interrupt, Mesh, Settings, SolverError};

use crate::ocp::{self, GuessKind, Start};
use crate::pipeline::screen::Screen;
use crate::pipeline::starts::{self, SAME_OPTIMUM, StartRecord};
use crate::pipeline::{Solve, SolveStatus, run_from};
use crate::problem::{ObjectiveKind, Problem};

/// The steering limit as a share of the best start's optimised peak: a
/// basin counts as lower when its peak is at least 5 % below. Why not
/// closer to 1: a limit just under the peak leaves the current basin's
/// edge feasible, and starts then converge onto the limit (slowly, to a
/// higher objective) instead of reporting an infeasible linearisation
/// within a few iterations.
pub const STEER_FRACTION: f64 = 0.95;

/// Steering rounds at most: each one that finds a lower basin is followed
/// by another from it.
pub const STEER_ROUNDS: usize = 3;

/// KKT tolerance of a steered start: it only has to find its basin,
/// which the release converges at the problem's tolerance.
pub const STEER_TOLERANCE: f64 = 1e-4;

/// SQP iterations of a steered start at most, and the window in which its
/// KKT residual must halve, or, through restoration steps, its violation
/// (`zpm_solver::Settings::restoration_window`): a start that cannot
/// converge within the limit is of no use, so it is not given the time a
/// start of the problem gets. Most steered starts have no feasible point,
/// and their restorations wander about one level of violation.
pub const STEER_MAX_ITERATIONS: usize = 60;

/// See [`STEER_MAX_ITERATIONS`].
pub const STEER_STALL_WINDOW: usize = 15;

/// Restoration steps without progress after which a steered start stops
/// as infeasible (`zpm_solver::Settings::restoration_stall_steps`): most
/// steered starts have no feasible point, and this is where their time
/// goes.
pub const STEER_RESTORATION_STALL: usize = 2;

/// The settings of the steered starts: [`STEER_TOLERANCE`] (or the
/// problem's, if looser), [`STEER_MAX_ITERATIONS`],
/// [`STEER_STALL_WINDOW`] (of the KKT residual and of the restoration),
/// [`STEER_RESTORATION_STALL`], no interior-point
/// finish (it certifies an optimum, which a steered start need not be).
fn steered_settings(settings: &Settings) -> Settings {
    Settings {
        tolerance: settings.tolerance.max(STEER_TOLERANCE),
        max_iterations: settings.max_iterations.min(STEER_MAX_ITERATIONS),
        stall_window: Some(STEER_STALL_WINDOW),
        restoration_stall_steps: STEER_RESTORATION_STALL,
        restoration_window: Some(STEER_STALL_WINDOW),
        interior_finish: None,
        ..settings.clone()
    }
}

/// One round of steering.
#[derive(Debug, Clone, Serialize)]
pub struct SteerRound {
    /// The steering limit (N·m·s).
    #[serde(rename = "limit_Nms")]
    pub limit_nms: f64,
    /// Every steered start solved within it (not those an earlier round
    /// found infeasible), in `solver.starts` order
    /// (`chosen`: the one released last; `mirror_of` an index in
    /// `solver.starts`).
    pub starts: Vec<StartRecord>,
    /// The releases tried, in order ([`release_order`]); when `adopted`,
    /// the last one is the path that replaced the best.
    pub releases: Vec<Released>,
    /// Whether a released path replaced the best one.
    pub adopted: bool,
    /// Wall time of the round's solves (s), summed over the starts, with a
    /// refinement beside it that its adoption stopped ([`descend`]).
    pub time_s: f64,
}

impl SteerRound {
    /// The round's last release: the adopted one when `adopted`.
    pub fn released(&self) -> Option<&Released> {
        self.releases.last()
    }
}

/// The problem solved without the steering limit from a steered path.
#[derive(Debug, Clone, Serialize)]
pub struct Released {
    /// The start (index in `solver.starts`) whose steered path it is.
    pub start: usize,
    /// How that steered start ended within the limit.
    pub steered_status: SolveStatus,
    /// Its outcome on the first mesh.
    pub status: SolveStatus,
    /// Its objective (SI).
    pub objective: f64,
    /// The objective it had to beat (SI).
    pub best_objective: f64,
    /// Its peak `|h|` at the state points (N·m·s).
    #[serde(rename = "peak_nodes_Nms")]
    pub peak_nodes_nms: f64,
    /// SQP iterations.
    pub iterations: usize,
}

/// Whether `p` is steered: `solver.steer`, the gravity gradient, and an
/// objective with a peak. Why the gravity gradient: its equilibria (the
/// half turns) make the basins the steering finds; without it no steered
/// round found a lower one on the shipped files.
pub fn applies(p: &Problem) -> bool {
    p.solver.steer
        && p.gravity_gradient
        && matches!(
            p.objective,
            ObjectiveKind::PeakMomentum | ObjectiveKind::PeakSquaredEnergy
        )
}

/// The steering limit below a best path of optimised peak `peak_nms`
/// (N·m·s) for `p`: [`STEER_FRACTION`] of it, or `p`'s own momentum limit
/// where that is lower.
pub fn limit_nms(p: &Problem, peak_nms: f64) -> f64 {
    let steer = STEER_FRACTION * peak_nms;
    ocp::momentum_limit_nms(p).map_or(steer, |own| own.min(steer))
}

/// Whether start `s` is steered: the smooth eigen-axis turn and the via
/// starts, each sense. Why not the other eigen-axis profiles: within a
/// limit they end where the smooth one does (on the gravity-gradient
/// files at the same infeasible point, to six digits), so they would
/// cost a round as much again for nothing.
pub fn steered(s: Start) -> bool {
    matches!(
        s.guess,
        GuessKind::SmoothEigenAxis | GuessKind::ViaRoll | GuessKind::ViaPitch | GuessKind::ViaYaw
    )
}

/// The steered solves to release, in the order tried: the lowest that
/// stalled or reached the iteration cap, where its objective is below
/// `best_objective` (the best path's, SI) and the best converged one's,
/// then the best converged ([`starts::best`]). Why the stalled: within
/// the cheap settings a start can stall in a lower basin that it cannot
/// certify, and the release (the problem itself, at its own settings)
/// converges it there; on a random family case a start stalled at 1309.9
/// within the limit while the best converged had 1732.1, and released
/// from there it reached 1102.8. Why below the best path's: a stalled
/// path no lower than the best one shows no lower basin, and its release
/// costs as much as a start.
pub fn release_order(solves: &[Solve], best_objective: f64) -> Vec<usize> {
    let objective = |i: usize| solves[i].plan.objective_si();
    let converged = Some(starts::best(solves)).filter(|&j| {
        solves
            .get(j)
            .is_some_and(|r| r.status.sqp_converged() && r.plan.solution.as_guess().is_some())
    });
    let bar = converged.map_or(best_objective, |j| objective(j).min(best_objective));
    let stalled = (0..solves.len())
        .filter(|&i| {
            matches!(
                solves[i].status,
                SolveStatus::Stalled | SolveStatus::IterationLimit
            ) && objective(i).is_finite()
                && solves[i].plan.solution.as_guess().is_some()
        })
        .min_by(|&a, &b| objective(a).total_cmp(&objective(b)))
        .filter(|&i| objective(i) < bar);
    stalled.into_iter().chain(converged).collect()
}

/// Work done beside a steering round on a slot of its own, for the path
/// that is best when the round starts (its index in the start list, its
/// solve), stopped by the flag when the round replaces that path: the
/// refinement, which the answer needs unless the round finds a lower basin.
/// Its `time_s` counts the path's own solve, as a refinement's does.
pub type Ahead<'a> = &'a (dyn Fn(usize, Solve, Interrupt) -> Result<Solve, SolverError> + Sync);

/// Raises its flag when dropped unless kept: work beside a round stops
/// whenever the round does not end with nothing adopted, a panic included
/// (the scope would otherwise wait for that work to end on its own).
struct StopUnlessKept {
    flag: Interrupt,
    keep: bool,
}

impl Drop for StopUnlessKept {
    fn drop(&mut self) {
        if !self.keep {
            self.flag.raise();
        }
    }
}

/// Where the steering ended ([`descend`]).
pub struct Descent {
    /// The index in the start list of the start whose path is best.
    pub chosen: usize,
    /// That path.
    pub best: Solve,
    /// The rounds, in order.
    pub rounds: Vec<SteerRound>,
    /// The work beside the round that ended the steering by adopting
    /// nothing, for `best`; `None` where it did not run or the steering
    /// ended otherwise.
    pub ahead: Option<Result<Solve, SolverError>>,
}

/// Steer from `best`, the solve of `list[chosen]` on `mesh` (the best of
/// the multi-start): where it ended ([`Descent`]), with `ahead`'s result for
/// the best path if it ran beside the round that ended the steering by
/// adopting nothing. Each
/// round solves the [`steered`] starts of `list` but those an earlier
/// round found infeasible (`retire`). With `ahead` and two
/// threads or more, each round runs it for the round's best path on one of
/// the slots; where the steering ends otherwise (a last round that adopts,
/// a spent budget), `None`, and the caller does that work after it. The
/// steering's own results do not depend on it; a time budget or an
/// interrupt that binds may cut the two ways at different points.
///
/// # Errors
/// The first [`SolverError`] of any solve.
pub fn descend(
    p: &Problem,
    mesh: &Mesh,
    list: &[Start],
    settings: &Settings,
    threads: usize,
    (mut chosen, mut best): (usize, Solve),
    ahead: Option<Ahead<'_>>,
) -> Result<Descent, SolverError> {
    let mut rounds = Vec::new();
    let index: Vec<usize> = (0..list.len()).filter(|&i| steered(list[i])).collect();
    if !applies(p) || index.is_empty() {
        return Ok(Descent {
            chosen,
            best,
            rounds,
            ahead: None,
        });
    }
    let subset: Vec<Start> = index.iter().map(|&i| list[i]).collect();
    let mirror_of = starts::mirrors(p, mesh, &subset);
    let ahead = ahead.filter(|_| threads >= 2);
    // The positions in `subset` still steered (see [`retire`]).
    let mut live: Vec<usize> = (0..subset.len()).collect();
    for _ in 0..STEER_ROUNDS {
        let Some(peak) = best
            .plan
            .optimised_peak_nms()
            .filter(|_| best.status.sqp_converged() && settings.budget_spent().is_none())
            .filter(|_| !live.is_empty())
        else {
            break;
        };
        let limit = limit_nms(p, peak);
        // No path exists within a limit below the floor (a proof).
        if crate::pipeline::limit::floor_above(p, limit).is_some() {
            break;
        }
        let (subset, index, mirror_of) = live_sets(&live, (&subset, &index, &mirror_of));
        let screen = starts::screening(p, &mirror_of, subset.len(), threads);
        let stop = settings.interrupt.clone().unwrap_or_default().child();
        let (mut round, adopted, beside) = std::thread::scope(|scope| {
            let beside = ahead.map(|f| {
                let slot = screen.reserve();
                let (solve, stop) = (best.clone(), stop.clone());
                scope.spawn(move || {
                    let _slot = slot;
                    f(chosen, solve, stop)
                })
            });
            let mut guard = StopUnlessKept {
                flag: stop.clone(),
                keep: false,
            };
            let sets = (&subset[..], &index[..], &mirror_of[..]);
            let outcome = round(p, mesh, sets, settings, &screen, (&best, limit));
            // Work for a path the round replaced (or never got to) is not needed.
            guard.keep = matches!(outcome, Ok((_, None)));
            drop(guard);
            let beside = beside.map(|h| {
                h.join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
            });
            outcome.map(|(round, adopted)| (round, adopted, beside))
        })?;
        live = retire(&live, &round.starts);
        let Some((j, r)) = adopted else {
            rounds.push(round);
            return Ok(Descent {
                chosen,
                best,
                rounds,
                ahead: beside,
            });
        };
        // The stopped work's time beyond the path's own solve is the round's.
        if let Some(Ok(stopped)) = &beside {
            round.time_s += (stopped.time_s - best.time_s).max(0.0);
        }
        rounds.push(round);
        (chosen, best) = (index[j], r);
    }
    Ok(Descent {
        chosen,
        best,
        rounds,
        ahead: None,
    })
}

/// `live` (positions in the steered starts) without those whose solve
/// in the round just run (`records`, in `live`'s order) ended with an
/// infeasible subproblem. Why: a later round's lower limit has a feasible
/// set within this one's, where that start found no feasible point (a
/// heuristic: docs/solver.md §11a). A mirror image ends as its original
/// does, so the two leave together.
fn retire(live: &[usize], records: &[StartRecord]) -> Vec<usize> {
    live.iter()
        .zip(records)
        .filter(|(_, r)| r.status != SolveStatus::SubproblemInfeasible)
        .map(|(&j, _)| j)
        .collect()
}

/// The steered starts at the positions `live` of `(subset, index,
/// mirror_of)`, their mirror links renumbered within `live` (a mirror
/// whose original is not live is solved itself).
fn live_sets(
    live: &[usize],
    (subset, index, mirror_of): (&[Start], &[usize], &[Option<usize>]),
) -> (Vec<Start>, Vec<usize>, Vec<Option<usize>>) {
    let mirrors = live
        .iter()
        .map(|&j| mirror_of[j].and_then(|m| live.iter().position(|&l| l == m)))
        .collect();
    (
        live.iter().map(|&j| subset[j]).collect(),
        live.iter().map(|&j| index[j]).collect(),
        mirrors,
    )
}

/// One steering round within `limit` (N·m·s) below `best` on the slots of
/// `screen`: its record and
/// the adopted release (the index in `subset`, its solve), if any.
/// `subset` holds the steered starts, `index` their indices in the start
/// list, `mirror_of` their mirror images.
fn round(
    p: &Problem,
    mesh: &Mesh,
    (subset, index, mirror_of): (&[Start], &[usize], &[Option<usize>]),
    settings: &Settings,
    screen: &Arc<Screen>,
    (best, limit): (&Solve, f64),
) -> Result<(SteerRound, Option<(usize, Solve)>), SolverError> {
    let mut steered = p.clone();
    steered.constraints.momentum_max_nms = Some(limit);
    let solves = starts::solve_all_on(
        screen,
        &steered,
        mesh,
        subset,
        mirror_of,
        &steered_settings(settings),
        false,
    )?;
    let order = release_order(&solves, best.plan.objective_si());
    let mut time_s: f64 = solves.iter().map(|r| r.time_s).sum();
    let mut records = starts::records(
        subset,
        &solves,
        mirror_of,
        order.first().copied().unwrap_or(0),
    );
    for r in &mut records {
        // Mirrors by their index in `solver.starts`.
        r.mirror_of = r.mirror_of.map(|m| index[m]);
    }
    // The release is warm: no coarse presolve.
    let mut free = p.clone();
    free.solver.presolve = Some(false);
    let start_settings = Settings {
        stall_window: Some(starts::START_STALL_WINDOW),
        ..settings.clone()
    };
    let mut releases = Vec::new();
    let mut adopted = None;
    for &j in &order {
        let Some(guess) = solves[j].plan.solution.as_guess() else {
            continue;
        };
        let mut r = run_from(
            &free,
            Some(mesh.clone()),
            subset[j].sense,
            guess,
            &start_settings,
        )?;
        r.problem = p.clone();
        time_s += r.time_s;
        let (objective, best_objective) = (r.plan.objective_si(), best.plan.objective_si());
        let lower = best_objective - SAME_OPTIMUM * best_objective.abs().max(f64::MIN_POSITIVE);
        releases.push(Released {
            start: index[j],
            steered_status: solves[j].status,
            status: r.status,
            objective,
            best_objective,
            peak_nodes_nms: r.plan.peak_nodes_nms(),
            iterations: r.plan.solution.iterations,
        });
        if r.status.sqp_converged() && objective < lower {
            adopted = Some((j, r));
            break;
        }
    }
    let last = releases.last().map(|rel| rel.start);
    for (i, r) in records.iter_mut().enumerate() {
        r.chosen = Some(index[i]) == last;
    }
    let round = SteerRound {
        limit_nms: limit,
        starts: records,
        releases,
        adopted: adopted.is_some(),
        time_s,
    };
    Ok((round, adopted))
}

/// The wall time of `rounds` (s), summed over their solves (`+ 0.0`: an
/// empty float sum is −0.0, which would print as such).
pub fn time_s(rounds: &[SteerRound]) -> f64 {
    rounds.iter().map(|r| r.time_s).sum::<f64>() + 0.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ocp::Sense;

    fn record(guess: GuessKind, status: SolveStatus) -> StartRecord {
        StartRecord {
            start: Start {
                guess,
                sense: Sense::Direct,
            },
            status,
            objective: 1.0,
            peak_nodes_nms: 1.0,
            peak_dense_nms: 1.0,
            iterations: 1,
            time_s: 0.0,
            chosen: false,
            mirror_of: None,
        }
    }

    #[test]
    fn only_the_starts_infeasible_within_a_limit_leave_the_later_rounds() {
        let records = [
            record(
                GuessKind::SmoothEigenAxis,
                SolveStatus::SubproblemInfeasible,
            ),
            record(GuessKind::ViaRoll, SolveStatus::Stalled),
            record(GuessKind::ViaYaw, SolveStatus::Converged),
        ];
        assert_eq!(retire(&[0, 2, 5], &records), vec![2, 5]);
        assert!(retire(&[], &[]).is_empty());
    }

    #[test]
    fn live_sets_renumber_the_mirrors_within_the_live_starts() {
        let start = |sense| Start {
            guess: GuessKind::ViaPitch,
            sense,
        };
        let subset = [
            start(Sense::Direct),
            start(Sense::Direct),
            start(Sense::Reverse),
            start(Sense::Reverse),
        ];
        let index = [3, 5, 7, 9];
        let mirror_of = [None, None, Some(0), Some(1)];
        let (s, i, m) = live_sets(&[1, 2, 3], (&subset, &index, &mirror_of));
        assert_eq!(s, subset[1..].to_vec());
        assert_eq!(i, vec![5, 7, 9]);
        // Start 2's original (0) is not live: it is solved itself.
        assert_eq!(m, vec![None, None, Some(0)]);
    }

    #[test]
    fn the_limit_is_below_the_peak_and_within_the_own_limit() {
        let p = crate::problem::Problem::from_json_str(
            std::path::Path::new("t.json"),
            r#"{"orbit":{"rate_rad_s":0.0011},"station":{"inertia_kg_m2":[3e6,5e6,8e6]},
               "maneuver":{"axis":"yaw","angle_deg":90,"duration_s":6000},
               "environment":{"gravity_gradient":true}}"#,
        )
        .expect("a valid problem");
        assert!((limit_nms(&p, 1000.0) - 950.0).abs() < 1e-9);
        let mut own = p.clone();
        own.constraints.momentum_max_nms = Some(900.0);
        assert!((limit_nms(&own, 1000.0) - 900.0).abs() < 1e-9);
        assert!(applies(&p));
        let mut energy = p.clone();
        energy.objective = ObjectiveKind::TorqueEnergy;
        assert!(!applies(&energy));
        let mut no_gg = p.clone();
        no_gg.gravity_gradient = false;
        assert!(!applies(&no_gg));
        let mut off = p;
        off.solver.steer = false;
        assert!(!applies(&off));
    }
}
