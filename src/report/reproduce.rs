//! `zpm reproduce`: regenerate `results/` from `problems/` — Table 2, the
//! Fig. 4/5 paths, the audit of the bounds against verified optima, the
//! mesh-convergence and gravity-gradient studies, and `REPORT.md`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;
use zpm_solver::Mesh;

use crate::analysis::table2;
use crate::error::ZpmError;
use crate::ocp::GuessKind;
use crate::pipeline::{self, Solve, SolveStatus};
use crate::problem::Problem;
use crate::report::audit::{self, AuditRow};
use crate::report::output::write_atomic;
use crate::report::summary;

/// The paper's Fig. 4/5 peaks (N·m·s) and per-gyro values, for comparison only.
pub const PAPER_FIG4: (f64, f64) = (2199.8, 505.7);
/// See [`PAPER_FIG4`].
pub const PAPER_FIG5: (f64, f64) = (2094.5, 481.5);

/// Node counts of the mesh-convergence study (five per segment).
pub const STUDY_NODES: [usize; 5] = [20, 30, 40, 60, 80];

/// Node counts of the every-problem convergence check (five per segment).
pub const CHECK_NODES: [usize; 3] = [20, 40, 80];

/// One solve in a study.
#[derive(Debug, Clone, Serialize)]
pub struct StudyRow {
    /// Problem.
    pub problem: String,
    /// Initial guess.
    pub guess: GuessKind,
    /// Total nodes.
    pub nodes: usize,
    /// Segments.
    pub segments: usize,
    /// Outcome.
    pub status: SolveStatus,
    /// Objective (SI).
    pub objective: f64,
    /// Dense peak (N·m·s).
    #[serde(rename = "peak_Nms")]
    pub peak_nms: f64,
    /// Node peak (N·m·s).
    #[serde(rename = "peak_nodes_Nms")]
    pub peak_nodes_nms: f64,
    /// Propagated peak (N·m·s).
    #[serde(rename = "propagated_peak_Nms")]
    pub propagated_peak_nms: f64,
    /// Final MRP error of the propagation.
    pub final_attitude_error: f64,
    /// Final rate error of the propagation (rad/s).
    pub final_rate_error_rad_s: f64,
    /// SQP iterations.
    pub iterations: usize,
}

impl StudyRow {
    /// From a report.
    pub fn of(r: &Solve, guess: GuessKind) -> Self {
        Self {
            problem: r.problem.name.clone(),
            guess,
            nodes: r.plan.zocp.mesh.total_nodes(),
            segments: r.plan.zocp.mesh.nodes.len(),
            status: r.status,
            objective: r.plan.objective_si(),
            peak_nms: r.peak_dense_nms(),
            peak_nodes_nms: r.plan.peak_nodes_nms(),
            propagated_peak_nms: r.verification.propagated_peak_momentum_nms,
            final_attitude_error: r.verification.final_attitude_error,
            final_rate_error_rad_s: r.verification.final_rate_error_rad_s,
            iterations: r.plan.solution.iterations,
        }
    }
}

/// Mesh-convergence study of one problem (five nodes per segment).
///
/// # Errors
/// A [`ZpmError::Solver`] when the solver refuses a solve's set-up.
pub fn convergence(p: &Problem, nodes: &[usize]) -> Result<Vec<StudyRow>, ZpmError> {
    nodes
        .iter()
        .map(|&n| {
            let r = pipeline::run_with_guess(
                p,
                Some(Mesh::equal_segments(crate::problem::split_nodes(
                    n,
                    n.div_ceil(5),
                ))),
                GuessKind::SmoothEigenAxis,
                false,
            )?;
            Ok(StudyRow::of(&r, GuessKind::SmoothEigenAxis))
        })
        .collect()
}

/// Several initial guesses on several meshes.
///
/// # Errors
/// As [`convergence`].
pub fn guess_study(p: &Problem, nodes: &[usize]) -> Result<Vec<StudyRow>, ZpmError> {
    let mut rows = Vec::new();
    for &n in nodes {
        for kind in GuessKind::ALL {
            let mesh = crate::problem::split_nodes(n, n.div_ceil(5));
            let r = pipeline::run_with_guess(p, Some(Mesh::equal_segments(mesh)), kind, false)?;
            rows.push(StudyRow::of(&r, kind));
        }
    }
    Ok(rows)
}

/// Final MRP errors below this are the propagation's accuracy, not the mesh's.
const PROPAGATION_FLOOR: f64 = 1e-9;

/// Does the final attitude error fall as N grows, problem by problem?
fn falls_with_n(rows: &[StudyRow]) -> String {
    let mut names: Vec<&str> = rows.iter().map(|r| r.problem.as_str()).collect();
    names.dedup();
    let mut falls = Vec::new();
    let mut other = Vec::new();
    for n in &names {
        let e: Vec<f64> = rows
            .iter()
            .filter(|r| r.problem == *n)
            .map(|r| r.final_attitude_error)
            .collect();
        // Below 1e-9 (a thousand times the propagation's rtol, which
        // unstable flight amplifies) the error no longer measures the mesh.
        if e.windows(2)
            .all(|w| w[1] < w[0] || w[0].max(w[1]) < PROPAGATION_FLOOR)
        {
            falls.push(*n);
        } else {
            other.push(*n);
        }
    }
    let mut s = format!(
        "The final MRP error of the propagated control falls with every step in N (or stays \
         below {PROPAGATION_FLOOR:.0e}, the propagation's own accuracy) for {} of {} problems",
        falls.len(),
        names.len()
    );
    if !other.is_empty() {
        let _ = write!(s, "; it does not for {}", other.join(", "));
    }
    s += ". Rows marked iteration-limit are the SQP's last iterate, not an optimum; \
          `zpm solve` refines the mesh instead (section 3).\n";
    s
}

/// Text table of a study.
pub fn study_table(rows: &[StudyRow]) -> String {
    let mut s = String::from(
        "| problem | guess | N | K | status | objective | peak dense | peak nodes | peak propagated | final MRP error | final rate error (rad/s) | iterations |\n\
         |---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {:?} | {} | {} | {} | {:.4} | {:.3} | {:.3} | {:.3} | {:.1e} | {:.1e} | {} |",
            r.problem,
            r.guess,
            r.nodes,
            r.segments,
            r.status,
            r.objective,
            r.peak_nms,
            r.peak_nodes_nms,
            r.propagated_peak_nms,
            r.final_attitude_error,
            r.final_rate_error_rad_s,
            r.iterations
        );
    }
    s
}

/// Write `v` as pretty JSON without its wall times and interior-point
/// counts ([`deterministic`]): `results/` must not change when nothing
/// but the machine's speed did.
fn json_file(path: &Path, v: &impl Serialize) -> Result<(), ZpmError> {
    let mut value = serde_json::to_value(v).unwrap_or_default();
    deterministic(&mut value);
    let text = serde_json::to_string_pretty(&value).unwrap_or_default() + "\n";
    write_atomic(path, text.as_bytes())
}

/// Keys whose values depend on the machine or on thread timing, not on
/// the computation: wall times, and the interior-point count of a
/// subproblem a taken Newton step stops early.
pub const MACHINE_KEYS: [&str; 3] = ["time_s", "timing_s", "qp_iterations"];

/// Remove [`MACHINE_KEYS`] from every object in `v`.
pub fn deterministic(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(map) => {
            map.retain(|k, _| !MACHINE_KEYS.contains(&k.as_str()));
            map.values_mut().for_each(deterministic);
        }
        serde_json::Value::Array(items) => items.iter_mut().for_each(deterministic),
        _ => {}
    }
}

/// A sweep and its records.
type SweepResult = (
    crate::sweep::SweepSpec,
    std::collections::BTreeMap<usize, crate::sweep::CaseRecord>,
);

/// Everything `reproduce` computed, for the report.
struct Results {
    table2: Vec<table2::Row>,
    audit: Vec<AuditRow>,
    fig4: Option<(f64, f64, SolveStatus)>,
    fig5: Option<(f64, f64, SolveStatus)>,
    convergence: Vec<StudyRow>,
    gg_study: Vec<StudyRow>,
    iss: Vec<crate::report::iss::IssRow>,
    sweeps: Vec<SweepResult>,
    /// The family study's summary (`results/family.md`, written by its
    /// `--ignored` test), if there is one.
    family: Option<String>,
}

/// Regenerate `out` from `problems`; returns the files written.
pub fn reproduce(
    problems: &Path,
    out: &Path,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<PathBuf>, ZpmError> {
    // Read every input first: bad input writes nothing.
    let mut files: Vec<PathBuf> = std::fs::read_dir(problems)
        .map_err(|e| {
            crate::error::InputError::new(problems, "(folder)", format!("cannot read: {e}"))
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    let loaded: Vec<Problem> = files
        .iter()
        .map(|f| Problem::load(f))
        .collect::<Result<_, _>>()?;
    let iss_problems = crate::report::iss::load(&problems.join("iss"))?;
    let sweep_specs = load_sweeps(&problems.join("sweeps"))?;
    let rows2 = table2::compute(problems)?;
    let mut written = crate::report::table2::write(&rows2, out)?;
    log("table2 written");

    let mut audit_rows = Vec::new();
    let mut fig4 = None;
    let mut fig5 = None;
    for p in &loaded {
        let (row, report) = audit::audit(p)?;
        log(&format!(
            "{}: {} peak {:.2} N·m·s, {}",
            row.problem,
            row.status,
            row.peak_nms,
            audit::verdict_text(&row)
        ));
        let stem = match p.name.as_str() {
            "yaw90" => Some("fig4"),
            "yaw90_gg" => Some("fig5"),
            _ => None,
        };
        if let Some(stem) = stem {
            let title = format!("{}: {}", p.name, p.spec.description);
            written.extend(crate::report::plots::figure(&report, out, stem, &title)?);
            let summary = (
                report.peak_dense_nms(),
                report.per_gyro_peak_nms(),
                row.status,
            );
            json_file(
                &out.join(format!("{stem}.json")),
                &summary::summary(&report),
            )?;
            written.push(out.join(format!("{stem}.json")));
            if stem == "fig4" {
                fig4 = Some(summary);
            } else {
                fig5 = Some(summary);
            }
        }
        audit_rows.push(row);
    }
    json_file(&out.join("audit.json"), &audit_rows)?;
    written.push(out.join("audit.json"));

    let by_name = |n: &str| loaded.iter().find(|p| p.name == n);
    let mut convergence_rows = Vec::new();
    for p in &loaded {
        let nodes: &[usize] = if matches!(p.name.as_str(), "yaw90" | "yaw90_gg") {
            &STUDY_NODES
        } else {
            &CHECK_NODES
        };
        convergence_rows.extend(convergence(p, nodes)?);
        log(&format!("{}: mesh study done", p.name));
    }
    json_file(&out.join("convergence.json"), &convergence_rows)?;
    written.push(out.join("convergence.json"));
    let gg_rows = match by_name("yaw90_gg") {
        Some(p) => guess_study(p, &[40, 80, 160])?,
        None => Vec::new(),
    };
    log("yaw90_gg: guess study done");
    json_file(&out.join("gravity_gradient_study.json"), &gg_rows)?;
    written.push(out.join("gravity_gradient_study.json"));

    let (iss_rows, iss_written) = crate::report::iss::solve_all(&iss_problems, out, log)?;
    written.extend(iss_written);
    json_file(&out.join("iss.json"), &iss_rows)?;
    written.push(out.join("iss.json"));

    let sweeps = run_sweeps(sweep_specs, out, log, &mut written)?;
    let family = problems
        .parent()
        .map(|root| root.join("results").join("family.md"))
        .and_then(|f| std::fs::read_to_string(f).ok());

    let results = Results {
        table2: rows2,
        audit: audit_rows,
        fig4,
        fig5,
        convergence: convergence_rows,
        gg_study: gg_rows,
        iss: iss_rows,
        sweeps,
        family,
    };
    write_atomic(
        &out.join("audit.md"),
        audit_markdown(&results.audit).as_bytes(),
    )?;
    written.push(out.join("audit.md"));
    write_atomic(&out.join("REPORT.md"), report_markdown(&results).as_bytes())?;
    written.push(out.join("REPORT.md"));
    Ok(written)
}

fn audit_markdown(rows: &[AuditRow]) -> String {
    let mut s = String::from(
        "# Audit: analytic bounds against verified optimal paths\n\n\
         Generated by `zpm reproduce` (`zpm check` gives the same rows). `h0* = peak / k_min` \
         with the verified (propagated) optimum; the bound is the problem's own column.\n\n\
         | problem | status | N × K (meshes) | peak (N·m·s) | propagated | h0* | bound, no torque | bound, gravity gradient | ratio h0*/bound | verdict |\n\
         |---|---|---|---:|---:|---:|---:|---:|---:|---|\n",
    );
    for r in rows {
        let n: usize = r.nodes_per_segment.iter().sum();
        let _ = writeln!(
            s,
            "| {} | {} | {} × {} ({}) | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.4} | {} |",
            r.problem,
            r.status,
            n,
            r.nodes_per_segment.len(),
            r.mesh_history.len(),
            r.peak_nms,
            r.propagated_peak_nms,
            r.h0_star_nms,
            r.bound_no_torque_nms,
            r.bound_gravity_gradient_nms,
            r.ratio,
            audit::verdict_text(r)
        );
    }
    s
}

fn report_markdown(r: &Results) -> String {
    let mut s = String::from("# REPORT: the paper's results, reproduced and audited\n\n");
    s += "Everything here is regenerated by `cargo run --release -- reproduce` from `problems/`. \
          Numbers are ours unless labelled \"paper\". Every optimum is the default `zpm solve`: \
          several starts on the problem file's mesh, the best one refined by the ph method until \
          every segment's collocation error is below 1e-6, the peak holds between the nodes to \
          0.1 % and propagation of its control verifies the path.\n\n";
    s += &table2_section(&r.table2);
    s += &figures_section(r);
    s += &optima_section(&r.audit, &r.convergence);
    s += "\n### Gravity-gradient study (yaw90_gg: guesses × fixed meshes, no refinement)\n\n";
    s += &study_table(&r.gg_study);
    s += "\n### Fixed meshes (five nodes per segment, no refinement)\n\n";
    s += &falls_with_n(&r.convergence);
    s += "\n";
    s += &study_table(&r.convergence);
    s += &audit_section(&r.audit);
    s += &crate::report::iss::markdown(&r.iss);
    s += "\n## 6. Sweeps (problems/sweeps/)\n\n";
    for (spec, records) in &r.sweeps {
        s += &crate::sweep::summary::report_section(spec, records, "sweeps");
    }
    if let Some(f) = &r.family {
        s += "\n## 7. Robustness over problem families\n\n";
        // The study's own headings one level down.
        for line in f.lines().skip_while(|l| l.starts_with("# ")) {
            s += line;
            s += "\n";
        }
    }
    s
}

/// Every sweep of `specs` afresh into `out/sweeps/NAME` (reproduce
/// regenerates, it does not resume), without wall times.
fn run_sweeps(
    specs: Vec<crate::sweep::SweepSpec>,
    out: &Path,
    log: &mut dyn FnMut(&str),
    written: &mut Vec<PathBuf>,
) -> Result<Vec<SweepResult>, ZpmError> {
    let mut sweeps = Vec::new();
    for spec in specs {
        let dir = out.join("sweeps").join(&spec.name);
        let _ = std::fs::remove_file(crate::sweep::record::cases_file(&dir));
        let opts = crate::sweep::RunOptions {
            out: dir.clone(),
            jobs: std::thread::available_parallelism().map_or(1, usize::from),
            shard: None,
            keep_trajectories: false,
            time_limit_s: None,
            deterministic: true,
            progress: false,
        };
        let r = crate::sweep::run(&spec, &opts)?;
        log(&format!("sweep {}: {} cases", spec.name, r.records.len()));
        written.push(crate::sweep::record::cases_file(&dir));
        sweeps.push((spec, r.records));
    }
    Ok(sweeps)
}

/// The sweep specifications in `dir` (none if it does not exist), read
/// before anything is solved.
fn load_sweeps(dir: &Path) -> Result<Vec<crate::sweep::SweepSpec>, ZpmError> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(Vec::new());
    };
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    files
        .iter()
        .map(|f| crate::sweep::SweepSpec::load(f).map_err(ZpmError::from))
        .collect()
}

/// Section 1: Table 2, with the mismatches explained.
fn table2_section(rows: &[table2::Row]) -> String {
    let mut s = String::from("## 1. Table 2 (analytic bounds)\n\n");
    let bad: Vec<&table2::Row> = rows.iter().filter(|x| !x.matches_paper).collect();
    let _ = writeln!(
        s,
        "{} of {} printed values follow the paper's own formulas (see `table2.md`).",
        rows.len() - bad.len(),
        rows.len()
    );
    for b in &bad {
        let _ = writeln!(
            s,
            "- {} / {:?}: ours {:.2}, paper {:.1}; the printed value is reproduced by {}.",
            b.maneuver,
            b.environment,
            b.h0_min_nms,
            b.paper_nms,
            if b.printed_value_reproduced_by.is_empty() {
                "no Table 1 term".to_string()
            } else {
                b.printed_value_reproduced_by.join("; ")
            }
        );
    }
    s += "\nThe paper appears to have evaluated the roll rows' process term with Jz (the yaw \
          axis) where its eq. (35) says Jx.\n\n";
    s
}

/// Section 2: Fig. 4 and Fig. 5 against the paper's peaks.
fn figures_section(r: &Results) -> String {
    let mut s = String::from("## 2. Fig. 4 and Fig. 5 (yaw 90°)\n\n");
    for (label, fig, paper) in [
        ("Fig. 4, no torque", &r.fig4, PAPER_FIG4),
        ("Fig. 5, gravity gradient", &r.fig5, PAPER_FIG5),
    ] {
        if let Some((peak, per, status)) = fig {
            let _ = writeln!(
                s,
                "- {label}: our optimal peak {peak:.2} N·m·s ({per:.2} per gyro, status {status}); \
                 paper {:.1} ({:.1} per gyro); ours/paper = {:.4}.",
                paper.0,
                paper.1,
                peak / paper.0
            );
        }
    }
    s += "\nWithout environment torque the optimum is known exactly: conservation fixes \
          |h(Δt)| = n|Jy − Jx| = 2200 N·m·s, and our peak must sit at or just above it. With \
          gravity gradient our verified, mesh-converged optimum needs about half the paper's \
          momentum. We did not tune anything toward 2094.5; the paper's path may be a local \
          optimum, a differently posed problem, or an unverified solution.\n\n";
    s
}

/// Section 3: each optimum, how it was found, and what a fixed 40-node
/// mesh would have reported instead.
fn optima_section(audit_rows: &[AuditRow], convergence: &[StudyRow]) -> String {
    let mut s = format!(
        "## 3. The optima\n\n\
         `starts` lists the objective each start reached on the file's 8 × 5 mesh (the one \
         refined marked *; `= mirror of k`: the mirror image of start k, not solved, its \
         outcome start k's by symmetry, docs/solver.md §11; `(screened)`: stopped at the \
         screening tolerance, its objective there more than {margin:.0} % above the lowest start's, \
         docs/solver.md §11; `skipped`: its result not used, the first start's peak being at \
         the momentum floor, docs/solver.md §11; `steered within L`: a steering round within |h| ≤ L N·m·s, \
         the objective of its best start and of that start's release, or `none` when no steered \
         start converged, docs/solver.md §11a); `meshes` the refinement's \
         meshes; `p` the optimised peak. The last \
         two columns are the node and dense peaks of the plain solve on the fixed 8 × 5 mesh \
         (the fixed-mesh study below): where they differ, the node-only peak was a mesh \
         artifact.\n\n\
         | problem | starts (objective) | meshes | final N × K | max error | p (N·m·s) | dense | propagated | 8 × 5 nodes | 8 × 5 dense |\n\
         |---|---|---:|---|---:|---:|---:|---:|---:|---:|\n",
        margin = 100.0 * crate::pipeline::screen::SCREEN_MARGIN,
    );
    for r in audit_rows {
        let starts: Vec<String> = r
            .starts
            .iter()
            .map(|st| {
                if st.status == crate::pipeline::SolveStatus::Skipped {
                    return format!("{} skipped", start_label(st));
                }
                format!(
                    "{}{} {:.1}{}",
                    if st.chosen { "*" } else { "" },
                    start_label(st),
                    st.objective,
                    if st.status == crate::pipeline::SolveStatus::ScreenedOut {
                        " (screened)"
                    } else {
                        ""
                    }
                )
            })
            .collect();
        let steering: Vec<String> = r
            .steering
            .iter()
            .map(|round| match round.released() {
                Some(rel) => format!(
                    "steered within {:.1}: {}{} {:.1}, released {:.1}",
                    round.limit_nms,
                    if round.adopted { "*" } else { "" },
                    r.starts
                        .get(rel.start)
                        .map_or_else(String::new, start_label),
                    round
                        .starts
                        .iter()
                        .find(|s| s.chosen)
                        .map_or(f64::NAN, |s| s.objective),
                    rel.objective
                ),
                None => format!("steered within {:.1}: none", round.limit_nms),
            })
            .collect();
        let starts = if steering.is_empty() {
            starts.join(", ")
        } else {
            format!("{}; {}", starts.join(", "), steering.join("; "))
        };
        let last = r.mesh_history.last();
        let fixed = convergence
            .iter()
            .find(|c| c.problem == r.problem && c.nodes == 40 && c.segments == 8);
        let n: usize = r.nodes_per_segment.iter().sum();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} × {} | {:.1e} | {:.2} | {:.2} | {:.2} | {} | {} |",
            r.problem,
            starts,
            r.mesh_history.len(),
            n,
            r.nodes_per_segment.len(),
            last.map_or(f64::NAN, |m| m.max_error),
            r.optimised_peak_nms.unwrap_or(r.peak_nodes_nms),
            r.peak_nms,
            r.propagated_peak_nms,
            fixed.map_or("–".into(), |c| format!("{:.2}", c.peak_nodes_nms)),
            fixed.map_or("–".into(), |c| format!("{:.2}", c.peak_nms)),
        );
    }
    s
}

/// `smooth`, `linear-mrp`, … with `(rev)` for the other sense.
fn start_label(st: &crate::pipeline::starts::StartRecord) -> String {
    let g = serde_json::to_value(st.start.guess)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default();
    let label = match st.start.sense {
        crate::ocp::Sense::Direct => g,
        crate::ocp::Sense::Reverse => format!("{g} (rev)"),
    };
    match st.mirror_of {
        Some(m) => format!("{label} = mirror of {}", m + 1),
        None => label,
    }
}

/// Section 4: the audit and its verdict counts.
fn audit_section(rows: &[AuditRow]) -> String {
    let mut s = String::from("\n## 4. Audit of the bounds against verified optima\n\n");
    s += &audit_markdown(rows).replace(
        "# Audit: analytic bounds against verified optimal paths\n\n",
        "",
    );
    let count = |v: audit::Verdict| rows.iter().filter(|x| x.verdict == v).count();
    let _ = writeln!(
        s,
        "\nVerdicts: {} tight, {} conservative, {} not sufficient, {} undecided. A conservative \
         bound overstates the gyro size a maneuver needs; a bound that is not sufficient \
         understates it (gyros sized to it cannot fly the optimal path, and the feasibility solve \
         at h0 = bound is reported beside it). The process term (33) is an average-rate estimate, \
         not a proof, and the gravity-gradient boundary term is negative for every paper case, so \
         that column is the process term alone.",
        count(audit::Verdict::Tight),
        count(audit::Verdict::Conservative),
        count(audit::Verdict::NotSufficient),
        count(audit::Verdict::Undecided)
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(problem: &str, nodes: usize, e: f64) -> StudyRow {
        StudyRow {
            problem: problem.into(),
            guess: GuessKind::SmoothEigenAxis,
            nodes,
            segments: nodes / 5,
            status: SolveStatus::Converged,
            objective: 0.0,
            peak_nms: 0.0,
            peak_nodes_nms: 0.0,
            propagated_peak_nms: 0.0,
            final_attitude_error: e,
            final_rate_error_rad_s: 0.0,
            iterations: 1,
        }
    }

    #[test]
    fn falling_errors_are_counted_per_problem() {
        let rows = vec![
            row("a", 20, 1e-3),
            row("a", 40, 1e-5),
            row("b", 20, 1e-7),
            row("b", 40, 1e-10),
            row("b", 80, 2e-10),
            row("c", 20, 1e-4),
            row("c", 40, 1e-3),
        ];
        let s = falls_with_n(&rows);
        assert!(s.contains("for 2 of 3 problems; it does not for c."), "{s}");
        let s = falls_with_n(&rows[..5]);
        assert!(s.contains("for 2 of 2 problems."), "{s}");
    }
}
