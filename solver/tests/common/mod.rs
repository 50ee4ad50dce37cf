//! Shared test problems.

use zpm_solver::{Dims, OcpFunctions, Scalar};

/// `ẍ = u` with running cost `½u²` (states: position, velocity).
pub struct DoubleIntegrator;

impl OcpFunctions for DoubleIntegrator {
    fn dims(&self) -> Dims {
        Dims {
            nx: 2,
            nu: 1,
            np: 0,
            ng: 0,
            ne: 0,
        }
    }
    fn node<T: Scalar>(&self, _t: f64, x: &[T], u: &[T], _p: &[T], out: &mut [T]) {
        out[0] = x[1];
        out[1] = u[0];
        out[2] = u[0] * u[0] * 0.5;
    }
}
