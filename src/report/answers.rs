//! `zpm bench --answers`: the wall time to the mesh-converged, verified
//! answer of each problem file as `zpm solve` computes it, split into the
//! starts, the steering rounds, the refinement's later meshes and the rest (dense sampling,
//! propagation, output), beside IPOPT's hot solve of the same final mesh
//! when a peer run (`bench/peer/last_run.json`) is given; and the total of
//! `zpm check` over the same files.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use crate::error::ZpmError;
use crate::pipeline::{self, SolveStatus};
use crate::problem::Problem;
use crate::report::audit;

/// One problem's row.
#[derive(Debug, Clone)]
pub struct AnswerRow {
    /// Problem name.
    pub problem: String,
    /// Outcome.
    pub status: SolveStatus,
    /// LG nodes and segments of the final mesh.
    pub mesh: (usize, usize),
    /// Meshes of the refinement.
    pub meshes: usize,
    /// SQP time of every start on the first mesh (s).
    pub starts_s: f64,
    /// SQP time of the steering rounds (s), summed over their solves.
    pub steer_s: f64,
    /// SQP time of the refinement's later meshes (s).
    pub refine_s: f64,
    /// Wall time of the whole `zpm solve` pipeline (s).
    pub total_s: f64,
    /// IPOPT's hot solves of the final mesh (s), if known: from our
    /// solution and from the linear-MRP start.
    pub ipopt_s: Option<IpoptTimes>,
}

/// IPOPT's hot solves of one problem's final mesh: times (s) and where
/// the cold start ended.
#[derive(Debug, Clone, Copy)]
pub struct IpoptTimes {
    /// From zpm's solution (a warm start: IPOPT only confirms it).
    pub from_ours_s: f64,
    /// From the linear-MRP interpolation (a cold start, as ours is).
    pub from_linear_s: f64,
    /// The cold start's objective relative to ours, `(IPOPT − ours)/|ours|`
    /// (dimensionless), if both are known. Why: a cold time that ends in
    /// a higher optimum is the time to another answer, not to ours.
    pub linear_objective_excess: Option<f64>,
}

/// IPOPT's hot times, and where its cold start ended against our
/// objective, by problem name from a peer run's JSON.
///
/// # Errors
/// An unreadable file or invalid JSON.
pub fn peer_times(path: &Path) -> Result<std::collections::BTreeMap<String, IpoptTimes>, ZpmError> {
    let text = crate::problem::read_file(path)?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
        crate::error::InputError::new(path, "(document)", format!("invalid JSON: {e}"))
    })?;
    let mut out = std::collections::BTreeMap::new();
    for p in v["problems"].as_array().into_iter().flatten() {
        let time = |start: &str| p["ipopt"][start]["hot_time_s"].as_f64();
        if let (Some(name), Some(from_ours_s), Some(from_linear_s)) = (
            p["problem"].as_str(),
            time("zpm_start"),
            time("linear_mrp_start"),
        ) {
            let ours = p["ours"]["objective_Nms"].as_f64();
            let cold = p["ipopt"]["linear_mrp_start"]["objective_Nms"].as_f64();
            let linear_objective_excess = match (ours, cold) {
                (Some(o), Some(c)) if o != 0.0 => Some((c - o) / o.abs()),
                _ => None,
            };
            let t = IpoptTimes {
                from_ours_s,
                from_linear_s,
                linear_objective_excess,
            };
            out.insert(name.to_string(), t);
        }
    }
    Ok(out)
}

/// Measure every problem of `problems` once, in order.
pub fn measure(
    problems: &[Problem],
    peer: &std::collections::BTreeMap<String, IpoptTimes>,
) -> Result<Vec<AnswerRow>, ZpmError> {
    let mut rows = Vec::new();
    for p in problems {
        let clock = Instant::now();
        let r = pipeline::run(p.clone(), None, false)?;
        let total_s = clock.elapsed().as_secs_f64();
        let starts_s: f64 = r.starts.iter().map(|s| s.time_s).sum();
        // `+ 0.0`: an empty sum is −0.0.
        let refine_s = r.mesh_history.iter().skip(1).map(|m| m.time_s).sum::<f64>() + 0.0;
        let mesh = &r.plan.zocp.mesh;
        rows.push(AnswerRow {
            problem: p.name.clone(),
            status: r.status,
            mesh: (mesh.total_nodes(), mesh.nodes.len()),
            meshes: r.mesh_history.len(),
            starts_s,
            steer_s: pipeline::steer::time_s(&r.steering),
            refine_s,
            total_s,
            ipopt_s: peer.get(&p.name).copied(),
        });
        eprintln!("{}: {:.2} s", p.name, total_s);
    }
    Ok(rows)
}

/// The wall time of `zpm check` (the audit, with its confirmation solves)
/// over `problems` (s).
pub fn check_total(problems: &[Problem]) -> Result<f64, ZpmError> {
    let clock = Instant::now();
    for p in problems {
        audit::audit(p)?;
    }
    Ok(clock.elapsed().as_secs_f64())
}

/// A relative excess as a signed percentage, `0.00 %` where it rounds to
/// zero (no `-0.00`).
fn percent_above(excess: f64) -> String {
    let pct = 100.0 * excess;
    if pct.abs() < 0.005 {
        "0.00 %".into()
    } else {
        format!("{pct:+.2} %")
    }
}

/// The rows as a markdown table, with totals.
pub fn table(rows: &[AnswerRow]) -> String {
    let mut s = String::from(
        "| problem | status | N × K (meshes) | starts (s, summed) | steering (s, summed) | refinement (s) | total (s) | IPOPT hot from ours / from linear MRP (s) | IPOPT from linear MRP: objective above ours | total / IPOPT from linear MRP |\n\
         |---|---|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    let (mut total, mut starts, mut steer, mut refine) = (0.0, 0.0, 0.0, 0.0);
    for r in rows {
        total += r.total_s;
        starts += r.starts_s;
        steer += r.steer_s;
        refine += r.refine_s;
        let _ = writeln!(
            s,
            "| {} | {} | {} × {} ({}) | {:.2} | {:.2} | {:.2} | {:.2} | {} | {} | {} |",
            r.problem,
            r.status,
            r.mesh.0,
            r.mesh.1,
            r.meshes,
            r.starts_s,
            r.steer_s,
            r.refine_s,
            r.total_s,
            r.ipopt_s.map_or("–".into(), |t| format!(
                "{:.3} / {:.3}",
                t.from_ours_s, t.from_linear_s
            )),
            r.ipopt_s
                .and_then(|t| t.linear_objective_excess)
                .map_or("–".into(), percent_above),
            r.ipopt_s.map_or("–".into(), |t| format!(
                "{:.2}",
                r.total_s / t.from_linear_s
            )),
        );
    }
    let _ = writeln!(
        s,
        "| **all** | | | {starts:.2} | {steer:.2} | {refine:.2} | {total:.2} | | | |"
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A peer run's cold start that ends 25 % above our objective is
    /// reported as +25.00 %, one within 5e-5 as 0.00 %, and a file without
    /// its objective as "–".
    #[test]
    fn the_cold_start_excess_is_relative_to_our_objective() {
        let dir = std::env::temp_dir().join(format!("zpm-answers-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("peer.json");
        let run = r#"{"problems": [
            {"problem": "a", "ours": {"objective_Nms": 100.0},
             "ipopt": {"zpm_start": {"hot_time_s": 0.5},
                       "linear_mrp_start": {"hot_time_s": 1.0, "objective_Nms": 125.0}}},
            {"problem": "b", "ours": {},
             "ipopt": {"zpm_start": {"hot_time_s": 0.5},
                       "linear_mrp_start": {"hot_time_s": 2.0}}}]}"#;
        std::fs::write(&file, run).unwrap();
        let peer = peer_times(&file).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        let excess = peer["a"].linear_objective_excess.unwrap();
        assert!((excess - 0.25).abs() < 1e-12, "{excess}");
        assert!(peer["b"].linear_objective_excess.is_none());
        let row = |name: &str| AnswerRow {
            problem: name.into(),
            status: SolveStatus::Converged,
            mesh: (40, 8),
            meshes: 1,
            starts_s: 1.0,
            steer_s: 0.0,
            refine_s: 0.0,
            total_s: 1.0,
            ipopt_s: peer.get(name).copied(),
        };
        let t = table(&[row("a"), row("b")]);
        assert!(t.contains("| 0.500 / 1.000 | +25.00 % | 1.00 |"), "{t}");
        assert!(t.contains("| 0.500 / 2.000 | – | 0.50 |"), "{t}");
        assert_eq!(percent_above(-1e-7), "0.00 %");
        assert_eq!(percent_above(-0.01), "-1.00 %");
    }
}
