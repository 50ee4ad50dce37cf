//! `zpm sweep`: a killed run resumes without losing or repeating a case;
//! shards merged give the one run's cases; a malformed case is recorded
//! and the rest go on; the shortest-duration search agrees with direct
//! solves on both sides of its answer; spec errors exit 2.

mod common;
use common::{assert_exit, root, zpm};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use zpm::pipeline::{self, SolveStatus};
use zpm::problem::Problem;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("zpm-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A spec over yaw turns of the paper's station in `dir`, with the base
/// problem's path made absolute.
fn spec(dir: &Path, name: &str, body: Value) -> PathBuf {
    let mut v = body;
    v["name"] = json!(name);
    if v.get("base").is_none() && v.get("base_problem").is_none() {
        v["base"] = json!(root().join("problems/yaw90.json").display().to_string());
    }
    let f = dir.join(format!("{name}.json"));
    std::fs::write(&f, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    f
}

/// `zpm sweep SPEC --quiet --out OUT`.
fn run_sweep(spec: &Path, out: &Path) -> std::process::Output {
    zpm(&[
        "sweep",
        spec.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ])
}

/// The records of a `cases.jsonl` by case, without their wall times.
fn records(path: &Path) -> BTreeMap<u64, Value> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = BTreeMap::new();
    for line in text.lines() {
        let mut v: Value = serde_json::from_str(line).unwrap();
        v.as_object_mut().unwrap().remove("time_s");
        let k = v["case"].as_u64().unwrap();
        assert!(
            out.insert(k, v).is_none(),
            "case {k} twice in {}",
            path.display()
        );
    }
    out
}

fn twelve_cases() -> Value {
    json!({
        "axes": [
            { "key": "maneuver.angle_deg", "values": [30, 45, 60, 75, 90, 105] },
            { "key": "maneuver.duration_s", "values": [4000, 6000] }
        ],
        "set": { "transcription": { "nodes": 20, "segments": 4 } }
    })
}

/// A run killed (SIGKILL) after some cases are written resumes: every case
/// once in the end, the lines written before the kill kept as they were.
#[test]
fn a_killed_sweep_resumes_without_losing_or_repeating_a_case() {
    let dir = tmp("kill");
    let f = spec(&dir, "kill", twelve_cases());
    let out = dir.join("out");
    let cases = out.join("cases.jsonl");
    let mut child = Command::new(env!("CARGO_BIN_EXE_zpm"))
        .args([
            "sweep",
            f.to_str().unwrap(),
            "--jobs",
            "1",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let clock = Instant::now();
    let lines = |p: &Path| std::fs::read_to_string(p).map_or(0, |t| t.lines().count());
    while lines(&cases) < 3 {
        assert!(clock.elapsed() < Duration::from_secs(120), "no progress");
        assert!(
            child.try_wait().unwrap().is_none(),
            "finished before the kill"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = records(&cases);
    assert!(
        before.len() >= 3 && before.len() < 12,
        "{} cases before the kill",
        before.len()
    );
    let o = run_sweep(&f, &out);
    assert_exit(&o, 0);
    let after = records(&cases);
    assert_eq!(
        after.keys().copied().collect::<Vec<_>>(),
        (0..12).collect::<Vec<_>>()
    );
    for (k, v) in &before {
        assert_eq!(&after[k], v, "case {k} changed on resume");
    }
    assert!(out.join("summary.md").exists());
}

/// Three shards run as three processes, then merged, give the cases of one
/// run; a merge with a shard missing names the missing cases and exits 2.
#[test]
fn shards_merged_give_the_cases_of_one_run() {
    let dir = tmp("shards");
    let f = spec(&dir, "shards", twelve_cases());
    let f = f.to_str().unwrap();
    let whole = dir.join("whole");
    let o = zpm(&["sweep", f, "--quiet", "--out", whole.to_str().unwrap()]);
    assert_exit(&o, 0);
    let sharded = dir.join("sharded");
    let children: Vec<_> = (0..3)
        .map(|i| {
            Command::new(env!("CARGO_BIN_EXE_zpm"))
                .args([
                    "sweep",
                    f,
                    "--jobs",
                    "1",
                    "--quiet",
                    "--shard",
                    &format!("{i}/3"),
                    "--out",
                ])
                .arg(&sharded)
                .output()
        })
        .collect();
    for c in children {
        let c = c.unwrap();
        assert_exit(&c, 0);
    }
    let merged = dir.join("merged");
    let o = zpm(&[
        "sweep",
        f,
        "--quiet",
        "--out",
        merged.to_str().unwrap(),
        "--merge",
        sharded.to_str().unwrap(),
    ]);
    assert_exit(&o, 0);
    assert_eq!(
        records(&merged.join("cases.jsonl")),
        records(&whole.join("cases.jsonl"))
    );
    // Without shard 1 the merge refuses, naming what is missing.
    std::fs::remove_dir_all(sharded.join("shard-1-of-3")).unwrap();
    let o = zpm(&[
        "sweep",
        f,
        "--out",
        dir.join("m2").to_str().unwrap(),
        "--merge",
        sharded.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("4 of 12 cases missing (1, 4, 7, 10)"), "{err}");
}

/// The environment of a Slurm array task picks the shard.
#[test]
fn a_slurm_array_task_solves_its_shard() {
    let dir = tmp("slurm");
    let f = spec(&dir, "slurm", twelve_cases());
    let out = dir.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_zpm"))
        .args(["sweep", f.to_str().unwrap(), "--quiet", "--out"])
        .arg(&out)
        .env("SLURM_ARRAY_TASK_ID", "3")
        .env("SLURM_ARRAY_TASK_MIN", "1")
        .env("SLURM_ARRAY_TASK_COUNT", "4")
        .output()
        .unwrap();
    assert_exit(&o, 0);
    let got = records(&out.join("shard-2-of-4").join("cases.jsonl"));
    assert_eq!(got.keys().copied().collect::<Vec<_>>(), vec![2, 6, 10]);
}

/// A case whose value the problem reader refuses is recorded as `invalid`
/// with the key path, and the other cases are solved.
#[test]
fn a_malformed_case_is_recorded_and_the_sweep_goes_on() {
    let dir = tmp("malformed");
    let f = spec(
        &dir,
        "malformed",
        json!({
            "axes": [{ "key": "maneuver.duration_s", "values": [6000, -5, "soon"] }],
            "set": { "transcription": { "nodes": 20, "segments": 4 } }
        }),
    );
    let out = dir.join("out");
    let o = run_sweep(&f, &out);
    assert_exit(&o, 0);
    let r = records(&out.join("cases.jsonl"));
    assert_eq!(r[&0]["status"], "converged");
    for k in [1, 2] {
        assert_eq!(r[&k]["status"], "invalid", "{}", r[&k]);
        let e = r[&k]["error"].as_str().unwrap();
        assert!(
            e.contains("#case-") && e.contains("maneuver.duration_s"),
            "{e}"
        );
    }
}

/// Spec errors (an unknown key path, a bad range, a search without `h0`)
/// exit 2 with the spec's file and key before any solve.
#[test]
fn spec_errors_exit_2_naming_the_key() {
    let dir = tmp("spec-errors");
    let bad = [
        (
            json!({ "axes": [{ "key": "maneuver.angle_dge", "values": [1] }] }),
            "axes",
        ),
        (
            json!({ "axes": [{ "key": "maneuver.angle_deg", "range": { "from": 1, "to": 0, "step": 1 } }] }),
            "axes[0].range",
        ),
        (
            json!({ "axes": [{ "key": "maneuver.angle_deg", "values": [] }] }),
            "axes[0].values",
        ),
        (json!({ "axes": [] }), "axes"),
        (
            json!({ "axes": [{ "key": "maneuver.angle_deg", "values": [90] }], "search": { "kind": "shortest-duration", "from_s": 100, "to_s": 9000, "tolerance_s": 10 } }),
            "search",
        ),
        (
            json!({ "axes": [{ "key": "a", "values": [1] }], "combine": "zip", "extra": 1 }),
            "extra",
        ),
        (
            json!({ "axes": [{ "key": "maneuver.angle_deg", "values": [1, 2] }, { "key": "maneuver.duration_s", "values": [1] }], "combine": "zip" }),
            "axes",
        ),
    ];
    for (i, (body, key)) in bad.into_iter().enumerate() {
        let f = spec(&dir, &format!("bad{i}"), body);
        let o = zpm(&[
            "sweep",
            f.to_str().unwrap(),
            "--out",
            dir.join(format!("o{i}")).to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{i}: {err}");
        assert!(
            err.contains(&format!(": {key}")) && err.lines().count() == 1,
            "{i}: {err}"
        );
        assert!(!dir.join(format!("o{i}")).join("cases.jsonl").exists());
    }
}

/// The shortest duration of a 180° yaw of the paper's station with gyros
/// of 962.9 N·m·s: direct solves converge and verify at the answer and one
/// tolerance above it, and find no path one tolerance below the bracket.
#[test]
fn the_shortest_duration_agrees_with_direct_solves() {
    let dir = tmp("search");
    let tolerance = 50.0;
    let f = spec(
        &dir,
        "search",
        json!({
            "base": root().join("problems/yaw180.json").display().to_string(),
            "set": { "cmg.h0_Nms": 962.9 },
            "axes": [{ "key": "environment.gravity_gradient", "values": [false] }],
            "search": { "kind": "shortest-duration", "from_s": 1000, "to_s": 8000, "tolerance_s": tolerance }
        }),
    );
    let out = dir.join("out");
    let o = run_sweep(&f, &out);
    assert_exit(&o, 0);
    let r = &records(&out.join("cases.jsonl"))[&0];
    assert_eq!(r["search"]["outcome"], "found", "{r}");
    let above = r["search"]["feasible_at"].as_f64().unwrap();
    let below = r["search"]["infeasible_at"].as_f64().unwrap();
    assert!(
        above > below && above - below <= tolerance,
        "{above} {below}"
    );
    let solve = |t: f64| {
        let text = std::fs::read_to_string(root().join("problems/yaw180.json")).unwrap();
        let mut v: Value = serde_json::from_str(&text).unwrap();
        v["cmg"]["h0_Nms"] = json!(962.9);
        v["maneuver"]["duration_s"] = json!(t);
        let p = Problem::from_json_str(Path::new("direct.json"), &v.to_string()).unwrap();
        pipeline::run(p, None, false).unwrap().status
    };
    assert_eq!(solve(above), SolveStatus::Converged);
    assert_eq!(solve(above + tolerance), SolveStatus::Converged);
    assert_ne!(solve(below - tolerance), SolveStatus::Converged);
}

/// The paper's 90° yaw with gravity gradient in 6000 and 7000 s: the
/// longer case starts at rest, so the shorter path held at its start is a
/// path of it; the sweep re-solves the longer case from that path when the
/// shorter case's objective is lower, and the longer case ends no more
/// than the 0.1 % of mesh noise above the shorter one, verified.
#[test]
fn a_longer_case_is_re_solved_from_the_shorter_path() {
    let dir = tmp("held");
    let f = spec(
        &dir,
        "held",
        json!({
            "axes": [{ "key": "maneuver.duration_s", "values": [6000, 7000] }],
            "set": { "environment": { "gravity_gradient": true } }
        }),
    );
    let out = dir.join("out");
    let o = run_sweep(&f, &out);
    assert_exit(&o, 0);
    let r = records(&out.join("cases.jsonl"));
    for k in [0, 1] {
        assert_eq!(r[&k]["status"], "converged", "{}", r[&k]);
    }
    let short = r[&0]["objective"].as_f64().unwrap();
    let long = r[&1]["objective"].as_f64().unwrap();
    assert!(long <= short * (1.0 + 1e-3), "{long} against {short}");
    // Whether the multi-start alone found it or the re-solve did, the
    // summary lists no case as beaten.
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(!summary.contains("beats (local optima)"), "{summary}");
    if let Some(s) = r[&1].get("seeded") {
        assert_eq!(s["from"], 0);
        assert!(s["objective_before"].as_f64().unwrap() > long);
        assert!(
            summary.contains("re-solved from a shorter case"),
            "{summary}"
        );
    }
}
