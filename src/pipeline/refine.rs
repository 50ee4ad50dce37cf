//! ph mesh refinement of a solve until it is the optimum of the continuous
//! problem: every segment's collocation error below the tolerance, the
//! cones (the peak `|h| ≤ p` among them) holding between the nodes, and
//! propagation confirming the path (`zpm_solver::next_mesh` decides each
//! next mesh; every mesh is warm-started from the last solution).
//!
//! Open-loop propagation of a gravity-gradient ZPM amplifies the
//! collocation error by about `exp(√3 n T)`, so a mesh that meets the
//! error tolerance can still miss the target when its control is flown:
//! then the tolerance is divided by ten and the refinement goes on, down to
//! [`MIN_TOLERANCE`]. Every mesh is reported; nothing is hidden.

use serde::Serialize;
use zpm_solver::{MeshDecision, PhSettings, Settings, SolverError};

use crate::ocp::{self, Start};
use crate::pipeline::{Solve, SolveStatus, run_from};
use crate::problem::Problem;

/// The tightest tolerance a failed verification may push the refinement to.
pub const MIN_TOLERANCE: f64 = 1e-11;

/// Meshes refined from the first at most: a bound on the loop whatever the
/// estimates say (the last one's estimates still decide whether it is
/// mesh-converged).
pub const MAX_MESH_ITERATIONS: usize = 16;

/// Relative amount by which the dense or propagated peak may exceed the
/// optimised `p` for the peak to count as held on the continuous path.
pub const PEAK_TOLERANCE: f64 = 1e-3;

/// Largest constraint residual (the SQP's scaled measure) of a stalled
/// mesh's point that is refined further: a point this feasible is a path
/// of the transcription, and a stall on a coarse mesh can be the mesh's
/// (its collocation error then dwarfs what the SQP has left).
pub const STALL_FEASIBILITY: f64 = 1e-6;

/// Whether a mesh whose SQP did not converge is refined further: it
/// stalled, ran out of iterations or failed its line search at a feasible
/// point ([`STALL_FEASIBILITY`]). Why: the finer mesh's solve starts from
/// that path, and if it converges the refinement goes on as usual; if it
/// does not, the stalled answer is at least on a mesh that meets the
/// error tolerance, not on the coarse one (on a long torque-free family
/// case the coarse stall reported a peak 0.03 % below the analytic lower
/// bound, a point of the discretisation alone).
fn refines_past_stall(r: &Solve) -> bool {
    matches!(
        r.status,
        SolveStatus::Stalled | SolveStatus::IterationLimit | SolveStatus::LineSearchFailed
    ) && r.plan.solution.residuals.feasibility <= STALL_FEASIBILITY
        && r.plan.solution.as_guess().is_some()
}

/// A mesh's solve whose KKT residual has not halved in this many
/// iterations stops as stalled and is restarted from where it stopped.
pub const MESH_STALL_WINDOW: usize = 30;

/// Restarts of a mesh's solve that stalled or ran out of iterations.
pub const MESH_RESTARTS: usize = 3;

/// Solve `p` on `mesh` from `guess`; a solve that stalls or reaches its
/// iteration limit is restarted from its last iterate (its penalty, damping
/// and multipliers reset), at most [`MESH_RESTARTS`] times. Why: near a
/// solution the objective-curvature model converges linearly, and a
/// penalty or damping grown on the way can hold it far longer than a fresh
/// start from the same point needs.
fn solve_mesh(
    p: &Problem,
    mesh: zpm_solver::Mesh,
    start: Start,
    guess: zpm_solver::Guess,
    settings: &Settings,
) -> Result<Solve, SolverError> {
    let r = run_from(p, Some(mesh.clone()), start.sense, guess, settings)?;
    restarted(p, &mesh, start, r, settings)
}

/// [`solve_mesh`]'s restarts of its first solve `r`. A spent budget ends
/// them: the solve keeps its own point, residuals and log, with the
/// budget's status. Why: a restart would stop before its first iteration
/// and report no residuals (zeros) for the whole solve.
fn restarted(
    p: &Problem,
    mesh: &zpm_solver::Mesh,
    start: Start,
    mut r: Solve,
    settings: &Settings,
) -> Result<Solve, SolverError> {
    for _ in 0..MESH_RESTARTS {
        let cut = matches!(
            r.status,
            SolveStatus::IterationLimit | SolveStatus::Stalled | SolveStatus::LineSearchFailed
        );
        if !cut {
            break;
        }
        if let Some(spent) = settings.budget_spent() {
            r.status = SolveStatus::of_sqp(spent);
            break;
        }
        let Some(again) = r.plan.solution.as_guess() else {
            break;
        };
        let (spent, its) = (r.time_s, r.plan.solution.iterations);
        r = run_from(p, Some(mesh.clone()), start.sense, again, settings)?;
        r.time_s += spent;
        r.plan.solution.iterations += its;
    }
    Ok(r)
}

/// One mesh of the refinement.
#[derive(Debug, Clone, Serialize)]
pub struct MeshIteration {
    /// LG nodes per segment.
    pub nodes_per_segment: Vec<usize>,
    /// Segment boundaries on `[0, 1]` of the maneuver.
    pub breaks: Vec<f64>,
    /// The solve's outcome on this mesh (verification included).
    pub status: SolveStatus,
    /// SQP iterations.
    pub iterations: usize,
    /// Largest collocation error of a segment.
    pub max_error: f64,
    /// Each segment's collocation error.
    pub segment_errors: Vec<f64>,
    /// Largest excess between the nodes: relative for the cones, the
    /// normalised inequality value for the path limits.
    pub max_excess: f64,
    /// The error tolerance the next mesh was chosen for.
    pub tolerance: f64,
    /// Peak `|h|` at the state points (N·m·s).
    #[serde(rename = "peak_nodes_Nms")]
    pub peak_nodes_nms: f64,
    /// Peak `|h|` on the dense grid (N·m·s).
    #[serde(rename = "peak_dense_Nms")]
    pub peak_dense_nms: f64,
    /// Peak `|h|` of the propagation (N·m·s).
    #[serde(rename = "peak_propagated_Nms")]
    pub peak_propagated_nms: f64,
    /// Final MRP error of the propagation.
    pub final_attitude_error: f64,
    /// Whether it started from the previous mesh's solution.
    pub warm_start: bool,
    /// SQP wall time (s).
    pub time_s: f64,
}

/// Whether the peak holds on the continuous path: the dense and the
/// propagated peak within [`PEAK_TOLERANCE`] of the optimised `p` (always
/// for objectives without a peak).
pub fn peak_held(r: &Solve) -> bool {
    let Some(p) = r.plan.optimised_peak_nms() else {
        return true;
    };
    let limit = p * (1.0 + PEAK_TOLERANCE) + 1e-9;
    r.peak_dense_nms() <= limit && r.verification.propagated_peak_momentum_nms <= limit
}

/// Whether `r`'s path flies: verified by propagation, the peak held.
pub fn flies(r: &Solve) -> bool {
    r.verification.passed && peak_held(r)
}

/// Whether `r` ends the refinement without a flyable path: its SQP did not
/// converge (a budget cut, a stall, a failed solve) and its path does not
/// fly.
fn ends_unflown(r: &Solve) -> bool {
    !(r.status.sqp_converged() || flies(r))
}

/// The ph settings of a problem.
pub fn ph_settings(p: &Problem) -> PhSettings {
    PhSettings {
        tolerance: p.error_tolerance,
        max_nodes: p.max_nodes,
        ..PhSettings::default()
    }
}

/// Refine `first` (the solve of `start` on the problem's first mesh) by the
/// ph method until the optimum is mesh-converged, held between the nodes
/// and verified, or a bound is reached: the final solve, with the mesh
/// history.
///
/// # Errors
/// A [`SolverError`] when the solver refuses a mesh's set-up.
pub fn refine(
    p: &Problem,
    first: Solve,
    start: Start,
    settings: &Settings,
) -> Result<Solve, SolverError> {
    let mut ph = ph_settings(p);
    let mesh_settings = Settings {
        stall_window: Some(MESH_STALL_WINDOW),
        ..settings.clone()
    };
    // A warm-started mesh needs no coarse presolve.
    let mut warm_problem = p.clone();
    warm_problem.solver.presolve = Some(false);
    let p = &warm_problem;
    let mut history = Vec::new();
    let mut current = first;
    let mut warm = false;
    let mut total_s = 0.0;
    let mut status = None;
    // The latest mesh before the current one whose path flies.
    let mut last_flown: Option<Solve> = None;
    // One pass per mesh solved; the last decides on its mesh but solves
    // no further one, so a last mesh that meets the tolerances converged.
    for refined in 0..=MAX_MESH_ITERATIONS {
        total_s += current.time_s;
        let errors = zpm_solver::estimate(&current.plan.zocp.ocp, &current.plan.solution);
        history.push(iteration(&current, &errors, ph.tolerance, warm));
        // A stall is refined while its mesh is too coarse, and keeps its
        // status otherwise.
        let stalled = !current.status.sqp_converged();
        if stalled && !refines_past_stall(&current) {
            break;
        }
        let flown = flies(&current);
        let decision = loop {
            let mesh = &current.plan.zocp.mesh;
            match zpm_solver::next_mesh(mesh, &errors, &ph) {
                // Mesh-converged but not flown as planned: tighten.
                MeshDecision::Converged if !stalled && !flown && ph.tolerance > MIN_TOLERANCE => {
                    ph.tolerance = (ph.tolerance * 0.1).max(MIN_TOLERANCE);
                    if let Some(last) = history.last_mut() {
                        last.tolerance = ph.tolerance;
                    }
                }
                d => break d,
            }
        };
        let last = refined == MAX_MESH_ITERATIONS;
        let next = match decision {
            MeshDecision::Refine(next) if !last => next,
            d => {
                if !stalled {
                    status = Some(mesh_end(&d, flown));
                }
                break;
            }
        };
        if let Some(cut) = settings.budget_spent() {
            status = Some(SolveStatus::of_sqp(cut));
            break;
        }
        let guess = current.plan.solution.as_guess();
        let fresh = guess.is_none();
        let guess =
            guess.unwrap_or_else(|| ocp::guess(p, &ocp::Units::of(p), start.guess, start.sense));
        let solved = solve_mesh(p, next, start, guess, &mesh_settings)?;
        let previous = std::mem::replace(&mut current, solved);
        if flown {
            last_flown = Some(previous);
        }
        warm = !fresh;
    }
    if let Some(flyable) = last_flown.filter(|_| ends_unflown(&current)) {
        // The refinement ended on a mesh without a flyable path (a budget
        // cut, a failed solve): the answer is the last mesh's that had one,
        // with the status of the end; every mesh stays in the history.
        status = Some(status.unwrap_or(current.status));
        current = flyable;
    }
    if let Some(s) = status {
        current.status = s;
    }
    current.time_s = total_s;
    current.mesh_history = history;
    Ok(current)
}

/// The status a refinement ends with on a mesh whose SQP converged and
/// whose decision is `decision` (`Refine` here: the mesh bound is reached):
/// mesh-converged and flown is `converged`; out of nodes or meshes and
/// flown is `mesh-budget`; not flown is `not-verified`.
fn mesh_end(decision: &MeshDecision, flown: bool) -> SolveStatus {
    match decision {
        _ if !flown => SolveStatus::NotVerified,
        MeshDecision::Converged => SolveStatus::Converged,
        MeshDecision::Budget(_) | MeshDecision::Refine(_) => SolveStatus::MeshBudget,
    }
}

/// The record of one mesh.
fn iteration(
    r: &Solve,
    errors: &[zpm_solver::SegmentError],
    tolerance: f64,
    warm_start: bool,
) -> MeshIteration {
    let mesh = &r.plan.zocp.mesh;
    MeshIteration {
        nodes_per_segment: mesh.nodes.clone(),
        breaks: mesh.breaks.clone(),
        status: r.status,
        iterations: r.plan.solution.iterations,
        max_error: errors.iter().map(|e| e.error).fold(0.0, f64::max),
        segment_errors: errors.iter().map(|e| e.error).collect(),
        max_excess: errors.iter().map(|e| e.excess).fold(0.0, f64::max),
        tolerance,
        peak_nodes_nms: r.plan.peak_nodes_nms(),
        peak_dense_nms: r.peak_dense_nms(),
        peak_propagated_nms: r.verification.propagated_peak_momentum_nms,
        final_attitude_error: r.verification.final_attitude_error,
        warm_start,
        time_s: r.time_s,
    }
}

/// A presolve as the trajectory file reports it.
#[derive(Debug, Clone, Serialize)]
pub struct PresolveStage {
    /// LG nodes per segment of the coarse mesh.
    pub nodes_per_segment: Vec<usize>,
    /// Its SQP status.
    pub status: SolveStatus,
    /// Its SQP iterations (not counted in the stage's).
    pub iterations: usize,
    /// Its wall time (s).
    pub time_s: f64,
    /// Whether the stage started from it.
    pub used: bool,
}

impl PresolveStage {
    /// The record of `s`'s presolve, if it had one.
    pub fn of(s: &zpm_solver::Solution) -> Option<Self> {
        s.presolve.as_ref().map(|p| Self {
            nodes_per_segment: p.nodes_per_segment.clone(),
            status: SolveStatus::of_sqp(p.status),
            iterations: p.iterations,
            time_s: p.time_s,
            used: p.used,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ocp::{GuessKind, Sense, Units};
    use zpm_solver::Interrupt;

    /// The last mesh's own decision gives the end: mesh-converged there is
    /// converged, a mesh still to refine is out of meshes.
    #[test]
    fn the_last_mesh_decides_its_own_status() {
        let mesh = zpm_solver::Mesh::uniform(2, 5);
        assert_eq!(
            mesh_end(&MeshDecision::Converged, true),
            SolveStatus::Converged
        );
        let refine = MeshDecision::Refine(mesh.clone());
        assert_eq!(mesh_end(&refine, true), SolveStatus::MeshBudget);
        assert_eq!(
            mesh_end(&MeshDecision::Budget(mesh), true),
            SolveStatus::MeshBudget
        );
        assert_eq!(
            mesh_end(&MeshDecision::Converged, false),
            SolveStatus::NotVerified
        );
        assert_eq!(mesh_end(&refine, false), SolveStatus::NotVerified);
    }

    /// A cut mesh solve is not restarted once the budget is spent: it keeps
    /// its own residuals, iterations and log, with the budget's status.
    #[test]
    fn a_spent_budget_ends_the_restarts_with_the_solves_own_residuals() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/yaw90.json");
        let p = Problem::load(&path).expect("a shipped problem");
        let start = Start {
            guess: GuessKind::LinearMrp,
            sense: Sense::Direct,
        };
        let interrupt = Interrupt::new();
        let settings = Settings {
            max_iterations: 2,
            interior_finish: None,
            interrupt: Some(interrupt.clone()),
            ..crate::ocp::settings(&p, false)
        };
        let guess = ocp::guess(&p, &Units::of(&p), start.guess, start.sense);
        let first = run_from(&p, None, start.sense, guess, &settings).expect("a set-up");
        assert_eq!(first.status, SolveStatus::IterationLimit);
        let own = first.plan.solution.residuals;
        assert!(
            own.max() > 0.0,
            "two iterations from a guess leave a residual"
        );
        let mesh = first.plan.zocp.mesh.clone();
        interrupt.raise();
        let r = restarted(&p, &mesh, start, first, &settings).expect("no new set-up");
        assert_eq!(r.status, SolveStatus::Interrupted);
        assert_eq!(r.plan.solution.residuals.max(), own.max());
        assert_eq!(r.plan.solution.iterations, 2);
        assert!(r.plan.solution.qp_iterations > 0);
    }
}
