//! The ZPM optimal control problem (MODEL.md §2–5) built from a problem
//! file, in the nondimensional units of MODEL.md §2, and its solution.
//!
//! Units inside the solver: `t̄ = n t`, `ω̄ = ω/n`, `J̄ = J/J_ref`,
//! `h̄ = h/(J_ref n)`, `ū = u/(J_ref n²)`, with `J_ref = trace(J)/3`.
//! The equations keep their shape with `n = 1`. Everything reported is SI.

use nalgebra::{SVector, Vector3};
use zpm_solver::{
    Affine, AutoDiff, Bounds, Dims, Guess, Mesh, Ocp, OcpFunctions, Scalar, SecondOrderCone,
    Settings, Solution,
};

use crate::model::{self, StationModel};
use crate::problem::{ObjectiveKind, Problem};

/// Node variable size: 9 states, 3 controls, 1 parameter (the peak `p̄`).
pub const NZ: usize = 13;
/// Endpoint variable size: `2·9 + 1`.
pub const NE: usize = 19;

/// Unit conversions between SI and the solver's nondimensional units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Units {
    /// Orbit rate `n` (rad/s).
    pub n_rad_s: f64,
    /// Reference inertia `J_ref` (kg·m²).
    pub j_ref_kg_m2: f64,
}

impl Units {
    /// Units of a problem: `J_ref = trace(J)/3`.
    pub fn of(p: &Problem) -> Self {
        Self {
            n_rad_s: p.orbit_rate_rad_s,
            j_ref_kg_m2: p.inertia_kg_m2.trace() / 3.0,
        }
    }
    /// N·m·s per unit of `h̄`.
    pub fn momentum_nms(&self) -> f64 {
        self.j_ref_kg_m2 * self.n_rad_s
    }
    /// N·m per unit of `ū`.
    pub fn torque_nm(&self) -> f64 {
        self.j_ref_kg_m2 * self.n_rad_s * self.n_rad_s
    }
    /// Seconds per unit of `t̄`.
    pub fn time_s(&self) -> f64 {
        1.0 / self.n_rad_s
    }
}

/// The scalar-generic ZPM functions.
#[derive(Debug, Clone)]
pub struct ZpmFunctions {
    /// Nondimensional station model.
    pub model: StationModel,
    /// Objective.
    pub objective: ObjectiveKind,
    /// ε: torque weight in nondimensional units (`w_u J_ref n²`).
    pub epsilon: f64,
}

impl OcpFunctions for ZpmFunctions {
    fn dims(&self) -> Dims {
        Dims {
            nx: 9,
            nu: 3,
            np: 1,
            ng: 0,
            ne: 0,
        }
    }

    fn node<T: Scalar>(&self, _t: f64, x: &[T], u: &[T], _p: &[T], out: &mut [T]) {
        let xs = SVector::<T, 9>::from_fn(|i, _| x[i]);
        let us = Vector3::new(u[0], u[1], u[2]);
        let xdot = model::state_derivative(&self.model, &xs, &us);
        out[..9].copy_from_slice(xdot.as_slice());
        let u2 = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
        out[9] = match self.objective {
            ObjectiveKind::PeakMomentum => u2 * self.epsilon,
            ObjectiveKind::TorqueEnergy => u2,
            ObjectiveKind::MomentumEnergy => x[6] * x[6] + x[7] * x[7] + x[8] * x[8],
        };
    }

    fn endpoint<T: Scalar>(&self, _x0: &[T], _xf: &[T], p: &[T], out: &mut [T]) {
        if self.objective == ObjectiveKind::PeakMomentum {
            out[0] = p[0];
        }
    }
}

/// The transcribed-ready problem and what is needed to read its solution.
pub struct ZpmOcp {
    /// The optimal control problem (nondimensional).
    pub ocp: Ocp<AutoDiff<ZpmFunctions, NZ, NE>>,
    /// Units.
    pub units: Units,
    /// Mesh.
    pub mesh: Mesh,
    /// Momentum bound `|h| ≤ h_max` enforced (N·m·s), from the constraints
    /// and from `k_min h0` (the smaller), if any.
    pub momentum_limit_nms: Option<f64>,
}

/// The hardware momentum limit of a problem: the smaller of
/// `constraints.momentum_max_Nms` and `k_min · cmg.h0_Nms` (N·m·s).
pub fn momentum_limit_nms(p: &Problem) -> Option<f64> {
    let hw = p.cmg.h0_nms.map(|h0| p.cmg.k_min * h0);
    match (p.constraints.momentum_max_nms, hw) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Build the ZPM optimal control problem of a validated problem, on the
/// problem's mesh or on `nodes_per_segment` when given.
pub fn build(p: &Problem, nodes_per_segment: Option<Vec<usize>>) -> ZpmOcp {
    let units = Units::of(p);
    let nd = p.station_model().nondimensional(units.j_ref_kg_m2);
    let funcs = ZpmFunctions {
        model: nd,
        objective: p.objective,
        epsilon: p.torque_weight_per_nm * units.torque_nm(),
    };
    let t_end = p.maneuver.duration_s / units.time_s();
    let mut ocp = Ocp::new(AutoDiff::<_, NZ, NE>::new(funcs), 0.0, t_end);
    let m = &p.maneuver;
    let hbar = units.momentum_nms();
    let w0 = model::orbit_frame_rate(&m.sigma0, 1.0);
    let wf = model::orbit_frame_rate(&m.sigma_f, 1.0);
    let h0 = m.h_initial_nms / hbar;
    ocp.initial_state = (0..3)
        .map(|i| Some(m.sigma0[i]))
        .chain((0..3).map(|i| Some(w0[i])))
        .chain((0..3).map(|i| Some(h0[i])))
        .collect();
    ocp.final_state = (0..3)
        .map(|i| Some(m.sigma_f[i]))
        .chain((0..3).map(|i| Some(wf[i])))
        .chain((0..3).map(|i| m.h_final_nms.map(|h| h[i] / hbar)))
        .collect();
    let c = &p.constraints;
    if let Some(w) = c.rate_max_rad_s {
        let wb = w / units.n_rad_s;
        for i in 3..6 {
            ocp.state_bounds.lower[i] = -wb;
            ocp.state_bounds.upper[i] = wb;
        }
    }
    let h_idx = || vec![Affine::var(6), Affine::var(7), Affine::var(8)];
    let mut cones = vec![SecondOrderCone {
        t: Affine::constant(c.mrp_norm_max),
        v: vec![Affine::var(0), Affine::var(1), Affine::var(2)],
    }];
    if p.objective == ObjectiveKind::PeakMomentum {
        // |h̄| ≤ p̄ at every state point, both ends included; p̄ ≥ 0.
        cones.push(SecondOrderCone {
            t: Affine::var(12),
            v: h_idx(),
        });
        ocp.param_bounds = Bounds {
            lower: vec![0.0],
            upper: vec![f64::INFINITY],
        };
    } else {
        ocp.param_bounds = Bounds {
            lower: vec![0.0],
            upper: vec![0.0],
        };
    }
    let limit = momentum_limit_nms(p);
    if let Some(hmax) = limit {
        cones.push(SecondOrderCone {
            t: Affine::constant(hmax / hbar),
            v: h_idx(),
        });
    }
    if let Some(umax) = c.torque_max_nm {
        cones.push(SecondOrderCone {
            t: Affine::constant(umax / units.torque_nm()),
            v: vec![Affine::var(9), Affine::var(10), Affine::var(11)],
        });
    }
    ocp.cones = cones;
    let per = nodes_per_segment.unwrap_or_else(|| p.nodes_per_segment.clone());
    ZpmOcp {
        ocp,
        units,
        mesh: Mesh::equal_segments(per),
        momentum_limit_nms: limit,
    }
}

/// The default initial guess (nondimensional): eigen-axis MRP
/// interpolation `σ(s) = MRP(R(e, Φ s) C(σ₀))` with `s = t/T` smoothed to
/// start and end at rest relative to LVLH, the kinematically consistent rate
/// (LVLH hold plus the eigen-axis rate), zero control and the initial
/// momentum held; `p̄` the largest guessed `|h̄|`.
pub fn default_guess(p: &Problem, units: &Units) -> Guess {
    guess(p, units, GuessKind::SmoothEigenAxis)
}

/// Initial guesses for studies of local optima.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GuessKind {
    /// Eigen-axis rotation with a smoothstep profile (the default).
    SmoothEigenAxis,
    /// Eigen-axis rotation at constant rate.
    LinearEigenAxis,
    /// Eigen-axis attitude profile, but LVLH-hold rates (no maneuver rate).
    HoldRates,
}

impl GuessKind {
    /// All kinds.
    pub const ALL: [GuessKind; 3] = [
        GuessKind::SmoothEigenAxis,
        GuessKind::LinearEigenAxis,
        GuessKind::HoldRates,
    ];
}

/// An initial guess of the given kind (nondimensional).
pub fn guess(p: &Problem, units: &Units, kind: GuessKind) -> Guess {
    let m = p.maneuver.clone();
    let t_end = m.duration_s / units.time_s();
    let h0 = m.h_initial_nms / units.momentum_nms();
    let c0 = model::dcm(&m.sigma0);
    let profile = move |s: f64| match kind {
        GuessKind::LinearEigenAxis => (s, 1.0),
        _ => (s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s)),
    };
    let sigma_at = move |t: f64| {
        let s = (t / t_end).clamp(0.0, 1.0);
        let (f, _) = profile(s);
        model::mrp_from_dcm(&(model::dcm_from_axis_angle(&m.axis, m.angle_rad * f) * c0))
    };
    let axis = m.axis;
    let angle = m.angle_rad;
    let state = move |t: f64| {
        let s = (t / t_end).clamp(0.0, 1.0);
        let (_, df) = profile(s);
        let rate = if kind == GuessKind::HoldRates {
            0.0
        } else {
            angle * df / t_end
        };
        let sigma = sigma_at(t);
        let w = model::orbit_frame_rate(&sigma, 1.0) + axis * rate;
        vec![
            sigma[0], sigma[1], sigma[2], w[0], w[1], w[2], h0[0], h0[1], h0[2],
        ]
    };
    Guess {
        state: Box::new(state),
        control: Box::new(|_| vec![0.0; 3]),
        params: vec![h0.norm()],
    }
}

/// Segments from which a problem without a `solver.presolve` key is
/// presolved on a coarse mesh. Measured at 160/32 and 320/32 on six
/// problems (README): the same peaks; 0.30–0.64 of the time on yaw 90°,
/// yaw 90° gg and roll 90° gg; roll 90° converges where the plain solve
/// reaches its iteration limit; pitch 90° gg 0.87–1.02 and yaw 180°
/// 0.95–1.14 (at the limit either way on three of those four). At 40/8 it
/// would move pitch 90° gg to another local optimum (2440.07 against
/// 2433.42 N·m·s), so the shipped problems' meshes (40/8) and the mesh
/// convergence studies (up to 80/16) keep the plain solve. (`reproduce`'s
/// gravity-gradient study at 160/32 is presolved: the same peaks to
/// 2e-4 N·m·s, 5 iterations instead of 10–11.)
pub const AUTO_PRESOLVE_SEGMENTS: usize = 32;

/// KKT residual below which `solver.newton` tries the active-set Newton
/// steps (`zpm_solver::Settings::newton_kkt`). 1e-3 took yaw 90° at 40/8
/// 15 iterations against 12 (its Newton steps then start at iteration 11
/// instead of 9), and as many as 1e-2 on the other meshes measured (README).
pub const NEWTON_KKT: f64 = 1e-2;

/// SQP settings from the problem file's `solver` section.
pub fn settings(p: &Problem, verbose: bool) -> Settings {
    Settings {
        tolerance: p.solver.tolerance,
        max_iterations: p.solver.max_iterations,
        verbose,
        kkt_refinement: p.solver.kkt_refinement,
        newton_kkt: p.solver.newton.then_some(NEWTON_KKT),
        cone_screening: p.solver.cone_screening,
        hessian: match p.solver.hessian {
            crate::problem::HessianSpec::Objective => zpm_solver::HessianModel::Objective,
            crate::problem::HessianSpec::Lagrangian => zpm_solver::HessianModel::Lagrangian,
            crate::problem::HessianSpec::Exact => zpm_solver::HessianModel::Exact,
        },
        ..Settings::default()
    }
}

/// A solved ZPM problem: the solver's solution and the SI reading of it.
pub struct Plan {
    /// The problem.
    pub zocp: ZpmOcp,
    /// The solver's solution (nondimensional).
    pub solution: Solution,
}

impl Plan {
    /// Solve `p` from the default guess (or `guess`) with `settings`, after
    /// a coarse presolve when the problem asks for one (`solver.presolve`).
    pub fn solve(
        p: &Problem,
        nodes_per_segment: Option<Vec<usize>>,
        guess: Option<Guess>,
        settings: &Settings,
    ) -> Self {
        let zocp = build(p, nodes_per_segment);
        let guess = guess.unwrap_or_else(|| default_guess(p, &zocp.units));
        let mut settings = settings.clone();
        let presolve = p
            .solver
            .presolve
            .unwrap_or(zocp.mesh.nodes.len() >= AUTO_PRESOLVE_SEGMENTS);
        if presolve && settings.presolve.is_none() {
            settings.presolve = zpm_solver::Presolve::for_mesh(&zocp.mesh);
        }
        let solution = zpm_solver::solve(&zocp.ocp, &zocp.mesh, &guess, &settings);
        Self { zocp, solution }
    }

    /// Objective in SI (N·m·s for peak-momentum, else the integral's units).
    pub fn objective_si(&self) -> f64 {
        let u = &self.zocp.units;
        let nd = self.solution.objective;
        match self.zocp.ocp.functions.functions.objective {
            ObjectiveKind::PeakMomentum => nd * u.momentum_nms(),
            ObjectiveKind::MomentumEnergy => nd * u.momentum_nms().powi(2) * u.time_s(),
            ObjectiveKind::TorqueEnergy => nd * u.torque_nm().powi(2) * u.time_s(),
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
