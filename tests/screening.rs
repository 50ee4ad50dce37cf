//! The multi-start's screening (docs/solver.md §11): a start far above
//! the others at the screening tolerance stops there, starts within the
//! margin are all converged, and the decisions do not depend on the
//! threads.

mod common;
use common::root;

use zpm::pipeline::screen::SCREEN_MARGIN;
use zpm::pipeline::{self, SolveStatus};
use zpm::problem::Problem;

/// `name`'s starts on its first mesh only (no refinement).
fn first_mesh(name: &str) -> Problem {
    let mut p = Problem::load(&root().join(format!("problems/{name}.json"))).unwrap();
    p.refine = false;
    p
}

/// roll 180° with gravity gradient: the eigen-axis start heads for the
/// upper basin (about 1.9·10³ against 1.0·10³) and is screened out before
/// converging it; the lower basin is found and kept.
#[test]
fn a_clearly_worse_basin_is_screened_out() {
    let r = pipeline::run_on(first_mesh("roll180_gg"), None, false, 2).unwrap();
    let chosen = r.starts.iter().find(|s| s.chosen).unwrap();
    assert!(chosen.status.sqp_converged(), "{chosen:?}");
    let eigen = &r.starts[0];
    assert_eq!(eigen.status, SolveStatus::ScreenedOut, "{eigen:?}");
    assert!(
        eigen.objective > (1.0 + SCREEN_MARGIN) * chosen.objective,
        "{eigen:?} against {chosen:?}"
    );
    assert!(r.peak_dense_nms() < 1100.0, "{}", r.peak_dense_nms());
}

/// roll 90°: every start reaches the same optimum, so none is screened
/// out and each is converged to full tolerance.
#[test]
fn starts_within_the_margin_are_all_converged() {
    let r = pipeline::run_on(first_mesh("roll90"), None, false, 2).unwrap();
    assert!(r.starts.len() > 1);
    for s in &r.starts {
        assert!(s.status.sqp_converged(), "{s:?}");
    }
}

/// The same starts on one thread and on two: the same statuses,
/// objectives and iterations (each decision waits for every report).
#[test]
fn screening_does_not_depend_on_the_threads() {
    let one = pipeline::run_on(first_mesh("roll180_gg"), None, false, 1).unwrap();
    let two = pipeline::run_on(first_mesh("roll180_gg"), None, false, 2).unwrap();
    let key = |r: &pipeline::Solve| -> Vec<(SolveStatus, u64, usize, bool)> {
        r.starts
            .iter()
            .map(|s| (s.status, s.objective.to_bits(), s.iterations, s.chosen))
            .collect()
    };
    assert_eq!(key(&one), key(&two));
}
