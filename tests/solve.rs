//! `zpm solve` end to end on the paper's yaw 90° (no torque), whose optimum
//! is known exactly: conservation fixes `|h(Δt)| = n|Jy − Jx| = 2200 N·m·s`.

mod common;
use common::{root, zpm};
use zpm::pipeline::SolveStatus;

use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("zpm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The JSON summary of a run that must exit 0.
fn succeeded(out: &std::process::Output) -> serde_json::Value {
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn yaw90_peak_is_n_times_inertia_difference() {
    let out_dir = tmp("yaw90");
    let out = zpm(&[
        "solve",
        "problems/yaw90.json",
        "--json",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    let s = succeeded(&out);
    assert_eq!(s["status"], "converged");
    let exact = 0.0011 * (5e6 - 3e6);
    for key in [
        "peak_momentum_Nms",
        "peak_momentum_nodes_Nms",
        "propagated_peak_momentum_Nms",
    ] {
        let peak = s[key].as_f64().unwrap();
        // The peak can not be below the final |h|; the optimum attains it.
        assert!(
            (peak - exact).abs() <= 1e-3 * exact,
            "{key} = {peak} vs {exact}"
        );
        assert!(
            peak >= exact * (1.0 - 1e-6),
            "{key} = {peak} below conservation"
        );
    }
    let v = &s["verification"];
    assert!(v["final_attitude_error"].as_f64().unwrap() < 1e-3);
    assert!(v["final_rate_error_rad_s"].as_f64().unwrap() < 1e-5);
    assert!(s["solver"]["residuals"]["stationarity"].as_f64().unwrap() <= 1e-8);

    // The trajectory file contract (docs/trajectory-file.md).
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("trajectory.json")).unwrap())
            .unwrap();
    assert_eq!(t["status"], "converged");
    assert_eq!(t["problem"]["name"], "yaw90");
    let n_states = t["states"]["t_s"].as_array().unwrap().len();
    let mesh: Vec<usize> = t["solver"]["nodes_per_segment"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_u64().unwrap() as usize)
        .collect();
    let nodes: usize = mesh.iter().sum();
    // τ0, the nodes and every segment's end.
    assert_eq!(n_states, 1 + nodes + mesh.len());
    for k in ["sigma", "omega_rad_s", "h_Nms"] {
        assert_eq!(t["states"][k].as_array().unwrap().len(), n_states);
    }
    assert_eq!(t["controls"]["u_Nm"].as_array().unwrap().len(), nodes);
    // The refinement started on the file's mesh and ended on this one.
    let history = t["solver"]["mesh_history"].as_array().unwrap();
    assert_eq!(
        history[0]["nodes_per_segment"],
        serde_json::json!(vec![5; 8])
    );
    assert_eq!(
        history.last().unwrap()["nodes_per_segment"],
        t["solver"]["nodes_per_segment"]
    );
    assert!(!t["solver"]["starts"].as_array().unwrap().is_empty());
    let dense = t["dense"]["t_s"].as_array().unwrap();
    assert!(dense.len() >= 2001);
    assert_eq!(dense.last().unwrap().as_f64().unwrap(), 6000.0);
    let times: Vec<f64> = t["states"]["t_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]));
    for k in [
        "final_attitude_error",
        "final_rate_error_rad_s",
        "propagated_peak_momentum_Nms",
    ] {
        assert!(t["verification"][k].is_f64(), "{k}");
    }
    let csv = std::fs::read_to_string(out_dir.join("trajectory.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2002);
    std::fs::remove_dir_all(&out_dir).unwrap();
}

/// Grid sequencing (`--presolve`): the same verified optimum — the peak
/// is fixed by conservation, 2200 N·m·s — reached on the file's 8 × 5 mesh
/// from a converged coarse solve on 2 × 6 nodes that the report names.
#[test]
fn yaw90_presolve_reaches_the_same_peak() {
    let out_dir = tmp("yaw90pre");
    let dir = out_dir.to_str().unwrap();
    let out = zpm(&[
        "solve",
        "problems/yaw90.json",
        "--presolve",
        "--no-refine",
        "--starts",
        "1",
        "--json",
        "--out",
        dir,
    ]);
    let s = succeeded(&out);
    assert_eq!(s["status"], "converged");
    let exact = 0.0011 * (5e6 - 3e6);
    let peak = s["peak_momentum_nodes_Nms"].as_f64().unwrap();
    assert!((peak - exact).abs() <= 1e-3 * exact, "{peak} vs {exact}");
    let pre = &s["solver"]["presolve"];
    assert_eq!(pre["status"], "converged", "{pre}");
    assert_eq!(pre["used"], true);
    assert_eq!(pre["nodes_per_segment"], serde_json::json!([6, 6]));
    assert!(s["solver"]["time_s"].as_f64().unwrap() >= pre["time_s"].as_f64().unwrap());
    std::fs::remove_dir_all(&out_dir).unwrap();
}

/// Without a `solver.presolve` key a mesh of 32 segments is presolved (on
/// 8 × 6 nodes) and a mesh of 31 is not, with the same optimum on both.
#[test]
fn yaw90_presolves_from_32_segments_unless_told() {
    let exact = 0.0011 * (5e6 - 3e6);
    for (segments, presolved) in [("32", true), ("31", false)] {
        let out_dir = tmp(&format!("yaw90auto{segments}"));
        let dir = out_dir.to_str().unwrap();
        let out = zpm(&[
            "solve",
            "problems/yaw90.json",
            "--nodes",
            "96",
            "--segments",
            segments,
            "--no-refine",
            "--json",
            "--out",
            dir,
        ]);
        let s = succeeded(&out);
        assert_eq!(s["status"], "converged");
        let peak = s["peak_momentum_nodes_Nms"].as_f64().unwrap();
        assert!((peak - exact).abs() <= 1e-3 * exact, "{peak} vs {exact}");
        let pre = &s["solver"]["presolve"];
        assert_eq!(!pre.is_null(), presolved, "{segments} segments: {pre}");
        if presolved {
            assert_eq!(pre["nodes_per_segment"], serde_json::json!(vec![6; 8]));
            assert_eq!(pre["used"], true);
        }
        std::fs::remove_dir_all(&out_dir).unwrap();
    }
}

/// Gravity gradient: on the file's 8 × 5 mesh the optimum's collocation
/// error is far above the tolerance, and its path either misses the
/// target when its control is flown open loop (the LVLH hold is unstable)
/// or bulges between the nodes; the ph refinement raises
/// degrees and splits segments, each mesh warm-started from the last, until
/// every segment meets `transcription.error_tolerance`, the peak holds
/// between the nodes and propagation verifies. Every mesh is reported. With
/// `--no-refine` the same solve is not verified and exits 1.
#[test]
fn yaw90_gg_refines_the_mesh_until_it_is_converged_and_verified() {
    let out_dir = tmp("yaw90gg");
    let dir = out_dir.to_str().unwrap();
    let out = zpm(&["solve", "problems/yaw90_gg.json", "--json", "--out", dir]);
    let s = succeeded(&out);
    assert_eq!(s["status"], "converged");
    let v = &s["verification"];
    assert!(v["final_attitude_error"].as_f64().unwrap() < 1e-3);
    assert!(v["final_rate_error_rad_s"].as_f64().unwrap() < 1e-5);
    let history = s["solver"]["mesh_history"].as_array().unwrap();
    assert!(history.len() >= 2, "{history:?}");
    assert_eq!(
        history[0]["nodes_per_segment"],
        serde_json::json!(vec![5; 8])
    );
    assert!(history[0]["max_error"].as_f64().unwrap() > 1e-6);
    let last = history.last().unwrap();
    assert_eq!(last["status"], "converged");
    assert!(last["max_error"].as_f64().unwrap() <= last["tolerance"].as_f64().unwrap());
    assert!(history[1..].iter().all(|m| m["warm_start"] == true));
    // The dense and propagated peaks within 0.1 % of the node peak.
    let nodes = s["peak_momentum_nodes_Nms"].as_f64().unwrap();
    for key in ["peak_momentum_Nms", "propagated_peak_momentum_Nms"] {
        let peak = s[key].as_f64().unwrap();
        assert!(peak <= nodes * 1.001, "{key} = {peak} against {nodes}");
    }

    let out = zpm(&[
        "solve",
        "problems/yaw90_gg.json",
        "--no-refine",
        "--json",
        "--out",
        dir,
    ]);
    assert_eq!(out.status.code(), Some(1));
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["status"], "not-verified");
    // Either the flown path misses the target or its peak bulges between
    // the nodes beyond the 0.1 % a verified optimum may.
    let missed = s["verification"]["final_attitude_error"].as_f64().unwrap() > 1e-3;
    let bulges = s["peak_momentum_Nms"].as_f64().unwrap()
        > 1.001 * s["peak_momentum_nodes_Nms"].as_f64().unwrap();
    assert!(missed || bulges, "{s}");
    std::fs::remove_dir_all(&out_dir).unwrap();
}

/// `zpm solve` of `problems/STEM.json` with `cmg.h0_Nms` = `h0_nms`, in
/// `dir`: it must exit 1 (no path within the limit); its summary text and
/// trajectory file.
fn solve_with_h0(dir: &std::path::Path, stem: &str, h0_nms: f64) -> (String, serde_json::Value) {
    std::fs::create_dir_all(dir).unwrap();
    let base = root().join(format!("problems/{stem}.json"));
    let mut spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(base).unwrap()).unwrap();
    spec["cmg"]["h0_Nms"] = serde_json::json!(h0_nms);
    let f = dir.join(format!("{stem}_h0.json"));
    std::fs::write(&f, spec.to_string()).unwrap();
    let out_dir = dir.join("out");
    let out = zpm(&[
        "solve",
        f.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let traj = std::fs::read_to_string(out_dir.join("trajectory.json")).unwrap();
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        serde_json::from_str(&traj).unwrap(),
    )
}

#[test]
fn too_small_gyros_report_the_minimum_peak_they_lack() {
    // h0 = 400 N·m·s: |h| ≤ 4.35 · 400 = 1740 N·m·s, below yaw180's
    // minimum peak (about 2280 N·m·s), so no path fits the array; the
    // evidence is the minimum-peak optimum without the limit (the momentum
    // floor proves nothing here: a 180° yaw ends with the momentum it
    // started with).
    let dir = tmp("h0");
    let base = root().join("problems/yaw180.json");
    let (text, traj) = solve_with_h0(&dir, "yaw180", 400.0);
    assert!(text.contains("no path within the momentum limit"), "{text}");
    assert_eq!(traj["status"], "peak-above-limit");
    let check = &traj["solver"]["limit_check"];
    assert_eq!(check["outcome"], "above", "{check}");
    assert!(
        check["momentum_floor_Nms"].as_f64().unwrap() < 1e-6,
        "{check}"
    );
    assert!((check["limit_Nms"].as_f64().unwrap() - 1740.0).abs() < 1e-9);
    // The minimum peak is the unlimited problem's optimum.
    let p_star = check["minimum_peak_Nms"].as_f64().unwrap();
    let free = zpm(&[
        "solve",
        base.to_str().unwrap(),
        "--json",
        "--out",
        dir.join("free").to_str().unwrap(),
    ]);
    assert_eq!(free.status.code(), Some(0));
    let free: serde_json::Value = serde_json::from_slice(&free.stdout).unwrap();
    let p_free = free["peak_momentum_nodes_Nms"].as_f64().unwrap();
    assert!(
        (p_star / p_free - 1.0).abs() < 1e-6,
        "{p_star} against {p_free}"
    );
    assert!(traj["verification"]["passed"].as_bool().unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn gyros_below_the_momentum_floor_are_refused_by_conservation() {
    // h0 = 400 N·m·s: |h| ≤ 1740 N·m·s, below the 2200 N·m·s = n |Jy − Jx|
    // that conservation fixes at the end of yaw90: no path exists, the
    // limited problem is not searched, and the path shown is the minimum
    // peak's, which reaches the floor.
    let dir = tmp("floor");
    let (text, traj) = solve_with_h0(&dir, "yaw90", 400.0);
    assert!(text.contains("no ZPM path exists"), "{text}");
    assert_eq!(traj["status"], "below-momentum-floor");
    let check = &traj["solver"]["limit_check"];
    assert_eq!(check["outcome"], "below-floor", "{check}");
    assert_eq!(check["limited_status"], "below-momentum-floor", "{check}");
    let floor = check["momentum_floor_Nms"].as_f64().unwrap();
    assert!((floor / 2200.0 - 1.0).abs() < 1e-12, "{check}");
    // The minimum peak without the limit is at the floor.
    assert_eq!(check["minimum_peak_status"], "converged", "{check}");
    let p_star = check["minimum_peak_Nms"].as_f64().unwrap();
    assert!((p_star / floor - 1.0).abs() < 1e-6, "{check}");
    assert!(
        text.contains("within 0.1 % of the least any path can have"),
        "{text}"
    );
    // Every start solved is the minimum-peak problem's, above the limit:
    // none was a search within it. The first reaches the floor, so the
    // others are skipped (docs/solver.md §11).
    let starts = traj["solver"]["starts"].as_array().unwrap();
    assert!(starts.len() > 1);
    for (i, st) in starts.iter().enumerate() {
        if i > 0 {
            assert_eq!(st["status"], "skipped", "{st}");
            assert!(st["objective"].is_null(), "{st}");
            continue;
        }
        let peak = st["peak_nodes_Nms"].as_f64().unwrap_or(0.0);
        assert!(peak > 1740.0 * 1.2, "{st}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_final_momentum_that_conservation_contradicts_is_refused_by_it() {
    // yaw90 with the CMGs asked to end with the momentum they start with:
    // without environment torque the end states fix h(Δt) as a vector,
    // and this one is not it. No path exists; the path shown is the solve
    // with h(Δt) free, which ends with the momentum conservation demands.
    let dir = tmp("conserve");
    let (file, mut spec) = yaw90_variant(&dir, "yaw90_same_h", |spec| {
        spec["maneuver"]["initial_momentum_Nms"] = serde_json::json!([300.0, -200.0, 100.0]);
        spec["maneuver"]["final_momentum_Nms"] = serde_json::json!([300.0, -200.0, 100.0]);
    });
    let out = solve_into(&file, &dir.join("out"), false);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert!(stdout.contains("no path exists"), "{stdout}");
    let traj: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("out/trajectory.json")).unwrap()).unwrap();
    assert_eq!(traj["status"], "final-momentum-unreachable");
    let check = &traj["solver"]["final_momentum_check"];
    assert_eq!(check["contradicts"], true, "{check}");
    assert_eq!(check["impulse_Nms"], 0.0, "{check}");
    assert_eq!(check["free_final_status"], "converged", "{check}");
    // The free solve's flown path ends with the conserved momentum.
    let h = traj["states"]["h_Nms"].as_array().unwrap();
    let last = h.last().unwrap().as_array().unwrap();
    let conserved = check["conserved_Nms"].as_array().unwrap();
    for i in 0..3 {
        let (a, b) = (last[i].as_f64().unwrap(), conserved[i].as_f64().unwrap());
        assert!(
            (a - b).abs() < 1e-3 * 2200.0,
            "{last:?} against {conserved:?}"
        );
    }
    let gap = check["gap_Nms"].as_f64().unwrap();
    assert!(gap > 100.0, "{check}");
    // Fixed at the conserved momentum, the problem is the free one: the
    // same optimum, verified with the fixed momentum.
    spec["maneuver"]["final_momentum_Nms"] = check["conserved_Nms"].clone();
    std::fs::write(&file, spec.to_string()).unwrap();
    let fixed = succeeded(&solve_into(&file, &dir.join("out2"), true));
    assert_eq!(
        fixed["solver"]["final_momentum_check"]["contradicts"],
        false
    );
    let err = fixed["verification"]["final_momentum_error_Nms"]
        .as_f64()
        .unwrap();
    assert!(err < 1e-3, "{}", fixed["verification"]);
    let (a, b) = (
        fixed["objective"].as_f64().unwrap(),
        traj["objective"].as_f64().unwrap(),
    );
    assert!(
        (a / b - 1.0).abs() < 1e-6,
        "{a} against the free solve's {b}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// yaw90's problem edited by `edit`, written to `dir/stem.json`: the file
/// and the edited spec.
fn yaw90_variant(
    dir: &std::path::Path,
    stem: &str,
    edit: impl FnOnce(&mut serde_json::Value),
) -> (PathBuf, serde_json::Value) {
    let text = std::fs::read_to_string(root().join("problems/yaw90.json")).unwrap();
    let mut spec: serde_json::Value = serde_json::from_str(&text).unwrap();
    edit(&mut spec);
    std::fs::create_dir_all(dir).unwrap();
    let file = dir.join(format!("{stem}.json"));
    std::fs::write(&file, spec.to_string()).unwrap();
    (file, spec)
}

/// `zpm solve file --out out` (with `--json` when asked).
fn solve_into(file: &std::path::Path, out: &std::path::Path, json: bool) -> std::process::Output {
    let (file, out) = (file.to_str().unwrap(), out.to_str().unwrap());
    if json {
        zpm(&["solve", file, "--json", "--out", out])
    } else {
        zpm(&["solve", file, "--out", out])
    }
}

#[test]
fn a_torque_limit_too_tight_for_the_turn_reports_the_least_scale_it_needs() {
    // yaw90 in a fifth of its time with |u| ≤ 5 N·m: a rest-to-rest 90°
    // turn of the 8e6 kg·m² axis in 1200 s needs about 35 N·m (bang-bang,
    // without the orbit's help), so the limited problem has no feasible
    // point. The least scale s* of the limit must bracket feasibility: the
    // path shown uses s*·5 N·m, and at 1.02 s*·5 N·m the turn converges.
    let dir = tmp("drive");
    let (file, mut spec) = yaw90_variant(&dir, "yaw90_fast", |spec| {
        spec["maneuver"]["duration_s"] = serde_json::json!(1200.0);
        spec["constraints"]["torque_max_Nm"] = serde_json::json!(5.0);
    });
    let out = solve_into(&file, &dir.join("out"), false);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert!(
        stdout.contains("no path within the drive limits"),
        "{stdout}"
    );
    let traj: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("out/trajectory.json")).unwrap()).unwrap();
    assert_eq!(traj["status"], "drive-above-limit");
    let check = &traj["solver"]["drive_check"];
    assert_eq!(check["outcome"], "above", "{check}");
    assert_eq!(check["least_scale_status"], "converged", "{check}");
    let s_star = check["least_scale"].as_f64().unwrap();
    assert!(s_star > 2.0 && s_star < 20.0, "{check}");
    assert_eq!(traj["verification"]["passed"], true);
    // The least-scale path's torque reaches the scaled limit and keeps to it.
    let u_peak = traj["controls"]["u_Nm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|u| {
            let u = u.as_array().unwrap();
            (0..3)
                .map(|i| u[i].as_f64().unwrap().powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(0.0, f64::max);
    assert!(
        (u_peak / (5.0 * s_star) - 1.0).abs() < 1e-3,
        "{u_peak} N·m against {}",
        5.0 * s_star
    );
    // A limit 2 % above the least scale's has a path.
    spec["constraints"]["torque_max_Nm"] = serde_json::json!(1.02 * 5.0 * s_star);
    std::fs::write(&file, spec.to_string()).unwrap();
    let within = succeeded(&solve_into(&file, &dir.join("out2"), true));
    assert!(within["solver"]["drive_check"].is_null(), "{within}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_momentum_rate_limit_too_tight_for_the_turn_reports_the_least_scale_it_needs() {
    // The same fast yaw under |dh/dt| ≤ 5 N·m: the least-scale path's
    // momentum rate (dense) reaches s* times the limit, and keeps to it.
    let dir = tmp("drive_rate");
    let (file, _) = yaw90_variant(&dir, "yaw90_fast_rate", |spec| {
        spec["maneuver"]["duration_s"] = serde_json::json!(1200.0);
        spec["constraints"]["momentum_rate_max_Nm"] = serde_json::json!(5.0);
    });
    let out = solve_into(&file, &dir.join("out"), true);
    assert_eq!(out.status.code(), Some(1));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["status"], "drive-above-limit", "{summary}");
    let check = &summary["solver"]["drive_check"];
    assert_eq!(check["outcome"], "above", "{check}");
    let s_star = check["least_scale"].as_f64().unwrap();
    assert!(s_star > 2.0, "{check}");
    let rate = summary["peak_momentum_rate_Nm"].as_f64().unwrap();
    assert!(
        (rate / (5.0 * s_star) - 1.0).abs() < 1e-3,
        "{rate} N·m against {}",
        5.0 * s_star
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_problem_or_mesh_exits_2_and_writes_nothing() {
    let out_dir = tmp("bad");
    let out = zpm(&[
        "solve",
        "tests/malformed/negative_duration.json",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("maneuver.duration_s"));
    let out = zpm(&[
        "solve",
        "problems/yaw90.json",
        "--nodes",
        "2",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(!out_dir.exists());
}

/// Existence needs one flyable path, not a certified optimum
/// (docs/model.md §5): a solve that did not converge but whose path is
/// verified by propagation within the limit says a path exists; the same
/// path against a limit below its peak, or unverified, leaves existence
/// undecided.
#[test]
fn an_unconverged_path_that_flies_within_the_limit_shows_existence() {
    // h0 = 600 N·m·s: |h| ≤ 4.35 · 600 = 2610 N·m·s, above yaw90's
    // minimum peak (2200 N·m·s).
    let mut spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root().join("problems/yaw90.json")).unwrap())
            .unwrap();
    spec["cmg"]["h0_Nms"] = serde_json::json!(600.0);
    spec["solver"]["starts"] = serde_json::json!(1);
    let p = zpm::problem::Problem::from_json_str(
        std::path::Path::new("yaw90_h0_600.json"),
        &spec.to_string(),
    )
    .unwrap();
    let mut r = zpm::pipeline::run_on(p, None, false, 1).unwrap();
    assert_eq!(r.status, SolveStatus::Converged);
    assert!(r.flies_within_limit());
    let hardware = |r: &zpm::pipeline::Solve| {
        zpm::report::summary::text(r)
            .lines()
            .find(|l| l.trim_start().starts_with("hardware"))
            .unwrap_or_default()
            .to_string()
    };
    // The same path, as a stall that ended there would leave it.
    r.status = SolveStatus::Stalled;
    let line = hardware(&r);
    assert!(
        line.contains("a ZPM path exists (the path below flies within the limit"),
        "{line}"
    );
    assert!(line.contains("not shown optimal"), "{line}");
    // A limit 1 % below the path's peak: the path does not show existence.
    let limit = r.plan.zocp.momentum_limit_nms;
    r.plan.zocp.momentum_limit_nms = Some(0.99 * r.peak_dense_nms());
    assert!(!r.flies_within_limit());
    assert!(
        hardware(&r).contains("existence undecided"),
        "{}",
        hardware(&r)
    );
    // Within the limit but not verified by propagation: undecided too.
    r.plan.zocp.momentum_limit_nms = limit;
    r.verification.passed = false;
    assert!(!r.flies_within_limit());
    assert!(
        hardware(&r).contains("existence undecided"),
        "{}",
        hardware(&r)
    );
}
