//! `zpm-solver`: Legendre–Gauss pseudospectral transcription of optimal
//! control problems and an SQP method whose conic subproblems are solved by
//! Clarabel. Generic: it knows optimal control, not spacecraft.
//!
//! Layers, kept apart as in Clarabel.rs and argmin:
//!
//! - the problem: [`Ocp`] (data and the [`Derivatives`] trait) and
//!   [`AutoDiff`] (exact derivatives from one scalar-generic
//!   [`OcpFunctions`]);
//! - the transcription: [`lg`] (points, weights, differentiation matrix),
//!   [`Mesh`], and the LG transcription into an [`Nlp`];
//! - the algorithm: [`solve_nlp`], SQP on any [`Nlp`];
//! - the subproblem backend: Clarabel with data updates (internal).
//!
//! [`solve`] runs all of it on one mesh and returns a [`Solution`]: states,
//! controls, costates and their interpolants in problem units;
//! [`solve_sequenced`] first solves a coarser mesh.
//!
//! ```
//! use zpm_solver::{AutoDiff, Dims, Guess, Mesh, Ocp, OcpFunctions, Scalar, Settings, Status};
//!
//! /// ẋ = u, minimise ∫ u² dt from x(0) = 0 to x(1) = 1 (u* = 1).
//! struct Line;
//! impl OcpFunctions for Line {
//!     fn dims(&self) -> Dims {
//!         Dims { nx: 1, nu: 1, np: 0, ng: 0, ne: 0 }
//!     }
//!     fn node<T: Scalar>(&self, _t: f64, _x: &[T], u: &[T], _p: &[T], out: &mut [T]) {
//!         out[0] = u[0];
//!         out[1] = u[0] * u[0];
//!     }
//! }
//!
//! let mut ocp = Ocp::new(AutoDiff::<_, 2, 2>::new(Line), 0.0, 1.0);
//! ocp.initial_state = vec![Some(0.0)];
//! ocp.final_state = vec![Some(1.0)];
//! let guess = Guess {
//!     state: Box::new(|t| vec![t]),
//!     control: Box::new(|_| vec![0.0]),
//!     params: vec![],
//! };
//! let sol = zpm_solver::solve(&ocp, &Mesh::uniform(2, 4), &guess, &Settings::default())?;
//! assert_eq!(sol.status, Status::Converged);
//! assert!((sol.objective - 1.0).abs() < 1e-8);
//! # Ok::<(), zpm_solver::SolverError>(())
//! ```

#![warn(missing_docs)]
// Index loops over several parallel arrays are the clearest form of the
// numerical kernels here.
#![allow(clippy::needless_range_loop)]

mod autodiff;
mod correction;
mod error;
mod exact_curvature;
mod interior;
mod krylov;
pub mod lg;
mod mesh;
mod multipliers;
mod newton;
mod nlp;
mod presolve;
mod problem;
mod qp;
mod refinement;
mod solution;
mod sparse;
mod sqp;
mod status;
mod transcription;

pub use autodiff::{AutoDiff, OcpFunctions, Scalar};
pub use error::SolverError;
pub use mesh::Mesh;
pub use nlp::{ConeInstance, Evaluation, Nlp, NlpDims};
pub use presolve::{COARSE_SEGMENT_NODES, Presolve, PresolveRecord, solve_sequenced};
pub use problem::{Affine, Bounds, Derivatives, Dims, Guess, Ocp, Scaling, SecondOrderCone};
pub use qp::KktSolver;
pub use refinement::{MeshDecision, PhSettings, SegmentError, estimate, next_mesh};
pub use solution::{SegmentData, Solution, solve};
pub use sqp::{
    Candidate, Checkpoint, HessianModel, INTERIOR_ITERATIONS, Interrupt, IterationLog,
    RESTORATION_STALL_STEPS, Residuals, SecondOrderCorrection, Settings, SqpResult, StepKind,
    Timing, solve as solve_nlp,
};
pub use status::Status;
pub use transcription::{Transcription, unit_random};
