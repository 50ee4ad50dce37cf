//! Analytic existence bounds (Table 1) and Table 2.

mod common;
use common::{root, zpm};

use approx::assert_relative_eq;
use zpm::Problem;
use zpm::analysis::bounds::{self, Coverage, Term, Verdict};

fn load(stem: &str) -> Problem {
    Problem::load(&root().join(format!("problems/{stem}.json"))).unwrap()
}

const N: f64 = 0.0011;
const DT: f64 = 6000.0;
const K: f64 = 4.35;
const J: [f64; 3] = [3e6, 5e6, 8e6];

#[test]
fn no_torque_column_follows_eqs_17_to_19_and_35() {
    let pi = std::f64::consts::PI;
    let p_axis = |theta: f64, j: f64| theta * j / (DT * K);
    let m = (J[2] - J[1]).abs().min((J[1] - J[0]).abs());
    let cases = [
        ("yaw90", N * (J[1] - J[0]).abs() / K, p_axis(pi / 2.0, J[2])),
        (
            "roll90",
            N * (J[2] - J[1]).abs() / K,
            p_axis(pi / 2.0, J[0]),
        ),
        ("pitch90", 0.0, p_axis(pi / 2.0, J[1])),
        ("yaw180", N * m / K, p_axis(pi, J[2])),
        ("roll180", N * m / K, p_axis(pi, J[0])),
        ("pitch180", 0.0, p_axis(pi, J[1])),
    ];
    for (stem, boundary, process) in cases {
        let b = bounds::compute(&load(stem));
        assert_eq!(b.coverage, Coverage::Paper { case: stem.into() });
        assert_relative_eq!(
            b.no_torque.boundary_term_nms,
            boundary,
            max_relative = 1e-14
        );
        assert_relative_eq!(b.no_torque.process_term_nms, process, max_relative = 1e-14);
        assert_relative_eq!(
            b.no_torque.h0_min_nms,
            boundary.max(process),
            max_relative = 1e-14
        );
        let governs = if boundary >= process {
            Term::Boundary
        } else {
            Term::Process
        };
        assert_eq!(b.no_torque.governs, governs, "{stem}");
    }
}

#[test]
fn gravity_gradient_column_follows_eqs_27_to_32() {
    let dj = 3f64.sqrt() * (J[2] - J[1]) + 1.5 * (J[2] - J[0]);
    let big_b = N * N * DT * dj;
    let b = bounds::compute(&load("yaw90_gg"));
    assert_relative_eq!(b.delta_j_kg_m2.unwrap(), dj, max_relative = 1e-15);
    assert_relative_eq!(
        b.gravity_gradient_accumulation_nms,
        big_b,
        max_relative = 1e-14
    );
    assert_relative_eq!(
        b.gravity_gradient.boundary_term_nms,
        (N * (J[1] - J[0]) - big_b) / K,
        max_relative = 1e-14
    );
    // B ≈ 9.2e4 N·m·s dwarfs n|Jy − Jx| = 2200: the process term governs.
    assert_eq!(b.gravity_gradient.governs, Term::Process);
    assert!(b.gravity_gradient.boundary_term_nms < 0.0);
}

#[test]
fn general_inequalities_reduce_to_the_paper_where_both_apply() {
    // Eq. (16) in its general form (end-state conservation in inertial
    // space) equals n|J_ini − J_ter| for the principal 90° cases and the
    // process term about the actual axis equals eq. (35).
    for (stem, dj) in [
        ("yaw90", J[1] - J[0]),
        ("roll90", J[2] - J[1]),
        ("pitch90", 0.0),
    ] {
        let p = load(stem);
        let change = bounds::end_state_momentum_change(&p);
        assert!(
            (change - N * dj.abs()).abs() < 1e-9 * N * J[2],
            "{stem}: {change}"
        );
        let b = bounds::compute(&p);
        assert_relative_eq!(
            bounds::process_term(&p),
            b.no_torque.process_term_nms,
            max_relative = 1e-15
        );
    }
    // For 180° the ends are the same inertia about the orbit normal: (16)
    // gives nothing, and the paper's n·min{…} comes from the pass through 90°.
    assert!(bounds::end_state_momentum_change(&load("yaw180")) < 1e-9);
}

#[test]
fn maneuvers_outside_the_paper_are_labelled_general() {
    let p = load("euler_axis120_gg");
    match bounds::classify(&p) {
        Coverage::General { reason } => assert!(reason.contains("axis"), "{reason}"),
        c => panic!("{c:?}"),
    }
    let p = load("full_tensor_yaw90");
    match bounds::classify(&p) {
        Coverage::General { reason } => assert!(reason.contains("full tensor"), "{reason}"),
        c => panic!("{c:?}"),
    }
    let b = bounds::compute(&p);
    // Rigorous gravity-gradient bound: Δt · 3n²(λmax − λmin)/2.
    let eig = p.inertia_kg_m2.symmetric_eigen().eigenvalues;
    assert_relative_eq!(
        b.gravity_gradient_accumulation_nms,
        DT * 1.5 * N * N * (eig.max() - eig.min()),
        max_relative = 1e-14
    );
}

#[test]
fn verdict_for_given_hardware() {
    let b = bounds::compute(&load("yaw90"));
    // 400 N·m·s < 2200/4.35: below the conservation bound.
    assert_eq!(b.no_torque.verdict(400.0), Verdict::BelowBoundaryTerm);
    assert_eq!(b.no_torque.verdict(600.0), Verdict::MeetsCondition);
    let b = bounds::compute(&load("yaw180"));
    // Between the boundary (505.7) and the process (962.9) terms.
    assert_eq!(b.no_torque.verdict(700.0), Verdict::BelowProcessTerm);
}

#[test]
fn bounds_json_has_the_contract_keys() {
    let out = zpm(&["bounds", "problems/roll90_gg.json", "--json"]);
    assert_eq!(out.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for col in ["no_torque", "gravity_gradient"] {
        for key in ["h0_min_Nms", "boundary_term_Nms", "process_term_Nms"] {
            assert!(v[col][key].is_f64(), "{col}.{key} in {v}");
        }
    }
    assert_eq!(v["covered_by_paper"], true);
}

#[test]
fn bounds_text_gives_a_verdict_when_h0_is_set() {
    let dir = std::env::temp_dir().join(format!("zpm-h0-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root().join("problems/yaw90.json")).unwrap())
            .unwrap();
    spec["cmg"]["h0_Nms"] = serde_json::json!(400.0);
    let f = dir.join("yaw90_h0.json");
    std::fs::write(&f, spec.to_string()).unwrap();
    let out = zpm(&["bounds", f.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("below the boundary"), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn table2_flags_exactly_the_rows_that_differ() {
    let rows = zpm::analysis::table2::compute(&root().join("problems")).unwrap();
    assert_eq!(rows.len(), 12);
    for r in &rows {
        let differs =
            (r.h0_min_nms - r.paper_nms).abs() > zpm::analysis::table2::MATCH_TOLERANCE_NMS;
        assert_eq!(r.matches_paper, !differs, "{r:?}");
        // A flagged row carries the evidence of what the paper computed, or says none.
        if r.matches_paper {
            assert!(r.printed_value_reproduced_by.is_empty());
        }
    }
    // Yaw and pitch rows follow eq. (35) as printed.
    for r in rows.iter().filter(|r| !r.maneuver.starts_with("roll")) {
        assert!(r.matches_paper, "{r:?}");
    }
}

#[test]
fn table2_json_and_files() {
    let out_dir = std::env::temp_dir().join(format!("zpm-t2ok-{}", std::process::id()));
    let out = zpm(&["table2", "--json", "--out", out_dir.to_str().unwrap()]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = v.as_array().unwrap();
    assert_eq!(rows.len(), 12);
    for r in rows {
        assert!(r["maneuver"].is_string());
        assert!(["none", "gravity-gradient"].contains(&r["environment"].as_str().unwrap()));
        assert!(r["h0_min_Nms"].is_f64() && r["paper_Nms"].is_f64());
        assert!(r["matches_paper"].is_boolean());
    }
    let md = std::fs::read_to_string(out_dir.join("table2.md")).unwrap();
    assert!(md.contains("| yaw90 |"));
    let js: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("table2.json")).unwrap())
            .unwrap();
    assert_eq!(&js, &v);
    std::fs::remove_dir_all(&out_dir).unwrap();
}

#[test]
fn committed_table2_is_current() {
    let rows = zpm::analysis::table2::compute(&root().join("problems")).unwrap();
    let committed: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root().join("results/table2.json")).unwrap())
            .unwrap();
    assert_eq!(
        committed,
        serde_json::to_value(&rows).unwrap(),
        "results/table2.json is stale: run `zpm table2`"
    );
}

/// The state after flying `u(t)` (N·m) from `x0` for `t_end` s by RK4 in
/// `steps` steps, and the largest `|h|` (N·m·s) at the steps.
fn fly(
    model: &zpm::model::StationModel,
    x0: nalgebra::SVector<f64, 9>,
    u: impl Fn(f64) -> nalgebra::Vector3<f64>,
    t_end: f64,
    steps: usize,
) -> (nalgebra::SVector<f64, 9>, f64) {
    let f =
        |t: f64, x: &nalgebra::SVector<f64, 9>| zpm::model::state_derivative(model, t, x, &u(t));
    let dt = t_end / steps as f64;
    let mut x = x0;
    let mut peak = x.fixed_rows::<3>(6).norm();
    for k in 0..steps {
        let t = k as f64 * dt;
        let k1 = f(t, &x);
        let k2 = f(t + dt / 2.0, &(x + k1 * (dt / 2.0)));
        let k3 = f(t + dt / 2.0, &(x + k2 * (dt / 2.0)));
        let k4 = f(t + dt, &(x + k3 * dt));
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        peak = peak.max(x.fixed_rows::<3>(6).norm());
    }
    (x, peak)
}

/// A problem whose end states are the ends of a flight of `duration_s`: a
/// full tensor, a general initial attitude, rate and CMG momentum, the
/// given environment, and the flown final attitude and rate. Returns it
/// with the flown `h(Δt)` and peak `|h|` (N·m·s).
fn flown_problem(
    duration_s: f64,
    environment: serde_json::Value,
) -> (Problem, nalgebra::Vector3<f64>, f64) {
    let spec = |x0: &[f64], xf: Option<&[f64]>| {
        let mut m = serde_json::json!({
            "duration_s": duration_s,
            "initial_mrp": [x0[0], x0[1], x0[2]],
            "initial_rate_rad_s": [x0[3], x0[4], x0[5]],
            "initial_momentum_Nms": [x0[6], x0[7], x0[8]],
            "final_attitude": { "mrp": [0.1, 0.2, 0.3] },
        });
        if let Some(xf) = xf {
            // The principal set: the shadow −σ/|σ|² is the same attitude.
            let s2 = xf[0] * xf[0] + xf[1] * xf[1] + xf[2] * xf[2];
            let k = if s2 > 1.0 { -1.0 / s2 } else { 1.0 };
            m["final_attitude"] = serde_json::json!({ "mrp": [k * xf[0], k * xf[1], k * xf[2]] });
            m["final_rate_rad_s"] = serde_json::json!([xf[3], xf[4], xf[5]]);
        }
        serde_json::json!({
            "orbit": { "rate_rad_s": N },
            "station": { "inertia_kg_m2": [[4e6, 1e5, -2e5], [1e5, 5e6, 3e5], [-2e5, 3e5, 7e6]] },
            "maneuver": m,
            "environment": environment,
        })
        .to_string()
    };
    let x0 = [0.05, -0.1, 0.2, 2e-4, -1.5e-3, 1e-4, 300.0, -200.0, 500.0];
    let path = std::path::Path::new("flown.json");
    let p = Problem::from_json_str(path, &spec(&x0, None)).unwrap();
    let torque =
        |t: f64| nalgebra::Vector3::new(20.0 * (t / 400.0).sin(), -15.0, 10.0 * (t / 700.0).cos());
    let x0v = nalgebra::SVector::<f64, 9>::from_column_slice(&x0);
    let (xf, peak) = fly(&p.station_model(), x0v, torque, duration_s, 30_000);
    let p = Problem::from_json_str(path, &spec(&x0, Some(xf.as_slice()))).unwrap();
    (p, xf.fixed_rows::<3>(6).into_owned(), peak)
}

#[test]
fn without_torque_the_momentum_floor_is_the_final_momentum_conservation_fixes() {
    // Known answer for the paper's yaw 90°: n |Jy − Jx| = 2200 N·m·s.
    let f = bounds::momentum_floor(&load("yaw90"));
    assert_relative_eq!(f.floor_nms, N * 2e6, max_relative = 1e-12);
    assert_eq!(f.impulse_nms, 0.0);
    assert_eq!(f.binding, bounds::FloorTerm::Conservation);
    // Any flight without environment torque ends with the |h| the floor
    // computes from its end states alone (attitudes, rates, h(0)).
    let (p, h_end, peak) = flown_problem(3000.0, serde_json::json!({}));
    let f = bounds::momentum_floor(&p);
    assert_relative_eq!(f.conservation_nms, h_end.norm(), max_relative = 1e-9);
    assert!(
        f.floor_nms <= peak * (1.0 + 1e-12),
        "{f:?} above the flown peak {peak}"
    );
}

#[test]
fn with_environment_torques_the_momentum_floor_stays_below_the_flown_peak() {
    // Short enough that conservation less the impulse still sets the floor.
    let env = serde_json::json!({
        "gravity_gradient": true,
        "disturbance_torque_Nm": [0.5, -0.3, 0.2],
    });
    let (p, h_end, peak) = flown_problem(200.0, env);
    let f = bounds::momentum_floor(&p);
    let eig = p.inertia_kg_m2.symmetric_eigen().eigenvalues;
    let w = (0.5f64 * 0.5 + 0.3 * 0.3 + 0.2 * 0.2).sqrt();
    assert_relative_eq!(
        f.impulse_nms,
        200.0 * (1.5 * N * N * (eig.max() - eig.min()) + w),
        max_relative = 1e-12
    );
    assert_eq!(f.binding, bounds::FloorTerm::Conservation, "{f:?}");
    // The flown end momentum is within the impulse of the conservation term.
    assert!(
        (f.conservation_nms - h_end.norm()).abs() <= f.impulse_nms,
        "{f:?} vs {h_end}"
    );
    assert!(f.floor_nms <= peak, "{f:?} above the flown peak {peak}");
    // Over a long turn the impulse swamps conservation: |h(0)| sets it.
    let (p, _, _) = flown_problem(3000.0, serde_json::json!({ "gravity_gradient": true }));
    let f = bounds::momentum_floor(&p);
    assert_eq!(f.binding, bounds::FloorTerm::InitialMomentum, "{f:?}");
    assert_relative_eq!(
        f.floor_nms,
        (300f64.powi(2) + 200f64.powi(2) + 500f64.powi(2)).sqrt()
    );
}

#[test]
fn a_fixed_final_momentum_that_conservation_contradicts_has_no_path() {
    // Without environment torque the end states fix h(Δt) as a vector: the
    // check's conserved momentum is the flight's own final momentum.
    let (mut p, h_end, _) = flown_problem(3000.0, serde_json::json!({}));
    assert!(bounds::end_momentum_check(&p).is_none(), "h(Δt) is free");
    p.maneuver.h_final_nms = Some(h_end);
    let c = bounds::end_momentum_check(&p).unwrap();
    let conserved = nalgebra::Vector3::from(c.conserved_nms);
    assert!(
        (conserved - h_end).norm() <= 1e-9 * h_end.norm(),
        "{conserved} against {h_end}"
    );
    assert_eq!(c.impulse_nms, 0.0);
    assert!(!c.contradicts(), "{c:?}");
    // Half a N·m·s off along one axis, far above the margin (1e-6 of the
    // station's momentum): no path.
    p.maneuver.h_final_nms = Some(h_end + nalgebra::Vector3::new(0.0, 0.5, 0.0));
    let c = bounds::end_momentum_check(&p).unwrap();
    assert!(
        c.station_momentum_nms * bounds::CONSERVATION_MARGIN < 0.05,
        "{c:?}"
    );
    assert_relative_eq!(c.gap_nms, 0.5, max_relative = 1e-6);
    assert!(c.contradicts(), "{c:?}");
    // Under torques whose impulse can cover the gap, the check proves
    // nothing; the flight's own end, 200 s under the gravity gradient and
    // a disturbance, stays within the impulse.
    let env = serde_json::json!({
        "gravity_gradient": true,
        "disturbance_torque_Nm": [0.5, -0.3, 0.2],
    });
    let (mut p, h_end, _) = flown_problem(200.0, env);
    p.maneuver.h_final_nms = Some(h_end);
    let c = bounds::end_momentum_check(&p).unwrap();
    assert!(c.gap_nms <= c.impulse_nms, "{c:?}");
    assert!(!c.contradicts(), "{c:?}");
    p.maneuver.h_final_nms = Some(h_end + nalgebra::Vector3::new(2.0 * c.impulse_nms, 0.0, 0.0));
    assert!(bounds::end_momentum_check(&p).unwrap().contradicts());
}

#[test]
fn the_optimised_peak_is_bounded_below_by_the_momentum_floor() {
    // yaw 90° without torque: the floor is n |Jy − Jx| = 2200 N·m·s, so
    // the peak parameter starts at 0.999 × 2200 N·m·s.
    let p = load("yaw90");
    let z = zpm::ocp::build(&p, None);
    let lower_nms = z.ocp.param_bounds.lower[0] * z.units.momentum_nms();
    assert_relative_eq!(
        lower_nms,
        (1.0 - zpm::ocp::PEAK_FLOOR_MARGIN) * N * 2e6,
        max_relative = 1e-12
    );
    // Without a peak objective the parameter stays fixed at 0.
    let text = std::fs::read_to_string(root().join("problems/yaw90.json")).unwrap();
    let mut spec: serde_json::Value = serde_json::from_str(&text).unwrap();
    spec["objective"] = serde_json::json!({ "kind": "torque-energy" });
    let q = Problem::from_json_str(std::path::Path::new("energy.json"), &spec.to_string()).unwrap();
    let z = zpm::ocp::build(&q, None);
    assert_eq!(z.ocp.param_bounds.lower, vec![0.0]);
    assert_eq!(z.ocp.param_bounds.upper, vec![0.0]);
}
