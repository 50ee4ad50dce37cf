//! Cases a shorter case beats: where a sweep varies `maneuver.duration_s`
//! and a case starts at rest in the dynamics (its initial state an
//! equilibrium with zero CMG torque, the dynamics autonomous), a shorter
//! case with the same other values whose objective is lower proves the
//! longer case's optimum only local. Why: the shorter path, held at its
//! start for the difference in time, is a path of the longer case with
//! the same peak and the same torque energy (zero torque while held), so
//! the longer case's global optimum is at most the shorter one's. A
//! finished sweep re-solves each such case from that held path
//! ([`reseed`]) and keeps the result where it is lower.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use zpm_solver::Guess;

use crate::model;
use crate::ocp::{self, Start, Units};
use crate::pipeline::{self, Solve, SolveStatus};
use crate::problem::{ObjectiveKind, Problem};
use crate::sweep::{CaseRecord, SweepSpec};

/// The duration key of a sweep axis.
pub const DURATION_KEY: &str = "maneuver.duration_s";

/// Largest nondimensional state rate (`ẋ̄`, units of docs/model.md) of an
/// initial state that counts as at rest: round-off of the rotation and
/// gravity-gradient terms, far below any rate a maneuver produces.
pub const REST_RATE: f64 = 1e-9;

/// A shorter case beats a longer one when its objective is lower by more
/// than this share: the refinement leaves mesh-converged optima of the
/// same basin this far apart (its convergence test allows 0.2 % in peak).
pub const SAME_OBJECTIVE: f64 = 1e-3;

/// A case a shorter one beats.
#[derive(Debug, Clone, PartialEq)]
pub struct Beaten {
    /// The longer case.
    pub case: usize,
    /// Its duration (s).
    pub duration_s: f64,
    /// Its objective (SI).
    pub objective: f64,
    /// The shorter case with the lowest objective below it.
    pub by: usize,
    /// Its duration (s).
    pub by_duration_s: f64,
    /// Its objective (SI).
    pub by_objective: f64,
}

/// Whether `p`'s initial state is at rest: no time-varying torque, an
/// objective that a held state adds nothing to, and `ẋ = 0` at the initial
/// state with zero CMG torque.
pub fn starts_at_rest(p: &Problem) -> bool {
    if p.aero.is_some() || p.objective == ObjectiveKind::MomentumEnergy {
        return false;
    }
    let units = Units::of(p);
    let m = p.station_model().nondimensional(units.j_ref_kg_m2);
    let x = ocp::initial_state(p, &units);
    let xdot = model::state_derivative(&m, 0.0, &x, &nalgebra::Vector3::zeros());
    xdot.amax() <= REST_RATE
}

/// The converged cases of `records` that a shorter converged case with the
/// same other values beats (see the module doc), longest first within a
/// group; empty when `spec` does not vary the duration.
pub fn beaten(spec: &SweepSpec, records: &BTreeMap<usize, CaseRecord>) -> Vec<Beaten> {
    if !spec.axes.iter().any(|a| a.key == DURATION_KEY) {
        return Vec::new();
    }
    // The converged cases by their other values.
    let mut groups: BTreeMap<String, Vec<(f64, f64, usize)>> = BTreeMap::new();
    for r in records.values().filter(|r| r.converged()) {
        let (Some(t), Some(j)) = (
            r.values
                .get(DURATION_KEY)
                .and_then(serde_json::Value::as_f64),
            r.objective,
        ) else {
            continue;
        };
        let mut others = r.values.clone();
        if let Some(o) = others.as_object_mut() {
            o.remove(DURATION_KEY);
        }
        groups
            .entry(others.to_string())
            .or_default()
            .push((t, j, r.case));
    }
    let mut out = Vec::new();
    for cases in groups.values() {
        for &(t, j, case) in cases {
            let Some(&(bt, bj, by)) = cases
                .iter()
                .filter(|(ts, _, _)| *ts < t)
                .min_by(|a, b| a.1.total_cmp(&b.1))
            else {
                continue;
            };
            if bj >= j - SAME_OBJECTIVE * j.abs() {
                continue;
            }
            let at_rest = spec
                .case_problem(&spec.case(case))
                .is_ok_and(|p| starts_at_rest(&p));
            if at_rest {
                out.push(Beaten {
                    case,
                    duration_s: t,
                    objective: j,
                    by,
                    by_duration_s: bt,
                    by_objective: bj,
                });
            }
        }
    }
    out.sort_by_key(|b| b.case);
    out
}

/// How a case was re-solved from a shorter case's held path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Seeded {
    /// The shorter case.
    pub from: usize,
    /// The case's objective before (SI).
    pub objective_before: f64,
}

/// The guess for a maneuver `extra_s` seconds longer than `short`'s: its
/// initial state held with zero control for `extra_s`, then its path; the
/// start (for its sense) the refinement continued from.
pub fn held_guess(short: &Solve, extra_s: f64) -> Option<(Start, Guess)> {
    let start = short.starts.iter().find(|s| s.chosen).map(|s| s.start)?;
    let shift = extra_s / short.plan.zocp.units.time_s();
    let a = short.plan.solution.as_guess()?;
    let x0 = (a.state)(0.0);
    let nu = (a.control)(0.0).len();
    let Guess {
        state,
        control,
        params,
    } = a;
    let guess = Guess {
        state: Box::new(move |t| {
            if t < shift {
                x0.clone()
            } else {
                state(t - shift)
            }
        }),
        control: Box::new(move |t| {
            if t < shift {
                vec![0.0; nu]
            } else {
                control(t - shift)
            }
        }),
        params,
    };
    Some((start, guess))
}

/// Re-solve every case of `records` that a shorter case beats ([`beaten`])
/// from that case's held path ([`held_guess`]; the shorter case solved
/// again as the sweep solved it, `solve`), and replace its record where
/// the re-solve converges to a lower objective. Returns the replaced
/// records with their solves. A case whose re-solve fails keeps its
/// record (and stays listed as beaten).
pub fn reseed(
    spec: &SweepSpec,
    records: &BTreeMap<usize, CaseRecord>,
    solve: &dyn Fn(Problem) -> Option<Solve>,
) -> Vec<(CaseRecord, Solve)> {
    let mut shorter: BTreeMap<usize, Option<Solve>> = BTreeMap::new();
    let mut out = Vec::new();
    for b in beaten(spec, records) {
        let short = shorter.entry(b.by).or_insert_with(|| {
            let p = spec.case_problem(&spec.case(b.by)).ok()?;
            solve(p).filter(|r| r.status == SolveStatus::Converged)
        });
        let Some((start, guess)) = short
            .as_ref()
            .and_then(|s| held_guess(s, b.duration_s - b.by_duration_s))
        else {
            continue;
        };
        let Ok(p) = spec.case_problem(&spec.case(b.case)) else {
            continue;
        };
        let Ok(r) = pipeline::run_seeded(p, start, guess) else {
            continue;
        };
        if r.status == SolveStatus::Converged && r.plan.objective_si() < b.objective {
            let mut rec = CaseRecord::solved(&spec.case(b.case), &r);
            rec.seeded = Some(Seeded {
                from: b.by,
                objective_before: b.objective,
            });
            out.push((rec, r));
        }
    }
    out
}

/// The summary's section on the re-solved cases of `records` and on
/// `beaten` (empty when there is neither).
pub fn section(records: &BTreeMap<usize, CaseRecord>, beaten: &[Beaten]) -> String {
    let seeded: Vec<(&CaseRecord, &Seeded)> = records
        .values()
        .filter_map(|r| Some((r, r.seeded.as_ref()?)))
        .collect();
    let mut s = String::new();
    if !seeded.is_empty() {
        s += "## Cases re-solved from a shorter case's path\n\n\
              Each case below starts at rest (its initial state an equilibrium with zero CMG \
              torque), and a shorter case with the same other values had reached a lower \
              objective: that path, held at its start for the difference in time, is a path of \
              this case with the same objective. The case was solved again from it (its mesh \
              refined and verified as any case's) and its row is that solve's.\n\n\
              | case | objective before | from case | objective now |\n|---:|---:|---:|---:|\n";
        for (r, sd) in seeded {
            s += &format!(
                "| {} | {:.2} | {} | {} |\n",
                r.case,
                sd.objective_before,
                sd.from,
                r.objective
                    .map_or_else(|| "–".into(), |j| format!("{j:.2}"))
            );
        }
        s += "\n";
    }
    if beaten.is_empty() {
        return s;
    }
    s += &format!(
        "## Cases a shorter case beats (local optima)\n\n\
         Each case below starts at rest, and a shorter case with the same other values \
         reached an objective more than {:.1} % lower: that path, held at its start for the \
         difference in time, is a path of the longer case with the same peak and torque energy, \
         so the longer case's optimum below is only local, and its peak an upper estimate of \
         what the maneuver needs (its re-solve from that path did not converge lower).\n\n\
         | case | duration (s) | objective | beaten by case | its duration (s) | its objective |\n\
         |---:|---:|---:|---:|---:|---:|\n",
        100.0 * SAME_OBJECTIVE
    );
    for b in beaten {
        s += &format!(
            "| {} | {} | {:.2} | {} | {} | {:.2} |\n",
            b.case, b.duration_s, b.objective, b.by, b.by_duration_s, b.by_objective
        );
    }
    s + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::SolveStatus;
    use crate::sweep::{CaseFailure, CaseStatus};
    use std::path::Path;

    fn base() -> serde_json::Value {
        serde_json::json!({
            "orbit": {"rate_rad_s": 0.0011},
            "station": {"inertia_kg_m2": [3e6, 5e6, 8e6]},
            "maneuver": {"axis": "yaw", "angle_deg": 90, "duration_s": 6000},
            "environment": {"gravity_gradient": true}
        })
    }

    fn problem(v: &serde_json::Value) -> Problem {
        Problem::from_json_str(Path::new("t.json"), &v.to_string()).expect("a valid problem")
    }

    #[test]
    fn the_lvlh_hold_is_at_rest_and_a_torque_or_a_spin_is_not() {
        assert!(starts_at_rest(&problem(&base())));
        let mut pushed = base();
        pushed["environment"]["disturbance_torque_Nm"] = serde_json::json!([0.0, 0.1, 0.0]);
        assert!(!starts_at_rest(&problem(&pushed)));
        let mut spinning = base();
        spinning["maneuver"]["initial_momentum_Nms"] = serde_json::json!([100.0, 0.0, 0.0]);
        assert!(!starts_at_rest(&problem(&spinning)));
        // Momentum along the orbit normal: `ω × h = 0`, still at rest.
        let mut pitch = base();
        pitch["maneuver"]["initial_momentum_Nms"] = serde_json::json!([0.0, 100.0, 0.0]);
        assert!(starts_at_rest(&problem(&pitch)));
    }

    #[test]
    fn a_longer_case_above_a_shorter_one_is_beaten() {
        let spec = SweepSpec::from_json_str(
            Path::new("s.json"),
            &serde_json::json!({
                "name": "d",
                "base_problem": base(),
                "axes": [{"key": DURATION_KEY, "values": [5000, 6000, 7000]}]
            })
            .to_string(),
        )
        .expect("a valid sweep");
        let objectives = [900.0, 750.0, 925.0];
        let records: BTreeMap<usize, CaseRecord> = spec
            .cases()
            .iter()
            .zip(objectives)
            .map(|(c, j)| {
                let mut r = CaseRecord::failed(c, CaseFailure::Invalid, String::new());
                r.status = CaseStatus::Solve(SolveStatus::Converged);
                r.objective = Some(j);
                (c.index, r)
            })
            .collect();
        let b = beaten(&spec, &records);
        assert_eq!(b.len(), 1, "{b:?}");
        assert_eq!((b[0].case, b[0].by), (2, 1));
        assert!(section(&records, &b).contains("| 2 | 7000 | 925.00 | 1 | 6000 | 750.00 |"));
    }
}
