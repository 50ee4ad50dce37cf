//! How strongly open-loop flight amplifies a state error: the largest
//! singular value of the state transition matrix `Φ(tf, 0)` of the
//! dynamics linearised along the planned control (nondimensional states:
//! σ, ω/n, h/(J_ref n)).
//!
//! Why: verification flies the control open loop from `x(0)`, so a state
//! error ε early in the path reaches the end as up to `‖Φ‖ ε` (a bound:
//! errors along less amplified directions, or made later, grow less).
//! Under gravity gradient over a few orbits `‖Φ‖` reaches 1e10 and more;
//! where it is large enough to turn the collocation error into the miss,
//! the summary tells a user that the instability is the likely cause.

use nalgebra::{SMatrix, SVector, Vector3};
use num_dual::{DualVec, jacobian};

use crate::model;
use crate::pipeline::plan::Plan;
use crate::pipeline::propagate::{Propagation, integrate};
use crate::pipeline::verify;

/// State plus its 9 × 9 transition matrix, column by column.
const AUGMENTED: usize = 9 + 81;

/// `‖Φ(tf, 0)‖₂` along the plan's control, `tf_nd` its final time (solver
/// units); `None` when the propagation fails or `stop` holds first.
pub fn amplification(plan: &Plan, tf_nd: f64, stop: &dyn Fn() -> bool) -> Option<f64> {
    let nd_model = &plan.zocp.ocp.functions.functions.model;
    let sol = &plan.solution;
    let mut y0 = SVector::<f64, AUGMENTED>::zeros();
    y0.fixed_rows_mut::<9>(0)
        .copy_from(&verify::initial_state(plan));
    for i in 0..9 {
        y0[9 + 10 * i] = 1.0;
    }
    let f = |t: f64, y: &SVector<f64, AUGMENTED>, segment: usize| {
        let c = sol.control_in(segment, t);
        let u = Vector3::new(c[0], c[1], c[2]).map(DualVec::from_re);
        let x = SVector::<f64, 9>::from_fn(|i, _| y[i]);
        let (xdot, jac) = jacobian(|xd| model::state_derivative(nd_model, t, &xd, &u), &x);
        let phi = SMatrix::<f64, 9, 9>::from_column_slice(&y.as_slice()[9..]);
        let phi_dot = jac * phi;
        let mut dy = SVector::<f64, AUGMENTED>::zeros();
        dy.as_mut_slice()[..9].copy_from_slice(xdot.as_slice());
        dy.as_mut_slice()[9..].copy_from_slice(phi_dot.as_slice());
        dy
    };
    match integrate(
        f,
        0.0,
        y0,
        &[tf_nd],
        &sol.breaks(),
        verify::tolerances(),
        stop,
    ) {
        Propagation::Done { samples, .. } => {
            let last = samples.last()?;
            let phi = SMatrix::<f64, 9, 9>::from_column_slice(&last.as_slice()[9..]);
            spectral_norm(&phi)
        }
        Propagation::Failed { .. } => None,
    }
}

/// Implicit QR iterations the SVD may take before giving up (a 9 × 9
/// takes a few dozen).
const SVD_MAX_ITERATIONS: usize = 1000;

/// `‖m‖₂`, or `None` for a matrix that is not finite or whose SVD does not
/// converge; scaled by its largest entry first so that no product
/// overflows (nalgebra's SVD loops forever on non-finite input).
fn spectral_norm(m: &SMatrix<f64, 9, 9>) -> Option<f64> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let scale = m.amax();
    if scale == 0.0 {
        return Some(0.0);
    }
    let svd = (m / scale).try_svd(false, false, f64::EPSILON, SVD_MAX_ITERATIONS)?;
    let s = svd.singular_values.max() * scale;
    s.is_finite().then_some(s)
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::problem::Problem;

    /// `‖Φ‖` from the variational equation against central differences of
    /// the propagated end state (independent but for the integrator):
    /// a gravity-gradient pitch over 1.05 orbits, whose `‖Φ‖` is about
    /// 1.8e4 (the differences agree to 2e-7 at a step of 1e-7, their
    /// truncation error falling as its square).
    #[test]
    fn the_transition_matrix_norm_matches_finite_differences() {
        let text = r#"{"orbit": {"rate_rad_s": 0.0011},
            "station": {"inertia_kg_m2": [3e6, 5e6, 8e6]},
            "maneuver": {"axis": "pitch", "angle_deg": 90, "duration_s": 6000},
            "environment": {"gravity_gradient": true},
            "transcription": {"nodes": 40, "segments": 8, "refine": false},
            "solver": {"starts": 1}}"#;
        let p =
            Problem::from_json_str(Path::new("pitch90_gg.json"), text).expect("a valid problem");
        let r = crate::pipeline::run(p, None, false).expect("a solve");
        let plan = &r.plan;
        let tf = r.problem.maneuver.duration_s / plan.zocp.units.time_s();
        let g = amplification(plan, tf, &|| false).expect("a finite amplification");

        let nd_model = &plan.zocp.ocp.functions.functions.model;
        let sol = &plan.solution;
        let x0 = verify::initial_state(plan);
        let f = |t: f64, x: &SVector<f64, 9>, segment: usize| {
            let c = sol.control_in(segment, t);
            model::state_derivative(nd_model, t, x, &Vector3::new(c[0], c[1], c[2]))
        };
        let breaks = sol.breaks();
        let tol = verify::tolerances();
        let end = |x: SVector<f64, 9>| match integrate(f, 0.0, x, &[tf], &breaks, tol, &|| false) {
            Propagation::Done { samples, .. } => samples[0],
            Propagation::Failed { reason, .. } => panic!("propagation failed: {reason}"),
        };
        let delta = 1e-7;
        let mut phi = SMatrix::<f64, 9, 9>::zeros();
        for k in 0..9 {
            let (mut a, mut b) = (x0, x0);
            a[k] += delta;
            b[k] -= delta;
            phi.set_column(k, &((end(a) - end(b)) / (2.0 * delta)));
        }
        let g_fd = phi.singular_values().max();
        assert!(g > 1e3, "a gravity-gradient orbit amplifies: ‖Φ‖ = {g:e}");
        assert!(
            (g_fd / g - 1.0).abs() < 1e-5,
            "‖Φ‖ {g:e} from the variational equation, {g_fd:e} from differences"
        );
    }

    /// A transition matrix that overflowed has no norm (not a hang), and
    /// one with entries near the top of the range keeps its exact norm.
    #[test]
    fn the_norm_of_an_overflowed_or_huge_matrix() {
        let mut m = SMatrix::<f64, 9, 9>::zeros();
        m[(0, 0)] = f64::NAN;
        assert_eq!(spectral_norm(&m), None);
        m[(0, 0)] = f64::INFINITY;
        assert_eq!(spectral_norm(&m), None);
        let big = SMatrix::<f64, 9, 9>::identity() * 1e300;
        let s = spectral_norm(&big).expect("a finite norm");
        assert!((s / 1e300 - 1.0).abs() < 1e-14, "{s:e}");
        assert_eq!(spectral_norm(&SMatrix::zeros()), Some(0.0));
    }
}
