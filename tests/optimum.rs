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
    let (default, tighter) =
        common::default_and_tighter(p, |p| pipeline::run(p, None, false).unwrap())
            .unwrap_or_else(|status| panic!("{name}: {status:?}"));
    common::assert_mesh_converged(name, &default, &tighter);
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

/// A 42° gravity-gradient roll of a prolate station over 9876 s
/// (`bench/peer/probes/roll42_prolate_gg.json`, a random family case) on a
/// fixed 80-node mesh from the smooth start alone: the SQP stops without
/// converging and the interior-point finish converges it. With the
/// factorisation's dual regularisation at 1e-9 the rounding of the
/// eliminated equality rows hid the inertia of every minimum, the
/// finish's steps stayed shifted by about 1e-3 and the solve ended
/// `stalled` (docs/solver.md §6a).
#[test]
fn the_finish_converges_a_long_gravity_gradient_roll() {
    let mut p = Problem::load(&root().join("bench/peer/probes/roll42_prolate_gg.json")).unwrap();
    p.nodes_per_segment = vec![10; 8];
    p.refine = false;
    p.starts = 1;
    p.solver.steer = false;
    let r = pipeline::run(p, None, false).unwrap();
    let s = &r.plan.solution;
    assert_eq!(s.status, zpm_solver::Status::Converged, "{:?}", s.residuals);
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
        let early = r
            .starts
            .iter()
            .find(|s| s.start.guess == GuessKind::EarlyEigenAxis)
            .unwrap();
        assert!(early.status.sqp_converged(), "{name}: {early:?}");
        assert!(chosen.status.sqp_converged(), "{name}: {chosen:?}");
        // The early turn's basin, or one no higher (a via start may reach
        // a neighbouring optimum of the same basin).
        assert!(
            chosen.objective <= early.objective * (1.0 + 1e-6),
            "{name}: {chosen:?} above the early turn {early:?}"
        );
        let eigen = &r.starts[0];
        assert!(
            eigen.objective > 1.10 * early.objective,
            "{name}: the basins moved: {eigen:?} against {early:?}"
        );
    }
}

/// A 180° turn about the skew axis (−1, 0.3, −0.2) with gravity gradient
/// (`bench/peer/probes/skew180_gg.json`): every eigen-axis and linear-MRP
/// start ends above 2.0·10³ on the first mesh, and IPOPT, polished from
/// a point it wandered to from our former answer (2.07·10³), found a
/// propagation-verified optimum of 753.64 on that answer's final mesh
/// (bench/peer). The start through the yaw half turn must reach a basin
/// at least as low, verified.
#[test]
fn a_skew_half_turn_finds_the_basin_through_a_half_turn() {
    let p = Problem::load(&root().join("bench/peer/probes/skew180_gg.json")).unwrap();
    let r = pipeline::run(p, None, false).unwrap();
    assert_eq!(r.status, SolveStatus::Converged);
    let objective = r.plan.solution.objective;
    assert!(objective <= 753.64 * 1.005, "{objective}");
    let chosen = r.starts.iter().find(|s| s.chosen).unwrap();
    assert!(
        matches!(
            chosen.start.guess,
            GuessKind::ViaRoll | GuessKind::ViaPitch | GuessKind::ViaYaw
        ),
        "{chosen:?}"
    );
    let eigen = r
        .starts
        .iter()
        .filter(|s| {
            !matches!(
                s.start.guess,
                GuessKind::ViaRoll | GuessKind::ViaPitch | GuessKind::ViaYaw
            )
        })
        .map(|s| s.objective)
        .fold(f64::INFINITY, f64::min);
    assert!(eigen > 2.0 * objective, "{eigen} against {objective}");
}

/// The paper's gravity-gradient 90° yaw (Fig. 5): on the first mesh
/// every start ends in the basin of peak 1.12·10³ N·m·s, yet a path
/// through the yaw half turn of peak 7.3·10² exists (IPOPT, started from
/// it, keeps it: bench/peer). The steering must find it: its first round
/// adopted, the answer verified, its peak at least the steering fraction
/// below every start's, the release as low as the start steered to it.
#[test]
fn the_steering_leaves_the_fig5_basin() {
    let p = Problem::load(&root().join("problems/yaw90_gg.json")).unwrap();
    let r = pipeline::run(p, None, false).unwrap();
    assert_eq!(r.status, SolveStatus::Converged);
    let round = r.steering.first().expect("a steering round");
    assert!(round.adopted, "{round:?}");
    let lowest_start = r
        .starts
        .iter()
        .map(|s| s.peak_nodes_nms)
        .fold(f64::INFINITY, f64::min);
    let peak = r.peak_dense_nms();
    assert!(
        peak <= pipeline::steer::STEER_FRACTION * lowest_start,
        "{peak} against {lowest_start}"
    );
    let steered = round.starts.iter().find(|s| s.chosen).unwrap();
    let released = round.released().unwrap();
    assert!(released.objective <= steered.objective * (1.0 + 1e-6));
    assert!(released.objective < released.best_objective);
    // The refinement continued from the steered start.
    let chosen = r.starts.iter().find(|s| s.chosen).unwrap();
    assert_eq!(chosen.start, steered.start);
    // The next round, within a lower limit, solves only the steered
    // starts whose subproblems were not infeasible in this one.
    let next = r.steering.get(1).expect("a second round");
    assert!(next.limit_nms < round.limit_nms);
    let kept: Vec<_> = round
        .starts
        .iter()
        .filter(|s| s.status != SolveStatus::SubproblemInfeasible)
        .map(|s| s.start)
        .collect();
    let solved: Vec<_> = next.starts.iter().map(|s| s.start).collect();
    assert!(kept.len() < round.starts.len(), "{round:?}");
    assert_eq!(solved, kept);
}

/// The refinement runs beside each steering round on two threads (of the
/// path that is best when the round starts, stopped when the round adopts
/// another) and after the steering on one: on the Fig. 5 yaw, whose first
/// round adopts and whose second does not, both give the same answer, bit
/// for bit, on the same meshes.
#[test]
fn the_refinement_beside_the_steering_is_the_refinement_after_it() {
    let p = Problem::load(&root().join("problems/yaw90_gg.json")).unwrap();
    let one = pipeline::run_on(p.clone(), None, false, 1).unwrap();
    let two = pipeline::run_on(p, None, false, 2).unwrap();
    let adopted =
        |r: &pipeline::Solve| -> Vec<bool> { r.steering.iter().map(|s| s.adopted).collect() };
    assert_eq!(adopted(&one), vec![true, false]);
    assert_eq!(adopted(&two), adopted(&one));
    let key = |r: &pipeline::Solve| {
        let meshes: Vec<(Vec<usize>, usize, u64)> = r
            .mesh_history
            .iter()
            .map(|m| {
                (
                    m.nodes_per_segment.clone(),
                    m.iterations,
                    m.peak_dense_nms.to_bits(),
                )
            })
            .collect();
        (
            r.status,
            r.plan.objective_si().to_bits(),
            r.peak_dense_nms().to_bits(),
            meshes,
        )
    };
    assert_eq!(key(&one), key(&two));
}

/// A 90° turn about the Euler axis [1, 1, 1] with the gravity gradient
/// (`bench/peer/probes/axis111_90_gg.json`, not a shipped file): no
/// steered start converges within the limit, and the one that stalls
/// there, released, reaches a basin at least 25 % lower than the
/// multi-start's best.
#[test]
fn the_steering_releases_a_stalled_start() {
    let p = Problem::load(&root().join("bench/peer/probes/axis111_90_gg.json")).unwrap();
    let r = pipeline::run(p, None, false).unwrap();
    assert_eq!(r.status, SolveStatus::Converged);
    let round = r.steering.first().expect("a steering round");
    assert!(round.adopted, "{round:?}");
    let released = round.released().unwrap();
    assert!(
        matches!(
            released.steered_status,
            SolveStatus::Stalled | SolveStatus::IterationLimit
        ),
        "{released:?}"
    );
    assert!(
        r.plan.objective_si() <= 0.75 * released.best_objective,
        "{} against {}",
        r.plan.objective_si(),
        released.best_objective
    );
}

/// A gravity-gradient 90° yaw from non-zero initial rates
/// (`bench/peer/probes/yaw90_rates.json`, not a shipped file): the
/// multi-start alone ends in a basin the steering leaves for one at least
/// 5 % lower, verified.
#[test]
fn the_steering_finds_a_lower_basin_from_initial_rates() {
    let p = Problem::load(&root().join("bench/peer/probes/yaw90_rates.json")).unwrap();
    let mut plain = p.clone();
    plain.solver.steer = false;
    let steered = pipeline::run(p, None, false).unwrap();
    let plain = pipeline::run(plain, None, false).unwrap();
    assert_eq!(steered.status, SolveStatus::Converged);
    assert!(plain.steering.is_empty());
    assert!(steered.steering.iter().any(|r| r.adopted));
    let (a, b) = (steered.plan.objective_si(), plain.plan.objective_si());
    assert!(a <= 0.95 * b, "{a} against {b}");
}

/// The via guesses start at `σ₀`, are at the half turn at half time, end
/// on the sense's target, and from the LVLH frame run continuously in MRPs
/// inside `|σ| ≤ 1`; a half turn that is the target is not a via start.
#[test]
fn the_via_guesses_pass_through_their_half_turn() {
    for file in [
        "bench/peer/probes/skew180_gg.json",
        "problems/roll90_gg.json",
        "problems/iss/iss_180.json",
    ] {
        via_guesses_pass_through_their_half_turn(&root().join(file));
    }
    let yaw = Problem::load(&root().join("problems/yaw180_gg.json")).unwrap();
    let kinds: Vec<GuessKind> = ocp::starts(&yaw).iter().map(|s| s.guess).collect();
    assert!(kinds.contains(&GuessKind::ViaRoll) && !kinds.contains(&GuessKind::ViaYaw));
    let plain = Problem::load(&root().join("problems/yaw180.json")).unwrap();
    assert!(ocp::starts(&plain).iter().all(|s| !matches!(
        s.guess,
        GuessKind::ViaRoll | GuessKind::ViaPitch | GuessKind::ViaYaw
    )));
}

/// [`the_via_guesses_pass_through_their_half_turn`] on one file; from an
/// initial attitude other than the LVLH frame only the ends and the half
/// turn are checked.
fn via_guesses_pass_through_their_half_turn(file: &std::path::Path) {
    let p = Problem::load(file).unwrap();
    assert!(p.gravity_gradient, "{file:?}");
    let units = Units::of(&p);
    let t_end = p.maneuver.duration_s / units.time_s();
    let sigma = |x: &[f64]| nalgebra::Vector3::new(x[0], x[1], x[2]);
    let senses: &[Sense] = if (p.maneuver.sigma_f.norm() - 1.0).abs() < 1e-9 {
        &[Sense::Direct, Sense::Reverse]
    } else {
        &[Sense::Direct]
    };
    for (k, kind) in [GuessKind::ViaRoll, GuessKind::ViaPitch, GuessKind::ViaYaw]
        .into_iter()
        .enumerate()
    {
        for &sense in senses {
            let g = ocp::guess(&p, &units, kind, sense);
            let at = |s: f64| sigma(&(g.state)(s * t_end));
            assert!((at(0.0) - p.maneuver.sigma0).norm() < 1e-12, "{file:?}");
            let target = ocp::target_mrp(&p, sense);
            assert!(
                (at(1.0) - target).norm() < 1e-9,
                "{file:?} {kind:?} {sense:?}"
            );
            let mut axis = nalgebra::Vector3::zeros();
            axis[k] = 1.0;
            let via = zpm::model::dcm_from_axis_angle(&axis, std::f64::consts::PI)
                * zpm::model::dcm(&p.maneuver.sigma0);
            assert!((zpm::model::dcm(&at(0.5)) - via).norm() < 1e-9, "{kind:?}");
            if p.maneuver.sigma0.norm() > 0.0 {
                // From another attitude than the LVLH frame a half turn
                // may cross |σ| = 1 and jump to the shadow set there.
                continue;
            }
            let mut last = at(0.0);
            for i in 1..=1000 {
                let next = at(f64::from(i) / 1000.0);
                assert!(next.norm() <= 1.0 + 1e-9, "{file:?} {kind:?} {sense:?} {i}");
                assert!(
                    (next - last).norm() < 0.02,
                    "{file:?} {kind:?} {sense:?} jumps at {i}"
                );
                last = next;
            }
        }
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
