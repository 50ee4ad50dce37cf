//! Problem files: every shipped file loads; every malformed one is rejected
//! by the binary with exit code 2 and one line naming the file and key path.

use std::path::{Path, PathBuf};
use std::process::Command;

use zpm::Problem;

fn zpm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_zpm"))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// (file in tests/malformed, key path the error must name)
const MALFORMED: &[(&str, &str)] = &[
    ("angle_too_large", "maneuver.angle_deg"),
    ("angle_zero", "maneuver.angle_deg"),
    ("asymmetric_tensor", "station.inertia_kg_m2[0][1]"),
    ("both_rate_and_altitude", "orbit"),
    ("duration_is_string", "maneuver.duration_s"),
    ("inertia_wrong_shape", "station.inertia_kg_m2"),
    ("k_min_above_k_max", "cmg.k_min"),
    ("missing_duration", "maneuver.duration_s"),
    ("missing_orbit", "orbit"),
    ("negative_duration", "maneuver.duration_s"),
    ("negative_h0", "cmg.h0_Nms"),
    ("negative_moment", "station.inertia_kg_m2[0]"),
    ("nodes_not_integer", "transcription.nodes"),
    ("nodes_too_few", "transcription.nodes"),
    ("nodes_too_many", "transcription.nodes"),
    ("not_positive_definite", "station.inertia_kg_m2"),
    ("number_overflow", "maneuver.duration_s"),
    ("syntax_error", "orbit"),
    ("tolerance_out_of_range", "solver.tolerance"),
    ("interior_finish_not_bool", "solver.interior_finish"),
    ("too_many_segments", "transcription.segments"),
    ("trailing_garbage", "(document)"),
    ("triangle_violated", "station.inertia_kg_m2"),
    ("unknown_array", "cmg.array"),
    ("unknown_axis", "maneuver.axis"),
    ("unknown_key", "maneuver.duraton_s"),
    ("unknown_section", "thrusters"),
    ("zero_axis", "maneuver.axis"),
    ("zero_orbit_rate", "orbit.rate_rad_s"),
    ("aero_amplitude_huge", "environment.aero_torque_Nm.a1"),
    (
        "aero_phase_not_number",
        "environment.aero_torque_Nm.phase1_rad[1]",
    ),
    ("aero_unknown_key", "environment.aero_torque_Nm.a3"),
    ("attitude_unknown_kind", "maneuver.final_attitude"),
    ("axis_without_angle", "maneuver.angle_deg"),
    ("duration_too_many_orbits", "maneuver.duration_s"),
    ("energy_weight_zero", "objective.energy_weight"),
    ("error_tolerance_too_small", "transcription.error_tolerance"),
    ("final_attitude_and_axis", "maneuver.final_attitude"),
    ("initial_mrp_and_attitude", "maneuver.initial_mrp"),
    ("max_nodes_below_mesh", "transcription.max_nodes"),
    (
        "momentum_component_negative",
        "constraints.momentum_component_max_Nms",
    ),
    ("momentum_rate_negative", "constraints.momentum_rate_max_Nm"),
    ("mrp_outside_principal_set", "maneuver.final_attitude.mrp"),
    ("no_final_attitude", "maneuver.axis"),
    ("objective_unknown_kind", "objective.kind"),
    ("orbit_rate_too_fast", "orbit.rate_rad_s"),
    ("peak_weight_negative", "objective.peak_weight_per_s"),
    ("peak_weight_with_peak_kind", "objective.peak_weight_per_s"),
    (
        "quaternion_bound_zero",
        "constraints.quaternion_vector_max[0]",
    ),
    (
        "quaternion_not_unit",
        "maneuver.initial_attitude.quaternion",
    ),
    (
        "quaternion_wrong_length",
        "maneuver.initial_attitude.quaternion",
    ),
    ("rate_limit_axis_zero", "constraints.rate_max_rad_s[2]"),
    (
        "quaternion_bound_excludes_final_attitude",
        "constraints.quaternion_vector_max[2]",
    ),
    (
        "rate_limit_excludes_hold_rate",
        "constraints.rate_max_rad_s[1]",
    ),
    (
        "momentum_limit_excludes_initial_momentum",
        "constraints.momentum_component_max_Nms",
    ),
    ("rate_limit_wrong_shape", "constraints.rate_max_rad_s"),
    ("rate_not_finite", "maneuver.initial_rate_rad_s[1]"),
    ("rate_too_large", "maneuver.final_rate_rad_s"),
    ("starts_too_many", "solver.starts"),
    ("time_limit_zero", "solver.time_limit_s"),
    (
        "torque_weight_with_squared",
        "objective.torque_weight_per_Nm",
    ),
    (
        "torque_weight_with_energy",
        "objective.torque_weight_per_Nm",
    ),
    ("torque_weight_s2_with_peak", "objective.torque_weight_s2"),
    ("torque_weight_s2_negative", "objective.torque_weight_s2"),
];

#[test]
fn every_malformed_file_is_listed() {
    let mut on_disk: Vec<String> = std::fs::read_dir(root().join("tests/malformed"))
        .unwrap()
        .map(|e| {
            e.unwrap()
                .path()
                .file_stem()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    on_disk.sort();
    let mut listed: Vec<String> = MALFORMED.iter().map(|(f, _)| f.to_string()).collect();
    listed.sort();
    assert_eq!(on_disk, listed);
    assert!(listed.len() >= 12);
}

#[test]
fn malformed_files_exit_2_naming_file_and_key() {
    for (stem, key) in MALFORMED {
        let rel = format!("tests/malformed/{stem}.json");
        let out = zpm()
            .current_dir(root())
            .args(["bounds", &rel])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{stem}: exit {:?}, stderr {err}",
            out.status
        );
        assert!(
            out.stdout.is_empty(),
            "{stem}: printed {:?}",
            String::from_utf8_lossy(&out.stdout)
        );
        assert_eq!(
            err.trim_end().lines().count(),
            1,
            "{stem}: not one line: {err}"
        );
        let want = format!("{rel}: {key}: ");
        assert!(err.contains(&want), "{stem}: expected `{want}` in {err}");
        assert!(!err.contains("panicked"), "{stem}: {err}");
    }
}

#[test]
fn missing_file_exits_2() {
    let out = zpm()
        .args(["bounds", "no/such/file.json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no/such/file.json: (file): cannot read"),
        "{err}"
    );
}

#[test]
fn table2_with_a_bad_problem_writes_nothing() {
    let dir = std::env::temp_dir().join(format!("zpm-t2-{}", std::process::id()));
    let probs = dir.join("problems");
    let out_dir = dir.join("results");
    std::fs::create_dir_all(&probs).unwrap();
    for e in std::fs::read_dir(root().join("problems")).unwrap() {
        let p = e.unwrap().path();
        if p.is_file() {
            std::fs::copy(&p, probs.join(p.file_name().unwrap())).unwrap();
        }
    }
    std::fs::write(probs.join("pitch180_gg.json"), "{\"orbit\": 3}").unwrap();
    let out = zpm()
        .args(["table2", "--problems"])
        .arg(&probs)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("pitch180_gg.json: orbit: "));
    assert!(!out_dir.exists(), "table2 wrote output despite bad input");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn shipped() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("problems"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    v.sort();
    v
}

#[test]
fn shipped_problems_load_and_round_trip() {
    let mut files = shipped();
    assert!(files.len() >= 14, "{files:?}");
    let iss: Vec<PathBuf> = std::fs::read_dir(root().join("problems/iss"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert!(iss.len() >= 4, "{iss:?}");
    files.extend(iss);
    for f in &files {
        let p = Problem::load(f).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(p.name, f.file_stem().unwrap().to_string_lossy());
        // Serialising the parsed spec and reading it back gives the same problem.
        let text = serde_json::to_string(&p.spec).unwrap();
        let q = Problem::from_json_str(f, &text).unwrap();
        assert_eq!(p, q, "{}", f.display());
    }
}

#[test]
fn paper_problems_hold_the_worked_example() {
    for f in shipped() {
        let stem = f.file_stem().unwrap().to_string_lossy().into_owned();
        let base = stem.trim_end_matches("_gg");
        if ![
            "yaw90", "roll90", "pitch90", "yaw180", "roll180", "pitch180",
        ]
        .contains(&base)
        {
            continue;
        }
        let p = Problem::load(&f).unwrap();
        assert_eq!(p.orbit_rate_rad_s, 0.0011);
        assert_eq!(p.maneuver.duration_s, 6000.0);
        assert_eq!(p.inertia_kg_m2.diagonal().as_slice(), &[3e6, 5e6, 8e6]);
        assert!(p.principal);
        assert_eq!(p.cmg.kind, zpm::model::cmg::ArrayKind::Pyramid5Sgcmg);
        assert_eq!(p.cmg.k_min, 4.35);
        assert_eq!(p.total_nodes(), 40);
        assert_eq!(p.torque_weight_per_nm, 8.264e-4);
        assert_eq!(p.gravity_gradient, stem.ends_with("_gg"));
        // The weight is ε = 1e-3 in nondimensional units with J_ref = 1e6.
        let eps = p.torque_weight_per_nm * 1e6 * 0.0011f64.powi(2);
        assert!((eps - 1e-3).abs() < 1e-6, "{eps}");
    }
}

#[test]
fn defaults_fill_omitted_sections() {
    let text = r#"{
        "orbit": {"altitude_km": 400},
        "station": {"inertia_kg_m2": [3e6, 5e6, 8e6]},
        "maneuver": {"axis": [0, 0, 2], "angle_deg": 90, "duration_s": 6000}
    }"#;
    let p = Problem::from_json_str(Path::new("mini.json"), text).unwrap();
    assert_eq!(p.name, "mini");
    assert!(!p.gravity_gradient);
    assert_eq!(p.cmg.kind, zpm::model::cmg::ArrayKind::Pyramid5Sgcmg);
    assert_eq!(p.cmg.k_min_source, zpm::problem::KSource::Geometry);
    assert_eq!(p.total_nodes(), 40);
    assert_eq!(p.nodes_per_segment.len(), 8);
    assert_eq!(p.constraints.mrp_norm_max, 1.0);
    assert_eq!(p.solver.max_iterations, 200);
    // Active-set Newton steps on, the presolve left to the mesh size.
    assert!(p.solver.newton);
    assert_eq!(p.solver.presolve, None);
    assert!((p.maneuver.axis - nalgebra::Vector3::z()).norm() < 1e-15);
    assert!((p.maneuver.sigma_f[2] - (std::f64::consts::PI / 8.0).tan()).abs() < 1e-15);
}

#[test]
fn uneven_meshes_split_evenly() {
    assert_eq!(zpm::problem::split_nodes(40, 8), vec![5; 8]);
    assert_eq!(zpm::problem::split_nodes(10, 3), vec![4, 3, 3]);
}

#[test]
fn full_turn_maps_to_identity_in_the_principal_set() {
    let text = r#"{
        "orbit": {"rate_rad_s": 0.0011},
        "station": {"inertia_kg_m2": [3e6, 5e6, 8e6]},
        "maneuver": {"axis": "roll", "angle_deg": 360, "duration_s": 6000}
    }"#;
    let p = Problem::from_json_str(Path::new("turn.json"), text).unwrap();
    assert!(p.maneuver.sigma_f.norm() < 1e-12);
}

/// The peer's probe problems (`bench/peer/probes/`) stay valid problem
/// files as the schema changes: each loads without an error.
#[test]
fn peer_probes_are_valid_problem_files() {
    let mut n = 0;
    for e in std::fs::read_dir(root().join("bench/peer/probes")).unwrap() {
        let p = e.unwrap().path();
        let text = std::fs::read_to_string(&p).unwrap();
        if let Err(err) = Problem::from_json_str(&p, &text) {
            panic!("{}: {err}", p.display());
        }
        n += 1;
    }
    assert!(n >= 10, "{n} probes");
}

#[test]
fn momentum_energy_warns_only_without_a_torque_or_momentum_rate_bound() {
    // Without either bound the optimum is impulsive at the ends; |u| or
    // |dh/dt| bounded keeps h, and so the rates, continuous.
    let text = std::fs::read_to_string(root().join("problems/yaw90.json")).unwrap();
    let mut spec: serde_json::Value = serde_json::from_str(&text).unwrap();
    spec["objective"] = serde_json::json!({ "kind": "momentum-energy" });
    let warns = |spec: &serde_json::Value| {
        let p = Problem::from_json_str(Path::new("e.json"), &spec.to_string()).unwrap();
        p.warnings.iter().any(|w| w.contains("impulsively"))
    };
    assert!(warns(&spec));
    spec["constraints"]["momentum_rate_max_Nm"] = serde_json::json!(50.0);
    assert!(!warns(&spec));
    spec["constraints"]["momentum_rate_max_Nm"] = serde_json::Value::Null;
    spec["constraints"]["torque_max_Nm"] = serde_json::json!(50.0);
    assert!(!warns(&spec));
}
