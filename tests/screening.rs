//! The multi-start's screening (docs/solver.md §11): a start far above
//! the others at the screening tolerance stops there, starts within the
//! margin are all converged, the decisions do not depend on the
//! threads, and a screened-out start never becomes the solve.

mod common;
use common::root;

use zpm::ocp::{self, GuessKind, Sense, Units};
use zpm::pipeline::screen::SCREEN_MARGIN;
use zpm::pipeline::{self, SolveStatus, starts};
use zpm::problem::Problem;
use zpm_solver::Mesh;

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

/// pitch 90°: every start reaches the same optimum, so none is screened
/// out and each is converged to full tolerance.
#[test]
fn starts_within_the_margin_are_all_converged() {
    let r = pipeline::run_on(first_mesh("pitch90"), None, false, 2).unwrap();
    assert!(r.starts.len() > 1);
    for s in &r.starts {
        assert!(s.status.sqp_converged(), "{s:?}");
    }
}

/// roll 90°: the first start converges with its peak at the momentum
/// floor, so the others are skipped; the answer is the one every start
/// reaches when all are solved (`solver.starts` = 1 .. 4 give the same
/// objective), and the same on one thread as on two.
#[test]
fn a_start_at_the_momentum_floor_settles_the_others() {
    let two = pipeline::run_on(first_mesh("roll90"), None, false, 2).unwrap();
    let floor = two.momentum_floor_nms();
    assert!(floor > 0.0);
    let first = &two.starts[0];
    assert!(first.chosen && first.status.sqp_converged(), "{first:?}");
    assert!(
        (first.peak_nodes_nms / floor - 1.0).abs() <= 1e-3,
        "{first:?}"
    );
    assert!(two.starts.len() > 1);
    for s in &two.starts[1..] {
        assert_eq!(s.status, SolveStatus::Skipped, "{s:?}");
        assert!(s.objective.is_nan() && s.iterations == 0, "{s:?}");
    }
    let one = pipeline::run_on(first_mesh("roll90"), None, false, 1).unwrap();
    assert_eq!(
        one.plan.objective_si().to_bits(),
        two.plan.objective_si().to_bits()
    );
    // Each other start solved on its own reaches the same objective.
    let alone = first_mesh("roll90");
    for (k, s) in two.starts.iter().enumerate().skip(1) {
        let settings = ocp::settings(&alone, false);
        let g = ocp::guess(&alone, &Units::of(&alone), s.start.guess, s.start.sense);
        let r = pipeline::run_from(&alone, None, s.start.sense, g, &settings).unwrap();
        assert!(r.status.sqp_converged(), "start {k}: {:?}", r.status);
        let f = r.plan.objective_si();
        assert!(
            (f / first.objective - 1.0).abs() < 1e-6,
            "start {k} ({:?}): {f} against {}",
            s.start,
            first.objective
        );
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

/// With no converged and no flyable start the solve takes the first start
/// not screened out (the one whose outcome stopped the others), so
/// `screened-out` is never a whole solve's status; a converged start wins
/// over any.
#[test]
fn a_screened_out_start_is_never_the_solve() {
    let p = first_mesh("yaw90");
    let settings = ocp::settings(&p, false);
    let g = ocp::guess(&p, &Units::of(&p), GuessKind::LinearMrp, Sense::Direct);
    let mesh = Mesh::equal_segments(vec![5; 4]);
    let s = pipeline::run_from(&p, Some(mesh), Sense::Direct, g, &settings).unwrap();
    let with = |status| pipeline::Solve {
        status,
        ..s.clone()
    };
    let interrupted = [
        with(SolveStatus::ScreenedOut),
        with(SolveStatus::Interrupted),
        with(SolveStatus::ScreenedOut),
    ];
    assert_eq!(starts::best(&interrupted), 1);
    let converged = [
        with(SolveStatus::ScreenedOut),
        with(SolveStatus::Stalled),
        with(SolveStatus::Converged),
    ];
    assert_eq!(starts::best(&converged), 2);
}

/// With no converged start, the lowest objective among the flyable ones
/// (verified by propagation, the peak held) is refined, whatever its
/// place; a lower objective whose path does not fly loses to it; with no
/// flyable start, the first not screened out (docs/solver.md §11).
#[test]
fn with_no_converged_start_the_lowest_flyable_one_is_refined() {
    let p = first_mesh("yaw90");
    let settings = ocp::settings(&p, false);
    let g = ocp::guess(&p, &Units::of(&p), GuessKind::LinearMrp, Sense::Direct);
    let s = pipeline::run_from(&p, None, Sense::Direct, g, &settings).unwrap();
    assert!(s.verification.passed && pipeline::refine::peak_held(&s));
    // A stalled start with its objective scaled by `f`, flyable or not.
    let stalled = |f: f64, flies: bool| {
        let mut r = pipeline::Solve {
            status: SolveStatus::Stalled,
            ..s.clone()
        };
        r.plan.solution.objective *= f;
        r.verification.passed = flies;
        r
    };
    let mixed = [
        stalled(1.0, true),
        stalled(0.90, false),
        stalled(0.95, true),
        stalled(0.95, true),
    ];
    assert_eq!(starts::best(&mixed), 2);
    let none_flies = [stalled(1.0, false), stalled(0.9, false)];
    assert_eq!(starts::best(&none_flies), 0);
}
