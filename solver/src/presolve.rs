//! Grid sequencing: solve first on a coarser mesh at a looser tolerance,
//! then start the requested mesh from that solution's interpolants (Betts,
//! *Practical Methods for Optimal Control*, §4.7: mesh refinement begins on
//! a coarse grid).
//!
//! Why: most SQP iterations from a rough initial guess are spent far from
//! the solution, where an iteration on a small mesh costs what one on a
//! large mesh costs times the size ratio; from the coarse solution the
//! requested mesh needs few iterations (yaw 90° on 40 nodes and 8
//! segments: 5 instead of 18 after 12 on 12 nodes and 2 segments). It is
//! the caller's choice (`Settings::presolve`): on problems whose SQP
//! converges slowly near the solution it saves nothing, and a coarse mesh
//! can lead to another local optimum (both measured; see the README). The
//! `zpm` crate turns it on from 32 segments: there, on six ZPM problems,
//! it saved time or converged where the plain solve did not, except two
//! runs at the iteration limit either way (1.02× and 1.14× the time).

use std::rc::Rc;

use crate::problem::Guess;
use crate::solution::Solution;
use crate::sqp::Status;
use crate::transcription::Mesh;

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

/// Points per segment of [`Presolve::coarse_mesh`]: the fewest for which
/// the yaw 90° coarse solution resolves the end transients well enough to
/// start 40/8 near its optimum (10 nodes on 2 segments: 7 fine iterations;
/// 12: 6).
pub const COARSE_SEGMENT_NODES: usize = 6;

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

impl Solution {
    /// The solution as an initial guess for another mesh (its
    /// interpolants); `None` when a value is not finite.
    pub fn as_guess(&self) -> Option<Guess> {
        let finite = self
            .states
            .iter()
            .chain(&self.controls)
            .flatten()
            .chain(&self.params)
            .all(|v| v.is_finite());
        if !finite {
            return None;
        }
        let a = Rc::new(self.clone());
        let b = Rc::clone(&a);
        Some(Guess {
            state: Box::new(move |t| a.state_at(t)),
            control: Box::new(move |t| b.control_at(t)),
            params: self.params.clone(),
        })
    }
}
