//! The scalar-generic ZPM node and endpoint functions (dynamics, running
//! cost, endpoint cost), differentiated exactly by num-dual.

use nalgebra::{SVector, Vector3};
use zpm_solver::{Dims, OcpFunctions, Scalar};

use crate::model::{self, StationModel};
use crate::problem::ObjectiveKind;

/// The scalar-generic ZPM functions, in the solver's units.
#[derive(Debug, Clone)]
pub struct ZpmFunctions {
    /// Nondimensional station model.
    pub model: StationModel,
    /// Objective.
    pub objective: ObjectiveKind,
    /// ε: torque weight in nondimensional units (`w_u J_ref n²`, or
    /// `w_τ n²` of `momentum-energy`).
    pub epsilon: f64,
    /// `w_p / n` of `peak-squared-energy` (nondimensional).
    pub peak_weight: f64,
    /// `w_e` of `peak-squared-energy`.
    pub energy_weight: f64,
    /// `ḣ̄_max`, the momentum-rate limit in torque units, if any: a path
    /// inequality `(|ḣ̄|² − ḣ̄_max²)/ḣ̄_max² ≤ 0`, or `|ḣ̄|²/ḣ̄_max² − s² ≤ 0`
    /// with the least-drive objective (`s` the parameter).
    pub momentum_rate_max: Option<f64>,
    /// Bounds `b_i` on the quaternion's vector part, if any: path
    /// inequalities `(q_i² − b_i²)/b_i² ≤ 0`, `q = 2σ/(1 + σᵀσ)`.
    pub quaternion_vector_max: Option<[f64; 3]>,
}

impl ZpmFunctions {
    /// Path inequalities: the momentum rate, then the quaternion bounds.
    fn path_rows(&self) -> usize {
        usize::from(self.momentum_rate_max.is_some())
            + if self.quaternion_vector_max.is_some() {
                3
            } else {
                0
            }
    }
}

impl OcpFunctions for ZpmFunctions {
    fn dims(&self) -> Dims {
        Dims {
            nx: 9,
            nu: 3,
            np: 1,
            ng: self.path_rows(),
            ne: 0,
        }
    }

    fn node<T: Scalar>(&self, t: f64, x: &[T], u: &[T], p: &[T], out: &mut [T]) {
        let xs = SVector::<T, 9>::from_fn(|i, _| x[i]);
        let us = Vector3::new(u[0], u[1], u[2]);
        let xdot = model::state_derivative(&self.model, t, &xs, &us);
        out[..9].copy_from_slice(xdot.as_slice());
        let u2 = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
        out[9] = match self.objective {
            ObjectiveKind::PeakMomentum | ObjectiveKind::LeastDriveScale => u2 * self.epsilon,
            ObjectiveKind::PeakSquaredEnergy => u2 * self.energy_weight,
            ObjectiveKind::TorqueEnergy => u2,
            ObjectiveKind::MomentumEnergy => {
                x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + u2 * self.epsilon
            }
        };
        let mut row = 10;
        if let Some(limit) = self.momentum_rate_max {
            let hdot = Vector3::new(xdot[6], xdot[7], xdot[8]);
            out[row] = if self.objective == ObjectiveKind::LeastDriveScale {
                hdot.dot(&hdot) * (1.0 / (limit * limit)) - p[0] * p[0]
            } else {
                (hdot.dot(&hdot) - limit * limit) * (1.0 / (limit * limit))
            };
            row += 1;
        }
        if let Some(b) = self.quaternion_vector_max {
            let s2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
            let k = (s2 + 1.0).recip() * 2.0;
            for i in 0..3 {
                let q = x[i] * k;
                out[row + i] = (q * q - b[i] * b[i]) * (1.0 / (b[i] * b[i]));
            }
        }
    }

    fn endpoint<T: Scalar>(&self, _x0: &[T], _xf: &[T], p: &[T], out: &mut [T]) {
        match self.objective {
            ObjectiveKind::PeakMomentum | ObjectiveKind::LeastDriveScale => out[0] = p[0],
            ObjectiveKind::PeakSquaredEnergy => out[0] = p[0] * p[0] * self.peak_weight,
            _ => {}
        }
    }
}
