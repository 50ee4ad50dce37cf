//! The default solve is the optimum of the continuous problem, not a mesh
//! artifact: refining further (twice the node budget, half the error
//! tolerance) moves the verified peak by at most 0.2 %, the peak holds
//! between the nodes, and multi-start finds the lower basin where there is
//! one. The full set of problem files is the `--ignored` study.

mod common;
use common::root;

use zpm::ocp::{self, GuessKind, Sense, Units};
use zpm::pipeline::{self, SolveStatus};
use zpm::problem::Problem;

/// The default solve and the tighter one of `name`: their verified peaks
/// (dense, N·m·s) agree to 0.2 %, and each one's dense and propagated peaks
/// are within 0.1 % of its optimised `p`.
fn mesh_converged(name: &str) {
    let p = Problem::load(&root().join(format!("problems/{name}.json"))).unwrap();
    let default = pipeline::run(p.clone(), None, false).unwrap();
    assert_eq!(default.status, SolveStatus::Converged, "{name}");
    let mut tight = p.clone();
    tight.max_nodes *= 2;
    tight.error_tolerance *= 0.5;
    let tighter = pipeline::run(tight, None, false).unwrap();
    assert!(
        matches!(
            tighter.status,
            SolveStatus::Converged | SolveStatus::MeshBudget
        ),
        "{name}: {:?}",
        tighter.status
    );
    let (a, b) = (default.peak_dense_nms(), tighter.peak_dense_nms());
    assert!((a - b).abs() <= 2e-3 * b, "{name}: peak {a} against {b}");
    for r in [&default, &tighter] {
        assert!(pipeline::refine::peak_held(r), "{name}: the peak bulges");
    }
}

#[test]
fn yaw90_is_mesh_converged() {
    mesh_converged("yaw90");
}

#[test]
fn yaw90_gg_is_mesh_converged() {
    mesh_converged("yaw90_gg");
}

#[test]
fn yaw180_gg_is_mesh_converged() {
    mesh_converged("yaw180_gg");
}

/// roll 180° with gravity gradient has (at least) two basins: the eigen-axis
/// start ends near 1.9·10³ N·m·s, a start from linear MRPs below 10³. The
/// default starts must find the lower one.
#[test]
fn roll180_gg_reaches_the_lower_basin() {
    let p = Problem::load(&root().join("problems/roll180_gg.json")).unwrap();
    let r = pipeline::run(p, None, false).unwrap();
    assert_eq!(r.status, SolveStatus::Converged);
    assert!(r.peak_dense_nms() < 1000.0, "{}", r.peak_dense_nms());
    let eigen = &r.starts[0];
    assert!(
        eigen.peak_nodes_nms > 1500.0,
        "the upper basin moved: {eigen:?}"
    );
}

/// The early turn is at the target attitude from half the time on, the
/// late turn at the initial attitude until then, and both end at the
/// target; each holds the LVLH frame (rate about the orbit normal only,
/// the orbit rate) where it does not turn.
#[test]
fn the_early_and_late_turns_hold_where_they_do_not_turn() {
    let p = Problem::load(&root().join("problems/roll90_gg.json")).unwrap();
    let units = Units::of(&p);
    let t_end = p.maneuver.duration_s / units.time_s();
    let sigma = |x: &[f64]| nalgebra::Vector3::new(x[0], x[1], x[2]);
    let held = |x: &[f64], at: nalgebra::Vector3<f64>| {
        let w = zpm::model::orbit_frame_rate(&at, 1.0);
        (sigma(x) - at).norm() < 1e-12 && (0..3).all(|k| (x[3 + k] - w[k]).abs() < 1e-12)
    };
    let (s0, sf) = (p.maneuver.sigma0, p.maneuver.sigma_f);
    let early = ocp::guess(&p, &units, GuessKind::EarlyEigenAxis, Sense::Direct);
    let late = ocp::guess(&p, &units, GuessKind::LateEigenAxis, Sense::Direct);
    for s in [0.5, 0.75, 1.0] {
        assert!(held(&(early.state)(s * t_end), sf), "early at {s}");
    }
    for s in [0.0, 0.25, 0.5] {
        assert!(held(&(late.state)(s * t_end), s0), "late at {s}");
    }
    assert!(held(&(late.state)(t_end), sf));
    // Turning in between: each is half-way at the midpoint of its window
    // (a quarter of the time, three quarters), off both ends.
    for (g, s) in [(&early, 0.25), (&late, 0.75)] {
        let mid = sigma(&(g.state)(s * t_end));
        assert!(
            (mid - s0).norm() > 0.1 && (mid - sf).norm() > 0.1,
            "{mid} at {s}"
        );
    }
}

/// pitch 90° and roll 90° with gravity gradient: the smooth eigen-axis
/// start ends in a basin whose objective is more than 10 % above the one
/// the early-turn start reaches (pitch90_gg 2.54·10³ against 1.72·10³,
/// roll90_gg 1.60·10³ against 1.37·10³ on the first mesh; IPOPT from
/// either start reaches no lower, bench/peer). The default starts must
/// keep the lower one.
#[test]
fn the_early_turn_basin_is_found_with_gravity_gradient() {
    for name in ["pitch90_gg", "roll90_gg"] {
        let mut p = Problem::load(&root().join(format!("problems/{name}.json"))).unwrap();
        p.refine = false;
        let r = pipeline::run(p, None, false).unwrap();
        let chosen = r.starts.iter().find(|s| s.chosen).unwrap();
        assert_eq!(chosen.start.guess, GuessKind::EarlyEigenAxis, "{name}");
        assert!(chosen.status.sqp_converged(), "{name}: {chosen:?}");
        let eigen = &r.starts[0];
        assert!(
            eigen.objective > 1.10 * chosen.objective,
            "{name}: the basins moved: {eigen:?} against {chosen:?}"
        );
    }
}

/// Every problem file (the study of the table): mesh-converged to
/// 0.2 % and the peak held between the nodes.
#[test]
#[ignore = "solves every problem file twice (about two minutes)"]
fn every_problem_file_is_mesh_converged() {
    let mut names: Vec<String> = std::fs::read_dir(root().join("problems"))
        .unwrap()
        .filter_map(|e| {
            let p = e.ok()?.path();
            let stem = p.file_stem()?.to_string_lossy().into_owned();
            (p.extension()? == "json").then_some(stem)
        })
        .collect();
    names.sort();
    for name in names {
        mesh_converged(&name);
    }
}
