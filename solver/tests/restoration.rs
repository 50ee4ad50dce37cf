//! Restoration from a guess whose linearisations are inconsistent: a
//! pendulum `θ̈ = u − sin θ` swung from rest at the bottom to rest at
//! `θ_f` with `|u| ≤ u_max`, from a guess with the wrong sense of swing.
//! With the elastic-first rule (`Settings::elastic_first`) the run must
//! take the same iterates here as when each normal subproblem is proved
//! infeasible first, in fewer interior-point iterations.

use zpm_solver::{
    AutoDiff, Bounds, Dims, Guess, Mesh, Ocp, OcpFunctions, Scalar, Settings, Solution, Status,
    StepKind, solve,
};

struct Pendulum;

impl OcpFunctions for Pendulum {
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
        out[1] = u[0] - x[0].sin();
        out[2] = u[0] * u[0] * 0.5;
    }
}

fn run(theta_f: f64, u_max: f64, elastic_first: bool) -> Solution {
    let mut ocp = Ocp::new(AutoDiff::<_, 3, 4>::new(Pendulum), 0.0, 4.0);
    ocp.initial_state = vec![Some(0.0), Some(0.0)];
    ocp.final_state = vec![Some(theta_f), Some(0.0)];
    ocp.control_bounds = Bounds {
        lower: vec![-u_max],
        upper: vec![u_max],
    };
    let guess = Guess {
        state: Box::new(move |t| vec![-theta_f * (t / 4.0), 0.0]),
        control: Box::new(|_| vec![0.0]),
        params: vec![],
    };
    let settings = Settings {
        elastic_first,
        ..Settings::default()
    };
    solve(&ocp, &Mesh::uniform(8, 5), &guess, &settings).unwrap()
}

fn restoration_steps(sol: &Solution) -> usize {
    sol.log
        .iter()
        .filter(|e| e.kind == StepKind::Restoration)
        .count()
}

/// The same iterates, step kinds and outcome with and without the rule.
fn assert_same_run(a: &Solution, b: &Solution) {
    assert_eq!(a.status, b.status);
    assert_eq!(a.iterations, b.iterations);
    let kinds = |s: &Solution| s.log.iter().map(|e| e.kind).collect::<Vec<_>>();
    assert_eq!(kinds(a), kinds(b));
    assert!(
        (a.objective - b.objective).abs() <= 1e-12 * a.objective.abs().max(1.0),
        "{} against {}",
        a.objective,
        b.objective
    );
}

#[test]
fn a_long_restoration_is_the_same_in_fewer_interior_point_iterations() {
    // u_max = 0.5 cannot pump the energy 1 − cos 3 ≈ 1.99 into the
    // pendulum within 4 s: restoration to a local minimiser of the
    // infeasibility.
    let proved = run(3.0, 0.5, false);
    let first = run(3.0, 0.5, true);
    assert_eq!(proved.status, Status::SubproblemInfeasible);
    assert!(restoration_steps(&proved) >= 5, "{:?}", proved.log);
    assert_same_run(&proved, &first);
    assert!(
        first.qp_iterations < proved.qp_iterations,
        "{} against {}",
        first.qp_iterations,
        proved.qp_iterations
    );
}

#[test]
fn a_run_that_restores_then_converges_reaches_the_same_optimum() {
    let proved = run(3.0, 1.2, false);
    let first = run(3.0, 1.2, true);
    assert_eq!(proved.status, Status::Converged);
    // Two restoration steps in a row: the second is where the rule acts.
    assert!(
        proved
            .log
            .windows(2)
            .any(|w| w.iter().all(|e| e.kind == StepKind::Restoration)),
        "{:?}",
        proved.log
    );
    assert_same_run(&proved, &first);
}
