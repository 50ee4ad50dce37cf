//! Grid sequencing, at the driver level: solve first on a coarser mesh at a
//! looser tolerance, then start the requested mesh from that solution's
//! interpolants (Betts, *Practical Methods for Optimal Control*, §4.7).
//!
//! Why: most SQP iterations from a rough initial guess are spent far from
//! the solution, where an iteration on a small mesh costs what one on a
//! large mesh costs times the size ratio; from the coarse solution the
//! requested mesh needs few iterations. It is the caller's choice: on
//! problems whose SQP converges slowly near the solution it saves nothing,
//! and a coarse mesh can lead to another local optimum.

use crate::error::SolverError;
use crate::mesh::Mesh;
use crate::problem::{Derivatives, Guess, Ocp};
use crate::solution::{Solution, solve};
use crate::sqp::Settings;
use crate::status::Status;

/// A coarse solve before the requested one.
#[derive(Debug, Clone, PartialEq)]
pub struct Presolve {
    /// The coarse mesh.
    pub mesh: Mesh,
    /// KKT tolerance of the coarse solve: its discretisation error is far
    /// above the requested tolerance, so solving it tighter buys nothing.
    pub tolerance: f64,
    /// Iteration limit of the coarse solve.
    pub max_iterations: usize,
}

/// Points per segment of [`Presolve::coarse_mesh`]: the fewest for which a
/// coarse solution resolves fast end transients well enough to
/// start a fine mesh near its optimum.
pub const COARSE_SEGMENT_NODES: usize = 6;

impl Presolve {
    /// The coarse mesh for `mesh`: a quarter of its segments (at least
    /// one), of [`COARSE_SEGMENT_NODES`] points each, equal in length;
    /// `None` when that mesh would not be smaller than `mesh`.
    pub fn coarse_mesh(mesh: &Mesh) -> Option<Mesh> {
        let k = mesh.nodes.len().div_ceil(4).max(1);
        let coarse = Mesh::uniform(k, COARSE_SEGMENT_NODES);
        (coarse.total_nodes() < mesh.total_nodes()).then_some(coarse)
    }

    /// The default presolve for `mesh` ([`Presolve::coarse_mesh`], KKT
    /// tolerance 1e-6, 100 iterations).
    pub fn for_mesh(mesh: &Mesh) -> Option<Self> {
        Self::coarse_mesh(mesh).map(|mesh| Self {
            mesh,
            tolerance: 1e-6,
            max_iterations: 100,
        })
    }
}

/// What the presolve did.
#[derive(Debug, Clone, PartialEq)]
pub struct PresolveRecord {
    /// Points per segment of the coarse mesh.
    pub nodes_per_segment: Vec<usize>,
    /// The coarse solve's outcome.
    pub status: Status,
    /// Its SQP iterations.
    pub iterations: usize,
    /// Its interior-point iterations.
    pub qp_iterations: u64,
    /// Its wall time (s).
    pub time_s: f64,
    /// Whether the requested mesh started from it (only a converged coarse
    /// solution is used; otherwise the caller's guess is).
    pub used: bool,
}

/// [`solve`] on `mesh` after the coarse solve `pre`, started from the
/// coarse solution when it converged (else from `guess`).
///
/// # Errors
/// As [`solve`].
pub fn solve_sequenced<D: Derivatives>(
    ocp: &Ocp<D>,
    mesh: &Mesh,
    guess: &Guess,
    settings: &Settings,
    pre: &Presolve,
) -> Result<Solution, SolverError> {
    let coarse_settings = Settings {
        tolerance: pre.tolerance,
        max_iterations: pre.max_iterations,
        stall_window: None,
        // The caller's checkpoint is for the solve on its own mesh.
        checkpoint: None,
        ..settings.clone()
    };
    let coarse = solve(ocp, &pre.mesh, guess, &coarse_settings)?;
    let warm = if coarse.status == Status::Converged {
        coarse.as_guess()
    } else {
        None
    };
    let mut sol = solve(ocp, mesh, warm.as_ref().unwrap_or(guess), settings)?;
    let record = PresolveRecord {
        nodes_per_segment: pre.mesh.nodes.clone(),
        status: coarse.status,
        iterations: coarse.iterations,
        qp_iterations: coarse.qp_iterations,
        time_s: coarse.timing.total,
        used: warm.is_some(),
    };
    // The second candidate of a run that did not converge is the same
    // run's: the same presolve and times.
    let record_on = |s: &mut Solution| {
        s.timing.add(&coarse.timing);
        s.presolve = Some(record.clone());
    };
    if let Some(other) = sol.unfinished_best.as_deref_mut() {
        record_on(other);
    }
    record_on(&mut sol);
    Ok(sol)
}
