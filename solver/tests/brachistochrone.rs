//! Brachistochrone, minimum time (free final time as a parameter scaling
//! the dynamics on τ ∈ [0, 1]). Analytic: the cycloid through the target.

use zpm_solver::{
    AutoDiff, Bounds, Dims, Guess, Mesh, Ocp, OcpFunctions, Scalar, Settings, Status, solve,
};

const G: f64 = 9.81;
const XF: f64 = 2.0;
const YF: f64 = 1.0;

struct Brachistochrone;

impl OcpFunctions for Brachistochrone {
    fn dims(&self) -> Dims {
        Dims {
            nx: 3,
            nu: 1,
            np: 1,
            ng: 0,
            ne: 0,
        }
    }
    // x right, y down, v speed, θ the angle below horizontal; p = tf.
    fn node<T: Scalar>(&self, _t: f64, x: &[T], u: &[T], p: &[T], out: &mut [T]) {
        let (s, c) = u[0].sin_cos();
        out[0] = p[0] * x[2] * c;
        out[1] = p[0] * x[2] * s;
        out[2] = p[0] * s * G;
    }
    fn endpoint<T: Scalar>(&self, _x0: &[T], _xf: &[T], p: &[T], out: &mut [T]) {
        out[0] = p[0];
    }
}

/// Time along the cycloid from rest at the origin through (XF, YF).
fn cycloid_time() -> f64 {
    // (φ − sin φ)/(1 − cos φ) = XF/YF, increasing in φ on (0, 2π).
    let (mut lo, mut hi) = (1e-6, 2.0 * std::f64::consts::PI - 1e-6);
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if (m - m.sin()) / (1.0 - m.cos()) < XF / YF {
            lo = m
        } else {
            hi = m
        }
    }
    let phi = 0.5 * (lo + hi);
    let r = YF / (1.0 - phi.cos());
    phi * (r / G).sqrt()
}

#[test]
fn minimum_time_is_the_cycloid() {
    let mut ocp = Ocp::new(AutoDiff::<_, 5, 7>::new(Brachistochrone), 0.0, 1.0);
    ocp.initial_state = vec![Some(0.0), Some(0.0), Some(0.0)];
    ocp.final_state = vec![Some(XF), Some(YF), None];
    ocp.param_bounds = Bounds {
        lower: vec![0.1],
        upper: vec![10.0],
    };
    ocp.control_bounds = Bounds {
        lower: vec![-std::f64::consts::PI],
        upper: vec![std::f64::consts::PI],
    };
    let guess = Guess {
        state: Box::new(|t| vec![XF * t, YF * t, 4.0 * t]),
        control: Box::new(|_| vec![0.5]),
        params: vec![1.0],
    };
    let t_star = cycloid_time();
    for mesh in [Mesh::uniform(1, 20), Mesh::uniform(4, 8)] {
        let sol = solve(&ocp, &mesh, &guess, &Settings::default());
        assert_eq!(sol.status, Status::Converged, "{:?}", sol.residuals);
        // Smooth problem: spectral accuracy, far below 1e-8 at these N.
        assert!(
            (sol.params[0] - t_star).abs() < 1e-8 * t_star,
            "tf = {} vs {t_star}",
            sol.params[0]
        );
        assert!(sol.iterations <= 30, "{} iterations", sol.iterations);
    }
}
