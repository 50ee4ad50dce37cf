//! Verification of long gravity-gradient maneuvers, whose open-loop flight
//! is unstable: a path that flies, the open-loop amplification of one that
//! misses, the problem-file warning for an objective no mesh resolves, and
//! the torque term that regularises `momentum-energy`.

mod common;
use common::zpm;

use std::path::{Path, PathBuf};

use zpm::problem::Problem;

/// The folder of one test's files.
fn folder(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("zpm-verification-{name}-{}", std::process::id()))
}

/// A fresh [`folder`] for one test's files.
fn tmp(name: &str) -> PathBuf {
    let d = folder(name);
    let _ = std::fs::remove_dir_all(&d);
    let _ = std::fs::create_dir_all(&d);
    d
}

/// A gravity-gradient turn of the paper's station, as a problem file.
fn gg_turn(axis: &str, angle_deg: f64, duration_s: f64, extra: &str) -> String {
    format!(
        r#"{{"orbit": {{"rate_rad_s": 0.0011}},
            "station": {{"inertia_kg_m2": [3e6, 5e6, 8e6]}},
            "maneuver": {{"axis": "{axis}", "angle_deg": {angle_deg}, "duration_s": {duration_s}}},
            "environment": {{"gravity_gradient": true}}{extra}}}"#
    )
}

/// Solve `text` with `zpm solve --json`: the exit code and the summary.
fn solve(name: &str, text: &str) -> (Option<i32>, serde_json::Value) {
    let dir = tmp(name);
    let file = dir.join(format!("{name}.json"));
    std::fs::write(&file, text).expect("the problem file is written");
    let out = zpm(&[
        "solve",
        file.to_str().expect("a UTF-8 path"),
        "--out",
        dir.join("out").to_str().expect("a UTF-8 path"),
        "--json",
    ]);
    let summary = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "no JSON summary ({e}): {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (out.status.code(), summary)
}

/// A 120° yaw over 2.3 orbits, whose open-loop flight is unstable: its
/// mesh-converged path at the default error tolerance flies to the target
/// (final MRP error 5.2e-4). Propagated with a first stage reused across
/// the control's jumps at the segment boundaries and at rtol 1e-10, the
/// same path missed by 1.8e-3 and the refinement tightened the tolerance
/// over 16 meshes to no end.
#[test]
fn a_long_gravity_gradient_turn_verifies_without_tightening() {
    let (code, s) = solve("yaw120-13k", &gg_turn("yaw", 120.0, 13000.0, ""));
    assert_eq!(code, Some(0), "{s:#}");
    assert_eq!(s["status"], "converged");
    let v = &s["verification"];
    assert_eq!(v["passed"], true);
    let miss = v["final_attitude_error"].as_f64().expect("a number");
    assert!(miss < 1e-3, "final MRP error {miss}");
    assert!(
        v.get("open_loop_amplification").is_none(),
        "only a path that misses carries its amplification: {v}"
    );
    let last = s["solver"]["mesh_history"]
        .as_array()
        .and_then(|h| h.last())
        .expect("a mesh history");
    assert_eq!(
        last["tolerance"], 1e-6,
        "no tightening of the error tolerance was needed"
    );
}

/// A 120° yaw over three orbits on its first mesh: the path misses the
/// target, exits 1, and says by how much open-loop flight amplifies an
/// error (`exp(√3 n Δt)` is 1e14 for the pitch mode; the norm must at
/// least be far above what any verified path of the shipped files has).
#[test]
fn a_path_that_misses_reports_its_open_loop_amplification() {
    let extra = r#", "transcription": {"refine": false}, "solver": {"starts": 1}"#;
    let (code, s) = solve("yaw120-17k", &gg_turn("yaw", 120.0, 17000.0, extra));
    assert_eq!(code, Some(1), "{s:#}");
    assert_eq!(s["status"], "not-verified");
    let v = &s["verification"];
    assert_eq!(v["passed"], false);
    let g = v["open_loop_amplification"].as_f64().expect("a number");
    assert!(g > 1e8 && g.is_finite(), "‖Φ(tf, 0)‖ = {g:e}");
}

/// `momentum-energy` without a torque limit has impulsive optima (momentum
/// moved into the rates at once at both ends): the file loads with a
/// warning that names the key to set; with the limit, no warning.
#[test]
fn momentum_energy_without_a_torque_limit_warns() {
    let base = |constraints: &str| {
        format!(
            r#"{{"orbit": {{"rate_rad_s": 0.0011}},
                "station": {{"inertia_kg_m2": [3e6, 5e6, 8e6]}},
                "maneuver": {{"axis": "yaw", "angle_deg": 90, "duration_s": 6000}},
                "objective": {{"kind": "momentum-energy"}}{constraints}}}"#
        )
    };
    let path = Path::new("menergy.json");
    let free = Problem::from_json_str(path, &base("")).expect("a valid problem");
    assert!(
        free.warnings
            .iter()
            .any(|w| w.contains("constraints.torque_max_Nm")),
        "{:?}",
        free.warnings
    );
    let limited = Problem::from_json_str(path, &base(r#", "constraints": {"torque_max_Nm": 5.0}"#))
        .expect("a valid problem");
    assert!(
        !limited.warnings.iter().any(|w| w.contains("torque_max_Nm")),
        "{:?}",
        limited.warnings
    );
}

/// A 90° yaw of the paper's station minimising `∫|h|² dt` under
/// `|ḣ| ≤ 52.6 N·m`, with `extra` keys in its `objective`: the exit code
/// and the trajectory file.
fn momentum_energy_yaw(name: &str, extra: &str) -> (Option<i32>, serde_json::Value) {
    let text = format!(
        r#"{{"orbit": {{"rate_rad_s": 0.0011}},
            "station": {{"inertia_kg_m2": [3e6, 5e6, 8e6]}},
            "maneuver": {{"axis": "yaw", "angle_deg": 90, "duration_s": 6000}},
            "objective": {{"kind": "momentum-energy"{extra}}},
            "constraints": {{"momentum_rate_max_Nm": 52.6}}}}"#
    );
    let (code, _) = solve(name, &text);
    let file = folder(name).join("out/trajectory.json");
    let text = std::fs::read_to_string(&file).expect("a trajectory file");
    (code, serde_json::from_str(&text).expect("JSON"))
}

/// The trapezoid integrals over the dense grid of `|h|²` (N²·m²·s³) and
/// of `|u|²` (N²·m²·s).
fn dense_energies(t: &serde_json::Value) -> (f64, f64) {
    let d = &t["dense"];
    let floats = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .expect("an array")
            .iter()
            .map(|x| x.as_f64().expect("a number"))
            .collect()
    };
    let time = floats(&d["t_s"]);
    let h2 = floats(&d["h_norm_Nms"])
        .iter()
        .map(|h| h * h)
        .collect::<Vec<_>>();
    let u2: Vec<f64> = d["u_Nm"]
        .as_array()
        .expect("an array")
        .iter()
        .map(|u| floats(u).iter().map(|x| x * x).sum())
        .collect();
    let trapezoid = |y: &[f64]| {
        (1..time.len())
            .map(|i| 0.5 * (time[i] - time[i - 1]) * (y[i] + y[i - 1]))
            .sum::<f64>()
    };
    (trapezoid(&h2), trapezoid(&u2))
}

/// `momentum-energy`'s default torque term `w_τ ∫|u|² dt` (`w_τ = 1e-5/n²`)
/// is in the reported objective and is a small part of it: under a
/// momentum-rate limit the control is otherwise singular wherever the
/// limit does not hold, and the default solve converges and verifies.
#[test]
fn momentum_energy_holds_a_small_torque_term() {
    let (code, t) = momentum_energy_yaw("menergy-default", "");
    assert_eq!(code, Some(0), "{}", t["status"]);
    let objective = t["objective"].as_f64().expect("a number");
    let (h2, u2) = dense_energies(&t);
    let w_tau = 1e-5 / 0.0011f64.powi(2);
    let term = objective - h2;
    assert!(
        (term - w_tau * u2).abs() <= 0.2 * w_tau * u2,
        "objective − ∫|h|² = {term:e}, w_τ ∫|u|² = {:e}",
        w_tau * u2
    );
    assert!(term <= 1e-3 * objective, "{term:e} of {objective:e}");
}

/// The regularisation leaves the momentum energy where it was: the
/// unregularised objective (`torque_weight_s2: 0`, slower, and which may end
/// out of meshes) finds `∫|h|² dt` no lower than the default's by more than
/// 1e-4 of it.
#[test]
#[ignore = "about two minutes: the unregularised solve"]
fn the_torque_term_leaves_the_momentum_energy_within_1e_4() {
    let (_, regular) = momentum_energy_yaw("menergy-regular", "");
    let (_, pure) = momentum_energy_yaw("menergy-pure", r#", "torque_weight_s2": 0"#);
    assert_eq!(pure["verification"]["passed"], true, "{}", pure["status"]);
    let (with, _) = dense_energies(&regular);
    let (without, _) = dense_energies(&pure);
    assert!(
        without >= with * (1.0 - 1e-4),
        "∫|h|² dt: {without:e} unregularised, {with:e} by default"
    );
}
