//! Brachistochrone, minimum time (free final time as a parameter scaling
//! the dynamics on τ ∈ [0, 1]). Analytic: the cycloid through the target.

use zpm_solver::{
    AutoDiff, Bounds, Dims, Guess, Mesh, Ocp, OcpFunctions, Presolve, Scalar, Settings, Solution,
    Status, StepKind, solve, solve_sequenced,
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

fn problem() -> Ocp<AutoDiff<Brachistochrone, 5, 7>> {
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
    ocp
}

fn guess() -> Guess {
    Guess {
        state: Box::new(|t| vec![XF * t, YF * t, 4.0 * t]),
        control: Box::new(|_| vec![0.5]),
        params: vec![1.0],
    }
}

#[test]
fn minimum_time_is_the_cycloid() {
    let (ocp, guess) = (problem(), guess());
    let t_star = cycloid_time();
    for mesh in [Mesh::uniform(1, 20), Mesh::uniform(4, 8)] {
        assert_reaches_cycloid(
            &solve(&ocp, &mesh, &guess, &Settings::default()).unwrap(),
            t_star,
        );
    }
}

/// Converged to the cycloid time within 1e-8 (smooth problem: spectral
/// accuracy, far below 1e-8 at these N) in at most 30 SQP iterations.
fn assert_reaches_cycloid(sol: &Solution, t_star: f64) {
    assert_eq!(sol.status, Status::Converged, "{:?}", sol.residuals);
    assert!(
        (sol.params[0] - t_star).abs() < 1e-8 * t_star,
        "tf = {} vs {t_star}",
        sol.params[0]
    );
    assert!(sol.iterations <= 30, "{} iterations", sol.iterations);
}

/// Grid sequencing reaches the same optimum: the coarse solve (6 points on
/// 2 segments, KKT 1e-6) is converged and used, its time is counted, and
/// from it the 8 × 8 mesh needs fewer SQP iterations than from the rough
/// guess (the coarse cycloid is within its discretisation error of the
/// fine one, the straight-line guess is not).
#[test]
fn presolve_reaches_the_cycloid_in_fewer_fine_iterations() {
    let (ocp, guess) = (problem(), guess());
    let t_star = cycloid_time();
    let mesh = Mesh::uniform(8, 8);
    let direct = solve(&ocp, &mesh, &guess, &Settings::default()).unwrap();
    let pre = Presolve::for_mesh(&mesh).expect("a coarser mesh");
    assert_eq!(pre.mesh.nodes, vec![6, 6]);
    let sol = solve_sequenced(&ocp, &mesh, &guess, &Settings::default(), &pre).unwrap();
    assert_eq!(sol.status, Status::Converged, "{:?}", sol.residuals);
    assert!((sol.params[0] - t_star).abs() < 1e-8 * t_star);
    let pre = sol.presolve.as_ref().expect("a presolve record");
    assert_eq!(pre.status, Status::Converged);
    assert!(pre.used && pre.iterations > 0);
    assert!(sol.timing.total >= pre.time_s);
    assert!(
        sol.iterations < direct.iterations,
        "{} fine iterations after the presolve, {} without",
        sol.iterations,
        direct.iterations
    );
    assert!(direct.presolve.is_none());
}

#[test]
fn coarse_mesh_is_a_quarter_of_the_segments_at_six_points() {
    let coarse = |k, n| Presolve::coarse_mesh(&Mesh::uniform(k, n)).map(|m| m.nodes);
    assert_eq!(coarse(8, 5), Some(vec![6, 6]));
    assert_eq!(coarse(32, 10), Some(vec![6; 8]));
    assert_eq!(coarse(1, 40), Some(vec![6]));
    // Not smaller than the mesh itself: no presolve.
    assert_eq!(coarse(1, 6), None);
    assert_eq!(coarse(4, 1), None);
}

/// Without Clarabel's iterative refinement the subproblems are solved less
/// exactly per interior-point step, but the SQP still reaches the cycloid
/// to the same spectral accuracy on one and on four segments.
#[test]
fn without_kkt_refinement_the_optimum_is_the_cycloid() {
    let (ocp, guess) = (problem(), guess());
    let t_star = cycloid_time();
    let settings = Settings {
        kkt_refinement: false,
        ..Settings::default()
    };
    for mesh in [Mesh::uniform(1, 20), Mesh::uniform(4, 8)] {
        assert_reaches_cycloid(&solve(&ocp, &mesh, &guess, &settings).unwrap(), t_star);
    }
}

/// The exact-curvature subproblems (nonlinear dynamics: the Lagrangian
/// Hessian carries the multipliers' curvature of `t_f v cos θ`,
/// `t_f v sin θ`, `t_f g sin θ`)
/// reach the cycloid to the same accuracy, with at least one iteration on
/// the exact curvature, on one and on four segments.
#[test]
fn with_exact_curvature_the_optimum_is_the_cycloid() {
    let (ocp, guess) = (problem(), guess());
    let t_star = cycloid_time();
    let settings = Settings {
        hessian: zpm_solver::HessianModel::Exact,
        ..Settings::default()
    };
    for mesh in [Mesh::uniform(1, 20), Mesh::uniform(4, 8)] {
        let sol = solve(&ocp, &mesh, &guess, &settings).unwrap();
        assert_reaches_cycloid(&sol, t_star);
        assert!(
            sol.log.iter().any(|e| e.kind == StepKind::ExactCurvature),
            "{:?}",
            sol.log
        );
    }
}

/// A run told to stop at its screening checkpoint ends there whether the
/// decision comes at once or after the run went on past it (the caller
/// answering "not yet" a few times, then "stop" when waited for): the same
/// status, iterations, point, multipliers, objective, residuals, log and
/// subproblem iterations.
#[test]
fn a_run_that_went_on_past_its_checkpoint_returns_to_it_when_stopped() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use zpm_solver::Checkpoint;
    let (ocp, guess) = (problem(), guess());
    let mesh = Mesh::uniform(4, 8);
    let with = |decide: Arc<dyn Fn(f64, bool) -> Option<bool> + Send + Sync>| {
        let settings = Settings {
            checkpoint: Some(Checkpoint {
                tolerance: 1e-2,
                decide,
            }),
            ..Settings::default()
        };
        solve(&ocp, &mesh, &guess, &settings).unwrap()
    };
    let at_once = with(Arc::new(|_, _| Some(false)));
    let asked = Arc::new(AtomicUsize::new(0));
    let count = Arc::clone(&asked);
    let later = with(Arc::new(move |_, wait| {
        let k = count.fetch_add(1, Ordering::SeqCst);
        (wait || k >= 3).then_some(false)
    }));
    assert_eq!(at_once.status, Status::Screened);
    assert!(asked.load(Ordering::SeqCst) >= 2, "the run went on");
    assert_eq!(later.status, at_once.status);
    assert_eq!(later.iterations, at_once.iterations);
    assert_eq!(later.objective.to_bits(), at_once.objective.to_bits());
    assert_eq!(later.states, at_once.states);
    assert_eq!(later.controls, at_once.controls);
    assert_eq!(later.costates, at_once.costates);
    assert_eq!(later.residuals, at_once.residuals);
    assert_eq!(later.log.len(), at_once.log.len());
    assert_eq!(later.qp_iterations, at_once.qp_iterations);
}
