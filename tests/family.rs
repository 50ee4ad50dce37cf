//! Robustness over problem families: seeded random stations and maneuvers
//! that are not in `problems/`: inertias within the triangle inequality
//! (near-degenerate and non-diagonal ones too), random axes, angles
//! 10–180°, durations 1000–12000 s, the gravity gradient on and off, and
//! half of the cases with gyros of `h0` around the analytic bound. Every
//! case must end with a named status; `converged` only with a verified
//! path and finite numbers; never a panic. The default run is 20 cases;
//! the `--ignored` study is 300 and writes `results/family.md`; the
//! `--ignored` `mesh_converged` study re-solves a sample's minimum-peak
//! cases on a tighter mesh.

mod common;
use common::root;

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use serde_json::{Value, json};
use zpm::pipeline::{self, SolveStatus};
use zpm::problem::Problem;

/// splitmix64: a seeded generator with no dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn direction(&mut self) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            );
            let n = v.norm();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }
}

/// Case `k` of the family with seed `seed`: its problem JSON and a short
/// label.
fn case(seed: u64, k: usize) -> (Value, String) {
    let mut r = Rng(seed ^ (k as u64).wrapping_mul(0x2545_f491_4f6c_dd1d));
    // Principal moments 1e6 to 2e7 kg·m², within the triangle inequality.
    // 15 % near-degenerate: two moments within 0.1 %.
    let kind = r.unit();
    let j = loop {
        let mut j = [0; 3].map(|_| 10f64.powf(r.range(6.0, 7.3)));
        if kind < 0.15 {
            j[1] = j[0] * (1.0 + 1e-3 * r.unit());
        }
        let mut s = j;
        s.sort_by(f64::total_cmp);
        if s[2] <= s[0] + s[1] {
            break j;
        }
    };
    let mut label = String::new();
    if kind < 0.15 {
        label += "near-degenerate ";
    }
    let inertia = if kind > 0.7 {
        label += "full-tensor ";
        let rot =
            Rotation3::from_axis_angle(&Unit::new_normalize(r.direction()), r.range(0.0, 0.6));
        let m = rot.matrix() * Matrix3::from_diagonal(&Vector3::from(j)) * rot.matrix().transpose();
        json!([
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]]
        ])
    } else {
        json!(j)
    };
    let axis = match r.next() % 4 {
        0 => json!("roll"),
        1 => json!("pitch"),
        2 => json!("yaw"),
        _ => json!(r.direction().as_slice()),
    };
    let angle = r.range(10.0, 180.0);
    let duration = r.range(1000.0, 12000.0);
    let gg = r.unit() < 0.5;
    let constrained = r.unit() < 0.5;
    let h0_factor = r.range(0.7, 1.5);
    let mut v = json!({
        "name": format!("family-{k}"),
        "description": "robustness family",
        "orbit": { "rate_rad_s": r.range(0.00105, 0.00115) },
        "station": { "inertia_kg_m2": inertia },
        "maneuver": { "axis": axis, "angle_deg": angle, "duration_s": duration },
        "environment": { "gravity_gradient": gg },
        "cmg": { "array": "pyramid5-sgcmg", "k_min": 4.35, "k_max": 4.77 },
        "objective": { "kind": "peak-momentum" }
    });
    label += &format!("axis {axis} {angle:.0}° {duration:.0} s gg {gg}");
    if constrained {
        // h0 around the analytic bound of the case's own column.
        let p = Problem::from_json_str(Path::new("family.json"), &v.to_string()).unwrap();
        let b = zpm::analysis::bounds::compute(&p);
        let bound = if gg {
            b.gravity_gradient.h0_min_nms
        } else {
            b.no_torque.h0_min_nms
        };
        v["cmg"]["h0_Nms"] = json!(bound * h0_factor);
        label += &format!(" h0 {h0_factor:.2}×bound");
    }
    (v, label)
}

/// One case's outcome.
struct Outcome {
    label: String,
    /// The status and whether propagation verified the path.
    status: Result<(SolveStatus, bool), String>,
    constrained: bool,
    /// Torque-free and longer than one orbit: the class the study finds
    /// hardest (the gyroscopic coupling with the orbit rate over several
    /// radians makes the dynamics' curvature large).
    long_torque_free: bool,
    /// What the solve ended with (`None` for a set-up error or a panic).
    detail: Option<Detail>,
}

/// Measured facts of one solve, to tell the causes of failures apart.
struct Detail {
    /// SQP iterations on the last mesh.
    iterations: usize,
    /// Scaled KKT stationarity at the end.
    stationarity: f64,
    /// Time of the dense peak |h| over the duration (0 … 1).
    peak_at: f64,
    /// Spread of the starts' objectives, (max − min)/min.
    start_spread: f64,
    /// Not converged, but the path flies within the `h0` limit
    /// (`Solve::flies_within_limit`): a path exists.
    flies_unconverged: bool,
    /// Not converged and without a limit to fly within, but the verified
    /// path's peak is at the momentum floor (`Solve::peak_at_floor`): the
    /// least peak of any path, proven.
    floor_unconverged: bool,
    /// Steering rounds solved (docs/solver.md §11a).
    steer_rounds: usize,
    /// Where a round was adopted: the first-mesh objective it lowered
    /// the best start's by, relative.
    steered_by: Option<f64>,
}

/// Orbits flown during the maneuver (duration × orbit rate / 2π).
fn orbits(v: &Value) -> f64 {
    let t = v["maneuver"]["duration_s"].as_f64().unwrap_or(0.0);
    let n = v["orbit"]["rate_rad_s"].as_f64().unwrap_or(0.0);
    t * n / std::f64::consts::TAU
}

/// `f` of every item, on two threads (items taken in turn), in the items'
/// order.
fn on_two_threads<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(BTreeMap::new());
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(item) = items.get(i) else {
                        break;
                    };
                    let r = f(item);
                    results.lock().unwrap().insert(i, r);
                }
            });
        }
    });
    results.into_inner().unwrap().into_values().collect()
}

/// Solve cases `0..n` of seed `seed` on two threads (one start thread
/// each), checking every invariant; the outcomes by case.
fn study(seed: u64, n: usize) -> BTreeMap<usize, Outcome> {
    let cases: Vec<usize> = (0..n).collect();
    let outcomes = on_two_threads(&cases, |&k| {
        let (v, label) = case(seed, k);
        let constrained = v["cmg"].get("h0_Nms").is_some();
        let long_torque_free =
            v["environment"]["gravity_gradient"] == json!(false) && orbits(&v) > 1.0;
        let solved =
            std::panic::catch_unwind(|| solve_checked(&v)).unwrap_or_else(|_| Err("panic".into()));
        let (status, detail) = match solved {
            Ok((st, verified, detail)) => (Ok((st, verified)), Some(detail)),
            Err(e) => (Err(e), None),
        };
        Outcome {
            label,
            status,
            constrained,
            long_torque_free,
            detail,
        }
    });
    cases.into_iter().zip(outcomes).collect()
}

/// Solve one case as `zpm solve` does and check its outputs: the status,
/// whether propagation verified the path, and the solve's measured facts.
fn solve_checked(v: &Value) -> Result<(SolveStatus, bool, Detail), String> {
    let p = Problem::from_json_str(Path::new("family.json"), &v.to_string())
        .map_err(|e| e.to_string())?;
    let r = pipeline::run_on(p, None, false, 1).map_err(|e| e.to_string())?;
    if r.status == SolveStatus::Converged {
        assert!(r.verification.passed, "converged without verification: {v}");
        let summary = zpm::report::summary::summary(&r);
        let text = summary.to_string();
        for key in ["peak_momentum_Nms", "objective", "per_gyro_peak_Nms"] {
            assert!(
                summary[key].as_f64().is_some_and(f64::is_finite),
                "{key} in {text}"
            );
        }
        let traj = zpm::report::trajectory_file::trajectory_json(&r);
        for section in ["dense", "states", "controls"] {
            assert!(
                !traj[section].to_string().contains("null"),
                "a NaN in {section} of {v}"
            );
        }
    }
    let floor = r.momentum_floor_nms();
    if r.verification.passed {
        // The floor bounds every path's peak from below (the collocated
        // path meets the end states to the SQP's tolerance).
        assert!(
            r.peak_dense_nms() >= floor * (1.0 - 1e-3),
            "a verified peak {} below the momentum floor {floor}: {v}",
            r.peak_dense_nms()
        );
    }
    if r.status == SolveStatus::BelowMomentumFloor {
        let limit = zpm::ocp::momentum_limit_nms(&r.problem).unwrap_or(f64::NAN);
        assert!(
            floor > limit,
            "below-momentum-floor at {floor} ≤ {limit}: {v}"
        );
    }
    if r.status == SolveStatus::PeakAboveLimit {
        // The evidence: a verified minimum peak above the limit.
        let limit = zpm::ocp::momentum_limit_nms(&r.problem).unwrap_or(f64::INFINITY);
        let p_star = r.plan.optimised_peak_nms().unwrap_or(f64::NAN);
        assert!(r.verification.passed, "peak-above-limit unverified: {v}");
        assert!(
            p_star > limit,
            "peak-above-limit at {p_star} ≤ {limit}: {v}"
        );
    }
    let d = &r.dense;
    let top = (0..d.h_norm_nms.len())
        .max_by(|&a, &b| d.h_norm_nms[a].total_cmp(&d.h_norm_nms[b]))
        .unwrap_or(0);
    let duration = d.t_s.last().copied().unwrap_or(1.0).max(f64::MIN_POSITIVE);
    let objectives: Vec<f64> = r.starts.iter().map(|s| s.objective).collect();
    let lo = objectives.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = objectives.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let detail = Detail {
        iterations: r
            .answer_mesh()
            .map_or(r.plan.solution.iterations, |m| m.iterations),
        stationarity: r.plan.solution.residuals.stationarity,
        peak_at: d.t_s.get(top).copied().unwrap_or(0.0) / duration,
        start_spread: if objectives.len() > 1 {
            (hi - lo) / lo.abs()
        } else {
            0.0
        },
        flies_unconverged: !r.status.is_final() && r.flies_within_limit(),
        floor_unconverged: !r.status.is_final()
            && r.plan.zocp.momentum_limit_nms.is_none()
            && r.peak_at_floor(),
        steer_rounds: r.steering.len(),
        steered_by: r
            .steering
            .iter()
            .filter(|round| round.adopted)
            .filter_map(|round| round.released())
            .map(|rel| rel.objective)
            .fold(None, |a: Option<f64>, j| Some(a.map_or(j, |a| a.min(j))))
            .zip(r.steering.first().and_then(|round| round.released()))
            .map(|(j, first)| 1.0 - j / first.best_objective),
    };
    Ok((r.status, r.verification.passed, detail))
}

/// The study's tally as markdown.
fn report(seed: u64, outcomes: &BTreeMap<usize, Outcome>) -> String {
    let n = outcomes.len();
    let count = |f: &dyn Fn(&Outcome) -> bool| outcomes.values().filter(|o| f(o)).count();
    let is = |o: &Outcome, s: SolveStatus| matches!(o.status, Ok((st, _)) if st == s);
    let converged = count(&|o| is(o, SolveStatus::Converged));
    let infeasible = count(&|o| is(o, SolveStatus::SubproblemInfeasible));
    let above = count(&|o| is(o, SolveStatus::PeakAboveLimit));
    let floored = count(&|o| is(o, SolveStatus::BelowMomentumFloor));
    // A path that answers the question although its SQP did not converge.
    let flies = |o: &Outcome| {
        o.detail
            .as_ref()
            .is_some_and(|d| d.flies_unconverged || d.floor_unconverged)
    };
    let at_floor = count(&|o| o.detail.as_ref().is_some_and(|d| d.floor_unconverged));
    let uncertified = count(&|o| !flies(o) && matches!(o.status, Ok((st, true)) if !st.is_final()));
    let free = count(&|o| !o.constrained);
    let free_ok = count(&|o| !o.constrained && is(o, SolveStatus::Converged));
    let pct = |a: usize, b: usize| 100.0 * a as f64 / b.max(1) as f64;
    let shown = count(&|o| o.detail.as_ref().is_some_and(|d| d.flies_unconverged));
    let definite = converged + infeasible + above + floored + shown + at_floor;
    let command = if committed_study(seed, n) {
        "cargo test --release --test family -- --ignored".to_string()
    } else {
        format!(
            "ZPM_FAMILY_SEED={seed} ZPM_FAMILY_CASES={n} cargo test --release --test family -- --ignored three_hundred"
        )
    };
    let mut s = format!(
        "# Robustness over a problem family\n\nSeed {seed}, {n} cases (generated by `tests/family.rs`: inertias within the triangle inequality, 15 % near-degenerate, 30 % full tensors; random axes; angles 10–180°; durations 1000–12000 s; gravity gradient in half; `h0` = 0.7–1.5 × the analytic bound in half; the default first mesh). Command: `{command}`.\n\n\
         - converged and verified: {converged} of {n} ({:.1} %)\n\
         - minimum-peak cases (no `h0`) converged and verified: {free_ok} of {free} ({:.1} %)\n\
         - `h0`-limited cases proven without a path (a subproblem infeasible): {infeasible}\n\
         - `h0`-limited cases whose minimum peak without the limit (converged and verified) exceeds it: {above}\n\
         - `h0`-limited cases whose limit is below the momentum floor (no path exists within it; docs/model.md §6): {floored}\n\
         - `h0`-limited cases not converged whose path flies within the limit (verified by propagation: a path exists): {shown}\n\
         - minimum-peak cases not converged whose verified peak is at the momentum floor (the least peak of any path, proven; the torque term not converged): {at_floor}\n\
         - a definite answer (converged and verified, an infeasible subproblem, a minimum peak above the limit, a limit below the momentum floor, a verified path within the limit, or a verified peak at the floor): {definite} of {n} ({:.1} %)\n\
         - of the others, a path that propagation verifies although the SQP did not converge (a feasible path, its optimality not certified): {uncertified}\n\
         - panics, solver set-up errors, `converged` without verification, non-finite outputs: none (each would fail the test)\n\n\
         Cases without a definite answer:\n\n",
        pct(converged, n),
        pct(free_ok, free),
        pct(definite, n),
    );
    let steered = count(&|o| o.detail.as_ref().is_some_and(|d| d.steer_rounds > 0));
    let mut gains: Vec<(usize, f64)> = outcomes
        .iter()
        .filter_map(|(k, o)| Some((*k, o.detail.as_ref()?.steered_by?)))
        .collect();
    gains.sort_by(|a, b| b.1.total_cmp(&a.1));
    let list: Vec<String> = gains
        .iter()
        .map(|(k, g)| format!("{k} ({:.1} %)", 100.0 * g))
        .collect();
    s = s.replace(
        "\n\nCases without a definite answer:",
        &format!(
            "\n- steering (docs/solver.md §11a): run on {steered} cases, a lower basin adopted in {}{}\n\nCases without a definite answer:",
            gains.len(),
            if list.is_empty() {
                String::new()
            } else {
                format!(
                    ": cases {} (the first mesh's objective below the best start's)",
                    list.join(", ")
                )
            }
        ),
    );
    let definite = |o: &Outcome| matches!(o.status, Ok((st, _)) if st.is_final()) || flies(o);
    if outcomes.values().all(definite) {
        s.truncate(s.trim_end().len());
        s += " none.\n";
    } else {
        s += "| case | problem | status | path verified | last-mesh SQP iterations | stationarity | peak at t/T | starts' objective spread |\n|---:|---|---|---|---:|---:|---:|---:|\n";
    }
    for (k, o) in outcomes {
        if !definite(o) {
            let (st, v) = match &o.status {
                Ok((st, v)) => (st.as_str().to_string(), if *v { "yes" } else { "no" }),
                Err(e) => (e.clone(), "–"),
            };
            let facts = o
                .detail
                .as_ref()
                .map_or("| – | – | – | –".to_string(), |d| {
                    format!(
                        "| {} | {:.1e} | {:.2} | {:.1e}",
                        d.iterations, d.stationarity, d.peak_at, d.start_spread
                    )
                });
            s += &format!("| {k} | {} | {st} | {v} {facts} |\n", o.label);
        }
    }
    s += &classes(outcomes, &definite, &|o| is(o, SolveStatus::Converged));
    s
}

/// The shares by class: torque-free maneuvers longer than one orbit
/// against the others, and where the failures' peaks sit.
fn classes(
    outcomes: &BTreeMap<usize, Outcome>,
    definite: &dyn Fn(&Outcome) -> bool,
    converged: &dyn Fn(&Outcome) -> bool,
) -> String {
    let of = |long: bool| {
        let class: Vec<&Outcome> = outcomes
            .values()
            .filter(|o| o.long_torque_free == long)
            .collect();
        let n = class.len();
        let c = class.iter().filter(|o| converged(o)).count();
        let d = class.iter().filter(|o| definite(o)).count();
        (n, c, d)
    };
    let pct = |a: usize, b: usize| 100.0 * a as f64 / b.max(1) as f64;
    let (nl, cl, dl) = of(true);
    let (no, co, d_o) = of(false);
    let failures: Vec<&Detail> = outcomes
        .values()
        .filter(|o| !definite(o))
        .filter_map(|o| o.detail.as_ref())
        .collect();
    let at_end = failures.iter().filter(|d| d.peak_at > 0.99).count();
    let mut stat: Vec<f64> = failures.iter().map(|d| d.stationarity).collect();
    stat.sort_by(f64::total_cmp);
    let median = stat.get(stat.len() / 2).copied().unwrap_or(f64::NAN);
    let mut s = String::from("\nBy class (measured on this sample):\n\n");
    s += "| class | cases | converged and verified | definite |\n|---|---:|---:|---:|\n";
    s += &format!(
        "| no gravity gradient, longer than one orbit | {nl} | {cl} ({:.1} %) | {dl} ({:.1} %) |\n",
        pct(cl, nl),
        pct(dl, nl)
    );
    s += &format!(
        "| the others | {no} | {co} ({:.1} %) | {d_o} ({:.1} %) |\n\n",
        pct(co, no),
        pct(d_o, no)
    );
    if failures.is_empty() {
        return s;
    }
    s += &format!(
        "Of the {} cases without a definite answer, {at_end} have their peak |h| at the final \
         time (pinned by the end state: what is left to converge is the torque regulariser); \
         the median final stationarity of the {} is {median:.1e} (tolerance 1e-8).\n",
        failures.len(),
        failures.len()
    );
    s
}

/// Twenty seeded cases: no panic, no solver set-up error, every
/// `converged` verified with finite outputs (checked in the solve), and a
/// named status for every case. The share converged and verified is the
/// study's measurement, not asserted here (see `results/family.md`).
#[test]
fn twenty_random_problems_end_with_honest_statuses() {
    let outcomes = study(20261216, 20);
    let r = report(20261216, &outcomes);
    println!("{r}");
    for (k, o) in &outcomes {
        assert!(o.status.is_ok(), "case {k} ({}): {:?}", o.label, o.status);
    }
}

/// The committed study's seed and size.
const STUDY_SEED: u64 = 1;
const STUDY_CASES: usize = 300;

/// Whether `seed` and `n` cases are the committed study (written to
/// `results/family.md`, with the plain command).
fn committed_study(seed: u64, n: usize) -> bool {
    (seed, n) == (STUDY_SEED, STUDY_CASES)
}

/// The study: 300 cases of seed 1; writes `results/family.md`. Another
/// sample, to measure out of the committed one: `ZPM_FAMILY_SEED` and
/// `ZPM_FAMILY_CASES`, written to `ZPM_FAMILY_OUT` (default `family.md`
/// in the system's temporary directory).
#[test]
#[ignore = "a study of several minutes; cargo test --release --test family -- --ignored"]
fn three_hundred_random_problems() {
    let var = |k: &str| std::env::var(k).ok();
    let seed: u64 = var("ZPM_FAMILY_SEED").map_or(STUDY_SEED, |v| v.parse().unwrap());
    let n: usize = var("ZPM_FAMILY_CASES").map_or(STUDY_CASES, |v| v.parse().unwrap());
    let out = if committed_study(seed, n) {
        root().join("results/family.md")
    } else {
        var("ZPM_FAMILY_OUT").map_or_else(
            || std::env::temp_dir().join("family.md"),
            std::path::PathBuf::from,
        )
    };
    let outcomes = study(seed, n);
    let r = report(seed, &outcomes);
    std::fs::write(out, &r).unwrap();
    println!("{r}");
    for (k, o) in &outcomes {
        assert!(o.status.is_ok(), "case {k} ({}): {:?}", o.label, o.status);
    }
}

/// Mesh convergence out of the shipped files: every minimum-peak case (no
/// `h0`) among cases `0..n` whose default solve converges is re-solved
/// with twice the node budget and half the error tolerance; the verified
/// (dense) peaks must agree to 0.2 % and each solve's peak must hold
/// between the nodes, as `tests/optimum.rs` asks of the problem files.
/// `ZPM_FAMILY_SEED` (default 1) and `ZPM_FAMILY_CASES` (default 40) pick
/// the sample.
#[test]
#[ignore = "a study of a few minutes; cargo test --release --test family -- --ignored mesh_converged"]
fn random_problems_are_mesh_converged() {
    let var = |k: &str| std::env::var(k).ok();
    let seed: u64 = var("ZPM_FAMILY_SEED").map_or(STUDY_SEED, |v| v.parse().unwrap());
    let n: usize = var("ZPM_FAMILY_CASES").map_or(40, |v| v.parse().unwrap());
    let cases: Vec<usize> = (0..n)
        .filter(|&k| case(seed, k).0["cmg"].get("h0_Nms").is_none())
        .collect();
    let rows = on_two_threads(&cases, |&k| {
        let (v, label) = case(seed, k);
        let p = Problem::from_json_str(Path::new("family.json"), &v.to_string()).unwrap();
        let pair = common::default_and_tighter(p, |p| pipeline::run_on(p, None, false, 1).unwrap());
        (k, label, pair)
    });
    let mut worst: f64 = 0.0;
    for (k, label, pair) in &rows {
        match pair {
            Ok((default, tighter)) => {
                let label = format!("case {k} ({label})");
                let change = common::assert_mesh_converged(&label, default, tighter);
                worst = worst.max(change);
                let (a, b) = (default.peak_dense_nms(), tighter.peak_dense_nms());
                println!("{label}: peak {a:.3} against {b:.3} N·m·s, change {change:.1e}");
            }
            Err(status) => println!("case {k} ({label}): default solve {status:?}, not compared"),
        }
    }
    let compared = rows.iter().filter(|r| r.2.is_ok()).count();
    println!(
        "{compared} of {} minimum-peak cases compared, largest peak change {worst:.1e}",
        rows.len()
    );
    assert!(compared > 0, "no case converged to compare");
}

/// Write case `k` of seed `seed` to `ZPM_FAMILY_DUMP` (a debugging aid).
#[test]
#[ignore = "debugging aid"]
fn dump_case() {
    let k: usize = std::env::var("ZPM_FAMILY_CASE").map_or(0, |v| v.parse().unwrap());
    let seed: u64 = std::env::var("ZPM_FAMILY_SEED").map_or(20261216, |v| v.parse().unwrap());
    let (v, _) = case(seed, k);
    let path = std::env::var("ZPM_FAMILY_DUMP").unwrap_or_else(|_| "/tmp/family.json".into());
    std::fs::write(path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

/// A long torque-free case whose SQP and interior-point finish both stall
/// on the flat valley (seed 1, case 235: an 82° yaw over 11650 s, about
/// two orbits): the path kept is the finish's best point, which verifies
/// and holds its peak, within 1e-5 of IPOPT's optimum on the same 80-node
/// mesh (16471.32 N·m·s, `bench/peer/peer_check.py` on this case), where
/// the SQP's own point is 0.1 % above it (16488.39). One start.
#[test]
fn a_stalled_flat_valley_keeps_the_finishs_better_verified_point() {
    let (mut v, _) = case(1, 235);
    v["solver"] = json!({ "starts": 1 });
    let p = Problem::from_json_str(Path::new("family-235.json"), &v.to_string()).unwrap();
    let r = pipeline::run_on(p, None, false, 1).unwrap();
    assert!(r.verification.passed);
    assert!(zpm::pipeline::refine::peak_held(&r));
    let ipopt = 16471.32;
    let objective = r.plan.objective_si();
    assert!(
        (objective - ipopt).abs() / ipopt < 1e-5,
        "{objective} against IPOPT's {ipopt} ({:?})",
        r.status
    );
}

/// A gravity-gradient roll (seed 2, case 67: 42° in 7623 s) whose refined
/// meshes' SQP stalls at KKT residuals of 1e-7 to 5e-6, near a solution:
/// there the finish from the stall's barrier (1e-3) moved the point along
/// the flat valley and ended 300 iterations at stationarity 1e-5 to 5e-5,
/// and the solve reached its 300 s budget; from the hand-over's barrier
/// first (docs/solver.md §6a) it converges. About two minutes on two cores.
#[test]
#[ignore = "about two minutes; cargo test --release --test family -- --ignored a_stall_near"]
fn a_stall_near_a_solution_is_finished_from_the_hand_overs_barrier() {
    let (v, _) = case(2, 67);
    let p = Problem::from_json_str(Path::new("family-67.json"), &v.to_string()).unwrap();
    let r = pipeline::run_on(p, None, false, 2).unwrap();
    assert_eq!(r.status, SolveStatus::Converged);
    assert!(r.verification.passed);
    assert!(zpm::pipeline::refine::peak_held(&r));
    let last = r.mesh_history.last().unwrap();
    assert!(last.max_error <= 1e-6, "{}", last.max_error);
}

/// A long torque-free roll (seed 1, case 7: 19° in 9409 s, 1.7 orbits, a
/// near-degenerate station) whose peak |h| is pinned by the end state, so
/// that the known minimum peak is the analytic torque-free bound itself and
/// only the torque regulariser's flat valley is left to converge. With and
/// without the interior-point finish it converges to the same objective;
/// the valley is so flat in the peak that the SQP alone may end a little
/// above the bound (the torque term makes up the difference), so its peak
/// is held to 1e-3 of it. One start, to keep the default run short.
#[test]
fn a_long_torque_free_maneuver_converges_to_the_known_peak() {
    let (mut v, _) = case(1, 7);
    v["solver"] = json!({ "starts": 1 });
    let solve = |v: &Value| {
        let p = Problem::from_json_str(Path::new("family-7.json"), &v.to_string()).unwrap();
        pipeline::run_on(p, None, false, 1).unwrap()
    };
    let r = solve(&v);
    assert_eq!(r.status, SolveStatus::Converged);
    assert!(r.verification.passed);
    // Per gyro, as the bound is stated.
    let (peak, bound) = (r.per_gyro_peak_nms(), r.bound_nms());
    assert!(
        (peak / bound - 1.0).abs() < 1e-5,
        "peak per gyro {peak} against the bound {bound}"
    );
    v["solver"]["interior_finish"] = json!(false);
    let without = solve(&v);
    assert_eq!(without.status, SolveStatus::Converged);
    let (a, b) = (r.plan.solution.objective, without.plan.solution.objective);
    assert!((a / b - 1.0).abs() < 1e-6, "objectives {a} and {b}");
    let peak = without.per_gyro_peak_nms();
    assert!((peak / bound - 1.0).abs() < 1e-3, "{peak} against {bound}");
}

/// A long torque-free yaw (seed 1, case 276: 35° in 10936 s, 1.8 orbits,
/// a full-tensor station) whose SQP stalls on the first mesh. The analytic
/// torque-free bound is the exact minimum peak here (conservation pins it
/// by the end state). With the peak bounded below by the momentum floor
/// (docs/model.md §6) the stall is near the continuous optimum (error
/// below 1e-4, peak at the bound), not a point of the coarse mesh alone.
/// The refinement goes on past the stall
/// (docs/solver.md §10) to a mesh that meets the error tolerance, where
/// the peak is the bound. One start without the interior-point finish, to
/// keep the default run short (each stalled mesh ends sooner).
#[test]
fn a_stall_on_the_first_mesh_is_refined_to_the_known_peak() {
    let (mut v, _) = case(1, 276);
    v["solver"] = json!({ "starts": 1, "interior_finish": false });
    let p = Problem::from_json_str(Path::new("family-276.json"), &v.to_string()).unwrap();
    let r = pipeline::run_on(p, None, false, 1).unwrap();
    let bound = r.bound_nms();
    let first = &r.mesh_history[0];
    assert_eq!(first.status, SolveStatus::Stalled);
    assert!(first.max_error < 1e-4, "{}", first.max_error);
    assert!(
        first.peak_dense_nms / r.problem.cmg.k_min >= bound * (1.0 - 1e-3),
        "the first mesh's peak {} against the bound {bound}",
        first.peak_dense_nms / r.problem.cmg.k_min
    );
    assert!(r.mesh_history.len() > 1);
    let last = r.mesh_history.last().unwrap();
    assert!(last.max_error <= 1e-6, "{}", last.max_error);
    assert!(r.verification.passed);
    assert!(zpm::pipeline::refine::peak_held(&r));
    let peak = r.per_gyro_peak_nms();
    assert!(
        (peak / bound - 1.0).abs() < 1e-5,
        "peak per gyro {peak} against the bound {bound} ({:?})",
        r.status
    );
}

/// An interrupt that ends a refined mesh's solve before it has a flyable
/// path leaves the path of the mesh before, which flies (docs/solver.md
/// §10), with the interrupt's status; the cut mesh is recorded last. The
/// same case as above: its first mesh (solved before the refinement, so
/// untouched by the interrupt) ends stalled at a flyable point; the second
/// takes about 8 s and the interrupt comes 1 s into the refinement.
#[test]
fn an_interrupt_during_a_mesh_keeps_the_last_flyable_path() {
    let (mut v, _) = case(1, 276);
    v["solver"] = json!({ "starts": 1, "interior_finish": false });
    let p = Problem::from_json_str(Path::new("family-276.json"), &v.to_string()).unwrap();
    let start = zpm::ocp::Start {
        guess: zpm::ocp::GuessKind::SmoothEigenAxis,
        sense: zpm::ocp::Sense::Direct,
    };
    let mut unrefined = p.clone();
    unrefined.refine = false;
    let first = pipeline::run_on(unrefined, None, false, 1).unwrap();
    assert_eq!(first.status, SolveStatus::Stalled);
    assert!(first.verification.passed && zpm::pipeline::refine::peak_held(&first));
    let first_nodes: usize = first.plan.zocp.mesh.nodes.iter().sum();
    let stop = zpm_solver::Interrupt::new();
    let mut settings = zpm::ocp::settings(&p, false);
    settings.interrupt = Some(stop.clone());
    let r = std::thread::scope(|s| {
        s.spawn(|| {
            std::thread::sleep(std::time::Duration::from_secs(1));
            stop.raise();
        });
        zpm::pipeline::refine::refine(&p, first, start, &settings).unwrap()
    });
    assert_eq!(r.status, SolveStatus::Interrupted);
    let [.., cut] = r.mesh_history.as_slice() else {
        panic!("no mesh history");
    };
    assert_eq!(r.mesh_history.len(), 2, "{:?}", r.mesh_history);
    assert_eq!(cut.status, SolveStatus::Interrupted);
    assert!(r.verification.passed);
    assert!(zpm::pipeline::refine::peak_held(&r));
    assert_eq!(r.plan.zocp.mesh.nodes.iter().sum::<usize>(), first_nodes);
    assert_ne!(cut.nodes_per_segment.iter().sum::<usize>(), first_nodes);
    assert_eq!(
        r.answer_mesh()
            .map(|m| m.nodes_per_segment.iter().sum::<usize>()),
        Some(first_nodes)
    );
}

/// One start's outcome in the starts study: its guess and sense, and its
/// objective when its SQP converged on the first mesh.
type StartOutcome = (String, Option<f64>);

/// Two objectives within this relative amount are the same optimum in the
/// starts study (the first mesh's SQP tolerance and the screening's noise
/// are far below it).
const SAME_OPTIMUM_STUDY: f64 = 1e-3;

/// The gravity-gradient starts (`docs/solver.md` §11): the minimum-peak
/// gravity-gradient cases of seeds 1 and 2, each solved on its first mesh
/// from every start; how often the first `k` starts reach the lowest
/// objective of them all, how often the starts other than the early and
/// late turns miss it, and which kind alone reaches it. Writes
/// `results/starts.md`.
#[test]
#[ignore = "solves about 150 cases from every start (ten minutes); cargo test --release --test family -- --ignored gravity_gradient_starts"]
fn gravity_gradient_starts() {
    let cases: Vec<(u64, usize, Value)> = [1_u64, 2]
        .iter()
        .flat_map(|&seed| (0..300).map(move |k| (seed, k, case(seed, k).0)))
        .filter(|(_, _, v)| {
            v["environment"]["gravity_gradient"] == json!(true) && v["cmg"].get("h0_Nms").is_none()
        })
        .collect();
    let outcomes = on_two_threads(&cases, |(_, _, v)| {
        let mut p = Problem::from_json_str(Path::new("family.json"), &v.to_string()).unwrap();
        p.refine = false;
        p.starts = zpm::problem::MAX_STARTS;
        // The study is of the starts alone.
        p.solver.steer = false;
        let r = pipeline::run_on(p, None, false, 1).unwrap();
        r.starts
            .iter()
            .map(|s| {
                let name = format!("{:?} {:?}", s.start.guess, s.start.sense);
                (name, s.status.sqp_converged().then_some(s.objective))
            })
            .collect::<Vec<StartOutcome>>()
    });
    let results: BTreeMap<(u64, usize), Vec<StartOutcome>> = cases
        .iter()
        .map(|(seed, k, _)| (*seed, *k))
        .zip(outcomes)
        .collect();
    let r = starts_report(&results);
    std::fs::write(root().join("results/starts.md"), &r).unwrap();
    println!("{r}");
}

/// The starts study's tally as markdown.
fn starts_report(results: &BTreeMap<(u64, usize), Vec<StartOutcome>>) -> String {
    let lowest = |s: &[StartOutcome]| {
        s.iter()
            .filter_map(|(_, f)| *f)
            .fold(f64::INFINITY, f64::min)
    };
    let reaches = |s: &[StartOutcome], best: f64| {
        s.iter()
            .filter_map(|(_, f)| *f)
            .any(|f| f <= best + SAME_OPTIMUM_STUDY * best.abs())
    };
    let solved: Vec<&Vec<StartOutcome>> =
        results.values().filter(|s| lowest(s).is_finite()).collect();
    let most = solved.iter().map(|s| s.len()).max().unwrap_or(0);
    let mut out = format!(
        "# The gravity-gradient starts\n\n\
         The minimum-peak gravity-gradient cases of the robustness family \
         (`tests/family.rs`, seeds 1 and 2: {} cases), each solved on its first \
         mesh from every start (`solver.starts` {}, no refinement). A start \
         reaches the lowest objective when its SQP converged within {:.0e} \
         (relative) of the lowest of all the starts. Command: `cargo test \
         --release --test family -- --ignored gravity_gradient_starts`.\n\n\
         - cases with at least one converged start: {}\n\n\
         | first k starts | cases where they miss the lowest | of which none of them converged | largest shortfall of the others |\n|---:|---:|---:|---:|\n",
        results.len(),
        zpm::problem::MAX_STARTS,
        SAME_OPTIMUM_STUDY,
        solved.len()
    );
    for k in 1..=most {
        let misses: Vec<f64> = solved
            .iter()
            .filter_map(|s| {
                let best = lowest(s);
                let first = &s[..k.min(s.len())];
                (!reaches(first, best)).then(|| (lowest(first) - best) / best.abs())
            })
            .collect();
        let none = misses.iter().filter(|m| m.is_infinite()).count();
        let worst = misses
            .iter()
            .copied()
            .filter(|m| m.is_finite())
            .fold(f64::NAN, f64::max);
        let worst = if worst.is_nan() {
            "–".into()
        } else {
            format!("{:.1} %", 100.0 * worst)
        };
        out += &format!("| {k} | {} | {none} | {worst} |\n", misses.len());
    }
    let turns =
        |name: &str| name.starts_with("EarlyEigenAxis") || name.starts_with("LateEigenAxis");
    let old_miss = solved
        .iter()
        .filter(|s| {
            let others: Vec<StartOutcome> = s.iter().filter(|(n, _)| !turns(n)).cloned().collect();
            !reaches(&others, lowest(s))
        })
        .count();
    out += &format!(
        "\nWithout the early and late turns the other starts miss the lowest in {old_miss} of {} cases.\n\n\
         | start | reaches the lowest | the only kind that does |\n|---|---:|---:|\n",
        solved.len()
    );
    // The starts in their order (every case of the study has the same list).
    let names: Vec<String> = solved
        .iter()
        .max_by_key(|s| s.len())
        .map(|s| s.iter().map(|(n, _)| n.clone()).collect())
        .unwrap_or_default();
    for name in names {
        let kind = |n: &str| n.split(' ').next().unwrap_or("").to_string();
        let (mut hit, mut only) = (0, 0);
        for s in &solved {
            let best = lowest(s);
            let winners: Vec<&String> = s
                .iter()
                .filter(|(_, f)| f.is_some_and(|f| f <= best + SAME_OPTIMUM_STUDY * best.abs()))
                .map(|(n, _)| n)
                .collect();
            if winners.contains(&&name) {
                hit += 1;
                if winners.iter().all(|w| kind(w) == kind(&name)) {
                    only += 1;
                }
            }
        }
        out += &format!("| {name} | {hit} | {only} |\n");
    }
    out
}
