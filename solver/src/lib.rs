//! `zpm-solver`: Legendre–Gauss pseudospectral transcription of optimal
//! control problems and an SQP method whose conic subproblems are solved by
//! Clarabel. Generic: it knows optimal control, not spacecraft.
//!
//! Layers, kept apart as in Clarabel.rs and argmin:
//!
//! - the problem: [`problem`] (data and the [`problem::Derivatives`] trait)
//!   and [`autodiff`] (exact derivatives from one scalar-generic function);
//! - the transcription: [`lg`] (points, weights, differentiation matrix)
//!   and [`transcription`] (the sparse NLP on a multi-segment mesh);
//! - the algorithm: [`sqp`] (merit, line search, termination, status),
//!   [`correction`] (least-squares second-order corrections),
//!   [`newton`] (the active-set Newton step near a solution) and
//!   [`presolve`] (grid sequencing from a coarse mesh);
//! - the subproblem backend: [`qp`] (Clarabel with data updates).
//!
//! [`solution::solve`] runs all of it and returns states, controls,
//! costates and their interpolants in problem units.

// Index loops over several parallel arrays are the clearest form of the
// numerical kernels here.
#![allow(clippy::needless_range_loop)]

pub mod autodiff;
pub mod correction;
pub mod exact_curvature;
pub mod lg;
pub mod multipliers;
pub mod newton;
pub mod presolve;
pub mod problem;
pub mod qp;
pub mod solution;
pub mod sparse;
pub mod sqp;
pub mod transcription;

pub use autodiff::{AutoDiff, OcpFunctions, Scalar};
pub use presolve::{Presolve, PresolveRecord};
pub use problem::{Affine, Bounds, Derivatives, Dims, Guess, Ocp, Scaling, SecondOrderCone};
pub use qp::KktSolver;
pub use solution::{Solution, solve};
pub use sqp::{
    HessianModel, IterationLog, Residuals, SecondOrderCorrection, Settings, Status, Timing,
};
pub use transcription::Mesh;
