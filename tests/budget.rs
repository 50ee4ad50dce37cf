//! Every solve ends: values outside the documented ranges are refused at
//! once with exit 2 and the key path; legal but unusual ones solve (with a
//! warning) to an honest status; a time budget ends a solve with
//! `time-limit`; Ctrl-C ends it with exit 130 and whole output files.

mod common;
use common::{root, zpm};

use std::path::PathBuf;
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("zpm-budget-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `problems/yaw90.json` with `section.key` set to `value`, written in `dir`.
fn yaw90_with(
    dir: &std::path::Path,
    section: &str,
    key: &str,
    value: serde_json::Value,
) -> PathBuf {
    let text = std::fs::read_to_string(root().join("problems/yaw90.json")).unwrap();
    let mut spec: serde_json::Value = serde_json::from_str(&text).unwrap();
    spec[section][key] = value;
    let f = dir.join(format!("{section}_{key}.json"));
    std::fs::write(&f, spec.to_string()).unwrap();
    f
}

/// The rows of the issue: each ends within 30 s with exit 2 naming the
/// key, and writes nothing.
#[test]
fn implausible_values_are_refused_at_once() {
    let dir = tmp("refused");
    let cases = [
        ("orbit", "rate_rad_s", serde_json::json!(1e308)),
        ("maneuver", "duration_s", serde_json::json!(1e308)),
        ("maneuver", "duration_s", serde_json::json!(1e6)),
        ("orbit", "rate_rad_s", serde_json::json!(1e-9)),
        ("orbit", "altitude_km", serde_json::json!(-5.0)),
        (
            "station",
            "inertia_kg_m2",
            serde_json::json!([1e-9, 1e-9, 1e-9]),
        ),
        ("solver", "max_iterations", serde_json::json!(1_000_000)),
        ("solver", "time_limit_s", serde_json::json!(1e9)),
        ("cmg", "h0_Nms", serde_json::json!(1e20)),
    ];
    for (section, key, value) in cases {
        let mut f = yaw90_with(&dir, section, key, value.clone());
        if key == "altitude_km" {
            // Exactly one of rate and altitude.
            let mut spec: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
            spec["orbit"] = serde_json::json!({ "altitude_km": -5.0 });
            f = dir.join("altitude.json");
            std::fs::write(&f, spec.to_string()).unwrap();
        }
        let out_dir = dir.join("out");
        let start = Instant::now();
        let out = zpm(&[
            "solve",
            f.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        let took = start.elapsed();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{section}.{key} = {value}: {err}"
        );
        assert!(err.contains(&format!("{section}.{key}")), "{err}");
        assert_eq!(err.lines().count(), 1, "one line: {err}");
        assert!(took < Duration::from_secs(30), "{took:?}");
        assert!(!out_dir.exists(), "{section}.{key}: output written");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Legal but unusual: 48 orbits at 0.05 rad/s (a warning each for the
/// rate and the duration) and a uniformly huge station solve to an honest
/// non-convergence, exit 1 (the huge one once hung in an SVD of its
/// overflowed transition matrix).
#[test]
fn unusual_values_solve_to_an_honest_status() {
    let dir = tmp("unusual");
    let fast = yaw90_with(&dir, "orbit", "rate_rad_s", serde_json::json!(0.05));
    let huge = yaw90_with(
        &dir,
        "station",
        "inertia_kg_m2",
        serde_json::json!([1e300, 1e300, 1.5e300]),
    );
    for f in [fast, huge] {
        let out_dir = dir.join("out");
        // A minute is enough to show the status is honest; the 47.7-orbit
        // case would otherwise run for most of the default 300 s budget.
        let out = zpm(&[
            "solve",
            f.to_str().unwrap(),
            "--json",
            "--time-limit",
            "60",
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        assert_eq!(
            out.status.code(),
            Some(1),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(String::from_utf8_lossy(&out.stderr).contains("warning"));
        let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_ne!(s["status"], "converged", "{}", f.display());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A one-second budget on a solve that needs more: status `time-limit`,
/// exit 1, and the trajectory file does not claim convergence.
#[test]
fn a_time_budget_ends_the_solve() {
    let dir = tmp("budget");
    let out_dir = dir.join("out");
    let start = Instant::now();
    let out = zpm(&[
        "solve",
        "problems/iss/iss_psopt_case2_free.json",
        "--time-limit",
        "1",
        "--json",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    let took = start.elapsed();
    assert_eq!(out.status.code(), Some(1));
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["status"], "time-limit", "{s}");
    assert!(s["solver"]["residuals"]["feasibility"].is_number());
    assert!(took < Duration::from_secs(20), "{took:?}");
    if let Ok(text) = std::fs::read_to_string(out_dir.join("trajectory.json")) {
        let t: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(t["status"], "time-limit");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A budget spent before the first SQP iteration still lets the reported
/// path be propagated to its end: the status is the budget's, and the
/// verification says whether the path flies instead of "stopped".
#[test]
fn a_spent_budget_does_not_stop_the_propagation() {
    let dir = tmp("budget-propagation");
    let out_dir = dir.join("out");
    let out = zpm(&[
        "solve",
        "problems/yaw90.json",
        "--time-limit",
        "0.001",
        "--json",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["status"], "time-limit", "{s}");
    let v = &s["verification"];
    assert!(v["failure"].is_null(), "{v}");
    assert!(v["steps"].as_u64().is_some_and(|n| n > 0), "{v}");
    assert!(v["final_attitude_error"].is_number(), "{v}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The summary's first line names the solve's status, not the last SQP's:
/// a budget can end the solve between meshes, after one that converged.
#[test]
fn a_time_budget_is_named_in_the_summary() {
    let dir = tmp("budget-text");
    let out_dir = dir.join("out");
    let out = zpm(&[
        "solve",
        "problems/iss/iss_psopt_case2_free.json",
        "--time-limit",
        "1",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8_lossy(&out.stdout);
    let first = text.lines().next().unwrap_or_default();
    assert!(
        first.starts_with("iss_psopt_case2_free: did NOT converge (time-limit"),
        "{first}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// SIGINT while solving: exit 130, and every output file there is whole
/// (parses), none half-written.
#[test]
#[cfg(unix)]
fn an_interrupt_ends_the_solve_with_whole_files() {
    let dir = tmp("sigint");
    let out_dir = dir.join("out");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_zpm"))
        .current_dir(root())
        .args([
            "solve",
            "problems/iss/iss_psopt_case2_free.json",
            "--out",
            out_dir.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let kill = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "did not stop");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(status.code(), Some(130));
    if let Ok(text) = std::fs::read_to_string(out_dir.join("trajectory.json")) {
        let t: serde_json::Value = serde_json::from_str(&text).expect("a whole file");
        assert_eq!(t["status"], "interrupted");
    }
    for entry in std::fs::read_dir(&out_dir).into_iter().flatten().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        assert!(
            !name.ends_with(".tmp") && !name.contains("partial"),
            "{name}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Deterministic numbers in [0, 1) (splitmix64).
fn unit(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// Every number of `v`, with probability `share`, scaled by
/// 10^U(−decades/2, decades/2) (its sign flipped with probability 0.05):
/// the schema stays valid, the magnitudes span `decades` decades.
fn scale_numbers(v: &mut serde_json::Value, state: &mut u64, (share, decades): (f64, f64)) {
    match v {
        serde_json::Value::Number(n) if unit(state) < share => {
            let x = n.as_f64().unwrap_or(1.0);
            let mut y = x * 10f64.powf(decades * (unit(state) - 0.5));
            if unit(state) < 0.05 {
                y = -y;
            }
            // Integer keys (node counts, iterations) stay integers.
            *v = if n.is_u64() || n.is_i64() {
                serde_json::json!(y.round().clamp(-9e15, 9e15) as i64)
            } else {
                serde_json::json!(y)
            };
        }
        serde_json::Value::Array(a) => a
            .iter_mut()
            .for_each(|x| scale_numbers(x, state, (share, decades))),
        serde_json::Value::Object(m) => m
            .values_mut()
            .for_each(|x| scale_numbers(x, state, (share, decades))),
        _ => {}
    }
}

/// The study of valid-schema files: 300 seeded mutations of the shipped
/// problems, each through `zpm solve --time-limit 20`, in three equal
/// groups: a few numbers (5 %) over 24 decades, many (30 %) within a
/// factor of 10 (most of these pass validation and reach the solver), many
/// over 24 decades. Every one ends within its budget (plus the time to
/// write its files) with exit 0, 1 or 2. Prints the tally per group.
#[test]
#[ignore = "a study of several minutes: cargo test --release --test budget -- --ignored"]
fn valid_schema_mutations_end_within_their_budget() {
    let dir = tmp("valid-schema");
    let seeds: Vec<serde_json::Value> = ["yaw90", "yaw90_gg", "roll180_gg", "iss/iss_psopt_case2"]
        .iter()
        .map(|n| {
            let text = std::fs::read_to_string(root().join(format!("problems/{n}.json"))).unwrap();
            serde_json::from_str(&text).unwrap()
        })
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let groups = [(0.05, 24.0), (0.3, 2.0), (0.3, 24.0)];
    let tally = std::sync::Mutex::new(std::collections::BTreeMap::<(usize, i32), usize>::new());
    let slowest = std::sync::Mutex::new(0.0f64);
    let cases = 300;
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if k >= cases {
                        break;
                    }
                    let mut state = 0x5eed ^ ((k as u64) << 17);
                    let mut v = seeds[k % seeds.len()].clone();
                    let group = k % groups.len();
                    scale_numbers(&mut v, &mut state, groups[group]);
                    let f = dir.join(format!("case{k}.json"));
                    std::fs::write(&f, v.to_string()).unwrap();
                    let clock = Instant::now();
                    let o = zpm(&[
                        "solve",
                        f.to_str().unwrap(),
                        "--time-limit",
                        "20",
                        "--quiet",
                        "--out",
                        dir.join(format!("out{k}")).to_str().unwrap(),
                    ]);
                    let t = clock.elapsed().as_secs_f64();
                    let code = o.status.code().unwrap_or(-1);
                    assert!(
                        matches!(code, 0..=2),
                        "case {k}: exit {code}: {}",
                        String::from_utf8_lossy(&o.stderr)
                    );
                    assert!(t < 30.0, "case {k}: {t:.1} s for a 20 s budget");
                    *tally.lock().unwrap().entry((group, code)).or_default() += 1;
                    let mut w = slowest.lock().unwrap();
                    *w = w.max(t);
                }
            });
        }
    });
    println!(
        "valid-schema mutations: {cases} cases, (group, exit code): count {:?}, slowest {:.1} s",
        tally.into_inner().unwrap(),
        slowest.into_inner().unwrap()
    );
}
