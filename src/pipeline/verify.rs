//! Verification of a planned path by propagation (docs/model.md, verification).
//!
//! The dynamics are integrated from the boundary state `x(0)` with the
//! solver's exact control interpolant (Lagrange polynomial through each
//! segment's LG nodes, with steps landing on the segment boundaries where it
//! may jump) by adaptive Dormand–Prince at rtol [`PROPAGATION_RTOL`], in
//! the solver's nondimensional units. The final state is compared with the target and
//! the propagated `|h(t)|` gives the propagated peak.

use nalgebra::{SVector, Vector3};
use serde::Serialize;

use crate::model;
use crate::pipeline::plan::Plan;
use crate::pipeline::propagate::{Propagation, Tolerances, integrate};

/// The propagation's step budget: a ZPM of 100 orbits at
/// [`PROPAGATION_RTOL`] takes well under a tenth of it.
pub const MAX_STEPS: usize = 2_000_000;

/// Relative tolerance of the propagation, per component (the absolute
/// one is a hundredth of it, in the nondimensional states). Why this
/// tight: over a few orbits under gravity gradient the flight is unstable
/// and amplifies the integrator's own error; on a 120° yaw over 2.3 orbits
/// 1e-10 puts 2.7e-4 of the 1e-3 a verified path may miss by into the
/// final MRP error, 1e-12 4e-6 (against 1e-13).
pub const PROPAGATION_RTOL: f64 = 1e-12;

/// Largest final MRP error a verified path may have.
pub const MAX_ATTITUDE_ERROR: f64 = 1e-3;
/// Largest final rate error (rad/s) a verified path may have.
pub const MAX_RATE_ERROR_RAD_S: f64 = 1e-5;

/// What propagation found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verification {
    /// `|σ(tf) − σ_f|` (the nearer of σ and its shadow).
    pub final_attitude_error: f64,
    /// The same as a rotation angle (deg).
    pub final_attitude_error_deg: f64,
    /// `|ω(tf) − ω_o(σ_f)|` (rad/s).
    pub final_rate_error_rad_s: f64,
    /// `|h(tf) − h_f|` when the final momentum is fixed (N·m·s).
    #[serde(rename = "final_momentum_error_Nms")]
    pub final_momentum_error_nms: Option<f64>,
    /// Largest propagated `|h|` on the dense grid (N·m·s).
    #[serde(rename = "propagated_peak_momentum_Nms")]
    pub propagated_peak_momentum_nms: f64,
    /// Largest difference between propagated and planned `|h|` on the grid (N·m·s).
    #[serde(rename = "max_momentum_deviation_Nms")]
    pub max_momentum_deviation_nms: f64,
    /// Integrator steps.
    pub steps: usize,
    /// Whether the final errors are within [`MAX_ATTITUDE_ERROR`] and
    /// [`MAX_RATE_ERROR_RAD_S`] (and 1e-3 of the peak for fixed momentum).
    pub passed: bool,
    /// Why propagation failed, if it did.
    pub failure: Option<String>,
    /// For a reported path whose propagation misses the target: a bound on
    /// how much open-loop flight amplifies a state error, `‖Φ(tf, 0)‖₂`
    /// ([`crate::pipeline::sensitivity`]). Written only when computed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub open_loop_amplification: Option<f64>,
}

/// The plan's initial state `x(0)` (solver units; the problem fixes all
/// nine entries, so the 0 for a free one is never read).
pub fn initial_state(plan: &Plan) -> SVector<f64, 9> {
    let x0 = &plan.zocp.ocp.initial_state;
    SVector::<f64, 9>::from_fn(|i, _| x0.get(i).copied().flatten().unwrap_or(0.0))
}

/// The propagation tolerances of every verification: relative
/// [`PROPAGATION_RTOL`], absolute a hundredth of it (states are O(1) in
/// solver units).
pub fn tolerances() -> Tolerances {
    Tolerances {
        rtol: PROPAGATION_RTOL,
        atol: 1e-2 * PROPAGATION_RTOL,
        max_steps: MAX_STEPS,
    }
}

/// Propagate a plan's control and compare with its targets; `times_s` is
/// the dense grid (s), `planned_h` the planned `|h|` there (N·m·s); the
/// propagation stops early when `stop` holds (an interrupt, the time
/// budget's grace).
pub fn verify(
    plan: &Plan,
    times_s: &[f64],
    planned_h: &[f64],
    stop: &dyn Fn() -> bool,
) -> Verification {
    let u = &plan.zocp.units;
    let nd_model = &plan.zocp.ocp.functions.functions.model;
    let sol = &plan.solution;
    let x0 = initial_state(plan);
    let t_nd: Vec<f64> = times_s.iter().map(|t| t / u.time_s()).collect();
    let breaks = sol.breaks();
    let f = |t: f64, x: &SVector<f64, 9>, segment: usize| {
        let c = sol.control_in(segment, t);
        model::state_derivative(nd_model, t, x, &Vector3::new(c[0], c[1], c[2]))
    };
    let tol = tolerances();
    let fail = |reason: String| Verification {
        final_attitude_error: f64::NAN,
        final_attitude_error_deg: f64::NAN,
        final_rate_error_rad_s: f64::NAN,
        final_momentum_error_nms: None,
        propagated_peak_momentum_nms: f64::NAN,
        max_momentum_deviation_nms: f64::NAN,
        steps: 0,
        passed: false,
        failure: Some(reason),
        open_loop_amplification: None,
    };
    let (samples, steps) = match integrate(f, 0.0, x0, &t_nd, &breaks, tol, stop) {
        Propagation::Done { samples, steps } => (samples, steps),
        Propagation::Failed { t_reached, reason } => {
            return fail(format!(
                "propagation stopped at t = {:.3} s: {reason}",
                t_reached * u.time_s()
            ));
        }
    };
    let Some(last) = samples.last() else {
        return fail("no output times".into());
    };
    let m = &plan.zocp.ocp.final_state;
    let target = |i: usize| m[i].unwrap_or(0.0);
    let sigma = Vector3::new(last[0], last[1], last[2]);
    let sigma_f = Vector3::new(target(0), target(1), target(2));
    let shadow = -sigma / sigma.norm_squared().max(1e-300);
    let att = (sigma - sigma_f).norm().min((shadow - sigma_f).norm());
    let c_err = model::dcm(&sigma) * model::dcm(&sigma_f).transpose();
    let angle_deg = ((c_err.trace() - 1.0) / 2.0)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();
    let w_err = (Vector3::new(last[3], last[4], last[5])
        - Vector3::new(target(3), target(4), target(5)))
    .norm()
        * u.n_rad_s;
    let hbar = u.momentum_nms();
    let h_err = plan
        .zocp
        .final_momentum_nms
        .map(|h_f| (Vector3::new(last[6], last[7], last[8]) - h_f / hbar).norm() * hbar);
    let h_prop: Vec<f64> = samples
        .iter()
        .map(|x| (x[6] * x[6] + x[7] * x[7] + x[8] * x[8]).sqrt() * hbar)
        .collect();
    let peak = h_prop.iter().copied().fold(0.0, f64::max);
    let dev = h_prop
        .iter()
        .zip(planned_h)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let passed = att < MAX_ATTITUDE_ERROR
        && w_err < MAX_RATE_ERROR_RAD_S
        && h_err.is_none_or(|e| e < 1e-3 * peak.max(1.0));
    Verification {
        final_attitude_error: att,
        final_attitude_error_deg: angle_deg,
        final_rate_error_rad_s: w_err,
        final_momentum_error_nms: h_err,
        propagated_peak_momentum_nms: peak,
        max_momentum_deviation_nms: dev,
        steps,
        passed,
        failure: None,
        open_loop_amplification: None,
    }
}
