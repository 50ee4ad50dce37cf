//! A solved ZPM problem on one mesh: the solver's solution and its reading
//! in SI units.

use nalgebra::Vector3;
use zpm_solver::{Guess, Mesh, Presolve, Settings, Solution, SolverError};

use crate::ocp::{self, Sense, ZpmOcp};
use crate::problem::{ObjectiveKind, Problem};

/// A solved ZPM problem: the solver's solution and the SI reading of it.
#[derive(Clone)]
pub struct Plan {
    /// The problem.
    pub zocp: ZpmOcp,
    /// The solver's solution (nondimensional).
    pub solution: Solution,
}

impl Plan {
    /// Solve `p` on `mesh` (default: the problem's) toward `sense`'s final
    /// MRP from the default guess (or `guess`) with `settings`, after a
    /// coarse presolve when the problem asks for one (`solver.presolve`,
    /// by default from [`ocp::AUTO_PRESOLVE_SEGMENTS`] segments).
    ///
    /// # Errors
    /// A [`SolverError`] only for a problem the solver refuses to set up
    /// (a validated problem file never builds a malformed one).
    pub fn solve(
        p: &Problem,
        mesh: Option<Mesh>,
        sense: Sense,
        guess: Option<Guess>,
        settings: &Settings,
    ) -> Result<Self, SolverError> {
        let zocp = ocp::build_toward(p, mesh, sense);
        let guess = guess.unwrap_or_else(|| ocp::default_guess(p, &zocp.units));
        let presolve = p
            .solver
            .presolve
            .unwrap_or(zocp.mesh.nodes.len() >= ocp::AUTO_PRESOLVE_SEGMENTS);
        let sequenced = presolve.then(|| Presolve::for_mesh(&zocp.mesh)).flatten();
        let solution = match &sequenced {
            Some(pre) => zpm_solver::solve_sequenced(&zocp.ocp, &zocp.mesh, &guess, settings, pre)?,
            None => zpm_solver::solve(&zocp.ocp, &zocp.mesh, &guess, settings)?,
        };
        Ok(Self { zocp, solution })
    }

    /// Objective in SI (N·m·s for peak-momentum, dimensionless for the
    /// least drive scale, else the integral's units).
    pub fn objective_si(&self) -> f64 {
        let u = &self.zocp.units;
        let nd = self.solution.objective;
        match self.zocp.ocp.functions.functions.objective {
            ObjectiveKind::PeakMomentum => nd * u.momentum_nms(),
            ObjectiveKind::PeakSquaredEnergy => nd * u.torque_nm().powi(2) / u.n_rad_s,
            ObjectiveKind::MomentumEnergy => nd * u.momentum_nms().powi(2) * u.time_s(),
            ObjectiveKind::TorqueEnergy => nd * u.torque_nm().powi(2) * u.time_s(),
            ObjectiveKind::LeastDriveScale => nd,
        }
    }

    /// SI state `(σ, ω rad/s, h N·m·s)` from a nondimensional one.
    pub fn state_si(&self, x: &[f64]) -> [f64; 9] {
        let u = &self.zocp.units;
        let mut s = [0.0; 9];
        for i in 0..3 {
            s[i] = x[i];
            s[3 + i] = x[3 + i] * u.n_rad_s;
            s[6 + i] = x[6 + i] * u.momentum_nms();
        }
        s
    }

    /// SI state at time `t_s` (s) from the solution's interpolant.
    pub fn state_at_s(&self, t_s: f64) -> [f64; 9] {
        self.state_si(&self.solution.state_at(t_s / self.zocp.units.time_s()))
    }

    /// SI control (N·m) at time `t_s` (s) from the exact control interpolant.
    pub fn control_at_s(&self, t_s: f64) -> Vector3<f64> {
        let u = self.solution.control_at(t_s / self.zocp.units.time_s());
        Vector3::new(u[0], u[1], u[2]) * self.zocp.units.torque_nm()
    }

    /// The optimised peak `p` (N·m·s) of the peak-momentum objective.
    pub fn optimised_peak_nms(&self) -> Option<f64> {
        let peak = self.zocp.ocp.functions.functions.objective.has_peak();
        peak.then(|| self.solution.params[0] * self.zocp.units.momentum_nms())
    }

    /// Largest `|h|` (N·m·s) over the state points.
    pub fn peak_nodes_nms(&self) -> f64 {
        let hbar = self.zocp.units.momentum_nms();
        self.solution
            .states
            .iter()
            .map(|x| (x[6] * x[6] + x[7] * x[7] + x[8] * x[8]).sqrt() * hbar)
            .fold(0.0, f64::max)
    }
}
