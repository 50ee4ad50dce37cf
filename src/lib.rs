//! `zpm`: zero-propellant maneuver planning for a space station steered by
//! control moment gyros.
//!
//! - [`model`]: MRP attitude, station and CMG dynamics, gravity gradient
//!   (generic over the scalar, for exact derivatives).
//! - [`problem`]: problem files (reading, validation, defaults).
//! - [`bounds`]: the paper's analytic existence bounds (Table 1).
//! - [`cmg`]: CMG array geometry and momentum-envelope coefficients.
//! - [`table2`]: the paper's worked example (Table 2).
//! - [`propagate`]: adaptive Runge–Kutta propagation (verification).
//! - [`cli`]: the command line.

pub mod audit;
pub mod bench;
pub mod bounds;
pub mod cli;
pub mod cmg;
pub mod error;
pub mod model;
pub mod output;
pub mod plan;
pub mod plots;
pub mod problem;
pub mod propagate;
pub mod refine;
pub mod reproduce;
pub mod table2;
pub mod trajectory;
pub mod verify;

pub use error::{InputError, ZpmError};
pub use problem::Problem;
