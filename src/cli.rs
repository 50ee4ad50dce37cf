//! The `zpm` command line (clap derive). Each subcommand prints text, or
//! JSON with `--json`; bad input is an [`InputError`] (exit code 2).

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use serde_json::json;

use crate::bounds::{self, BoundColumn, Bounds, Coverage, Verdict};
use crate::cmg::{ArrayGeometry, ArrayKind, DEFAULT_ENVELOPE_SAMPLES, Envelope};
use crate::error::ZpmError;
use crate::problem::{KSource, Problem};
use crate::table2;

/// Zero-propellant maneuver planning for CMG-steered space stations.
#[derive(Debug, Parser)]
#[command(name = "zpm", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Analytic existence bounds (the paper's Table 1) for a problem file.
    Bounds {
        /// Problem file (JSON).
        problem: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Momentum-envelope coefficients k_min, k_max of a CMG array geometry.
    Envelope {
        /// Array type.
        #[arg(long, value_parser = ["pyramid4-sgcmg", "pyramid5-sgcmg", "dgcmg"])]
        array: String,
        /// Number of gyros (dgcmg only; default 4).
        #[arg(long)]
        count: Option<usize>,
        /// Pyramid skew angle β in degrees (default 53.13).
        #[arg(long)]
        skew_deg: Option<f64>,
        /// Directions in the dense search.
        #[arg(long, default_value_t = DEFAULT_ENVELOPE_SAMPLES)]
        samples: usize,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Plan a maneuver: solve, verify by propagation, write
    /// OUT/trajectory.json and OUT/trajectory.csv, print a summary.
    /// Exit code 0 only when converged and verified.
    Solve {
        /// Problem file (JSON).
        problem: PathBuf,
        /// Total LG nodes (overrides the file).
        #[arg(long)]
        nodes: Option<usize>,
        /// Mesh segments (overrides the file).
        #[arg(long)]
        segments: Option<usize>,
        /// Solve on the given mesh only: no adaptation when propagation
        /// does not verify (as `transcription.refine: false`).
        #[arg(long)]
        no_refine: bool,
        /// Grid sequencing: solve first on a quarter of the segments with
        /// six nodes each and start from that solution (as
        /// `solver.presolve: true`).
        #[arg(long)]
        presolve: bool,
        /// Output folder (default out/NAME).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
        /// Print nothing but errors.
        #[arg(long)]
        quiet: bool,
        /// Print the SQP iteration log to stderr.
        #[arg(long)]
        verbose: bool,
    },
    /// Benchmark: solve time and SQP iterations against the mesh, the time
    /// split, and Clarabel's QDLDL against faer's LDLᵀ, measured in one run.
    Bench {
        /// Problem file (default problems/yaw90.json).
        #[arg(default_value = "problems/yaw90.json")]
        problem: PathBuf,
        /// Meshes as N/K pairs, e.g. 40/8,320/32 (default: 10/1 … 320/32).
        #[arg(long, value_delimiter = ',')]
        cases: Vec<String>,
        /// KKT factorisations to compare.
        #[arg(long, value_parser = ["qdldl", "faer", "both"], default_value = "qdldl")]
        kkt: String,
        /// Second-order corrections to compare: least squares first (the
        /// default), the corrected subproblem only, or both.
        #[arg(long, value_parser = ["least-squares", "subproblem", "both"], default_value = "least-squares")]
        soc: String,
        /// Grid sequencing (`solver.presolve`): as the problem file says
        /// (`file`: absent, on from 32 segments), off, on, or off and on in
        /// one run.
        #[arg(long, value_parser = ["file", "off", "on", "both"], default_value = "file")]
        presolve: String,
        /// Repeats per case (the fastest is kept).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// SQP iteration cap (default: the problem's).
        #[arg(long)]
        max_iterations: Option<usize>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Audit the analytic bounds against verified optimal paths.
    Check {
        /// Problem files.
        #[arg(required = true)]
        problems: Vec<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Mesh convergence: solve at N = 20, 30, 40, 60, 80 (five nodes per segment).
    Converge {
        /// Problem file.
        problem: PathBuf,
        /// Node counts (default 20,30,40,60,80).
        #[arg(long, value_delimiter = ',')]
        nodes: Vec<usize>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Regenerate results/ from problems/: Table 2, Fig. 4/5, the audit,
    /// the studies and REPORT.md.
    Reproduce {
        /// Folder of problem files.
        #[arg(long, default_value = "problems")]
        problems: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "results")]
        out: PathBuf,
    },
    /// The paper's Table 2 from problems/, ours beside the printed values;
    /// writes OUT/table2.md and OUT/table2.json.
    Table2 {
        /// Folder holding the twelve paper problem files.
        #[arg(long, default_value = "problems")]
        problems: PathBuf,
        /// Folder to write table2.md and table2.json into.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Run a parsed command line; the text to print goes to stdout. Returns
/// the process exit code of a successful run (1 for a solve that did not
/// converge and verify).
pub fn run(cli: Cli) -> Result<i32, ZpmError> {
    match cli.command {
        Command::Solve {
            problem,
            nodes,
            segments,
            no_refine,
            presolve,
            out,
            json,
            quiet,
            verbose,
        } => cmd_solve(
            &problem,
            MeshArgs {
                nodes,
                segments,
                no_refine,
                presolve,
            },
            out,
            json,
            quiet,
            verbose,
        ),
        Command::Bounds { problem, json } => cmd_bounds(&problem, json).map(|_| 0),
        Command::Check { problems, json } => cmd_check(&problems, json),
        Command::Converge {
            problem,
            nodes,
            json,
        } => cmd_converge(&problem, &nodes, json).map(|_| 0),
        Command::Reproduce { problems, out } => {
            let written = crate::reproduce::reproduce(&problems, &out, &mut |m| eprintln!("{m}"))?;
            for w in written {
                println!("wrote {}", w.display());
            }
            Ok(0)
        }
        Command::Bench {
            problem,
            cases,
            kkt,
            soc,
            presolve,
            repeats,
            max_iterations,
            json,
        } => cmd_bench(
            &problem,
            &cases,
            BenchVariants {
                kkt: &kkt,
                soc: &soc,
                presolve: &presolve,
            },
            repeats,
            max_iterations,
            json,
        )
        .map(|_| 0),
        Command::Envelope {
            array,
            count,
            skew_deg,
            samples,
            json,
        } => cmd_envelope(&array, count, skew_deg, samples, json).map(|_| 0),
        Command::Table2 {
            problems,
            out,
            json,
        } => cmd_table2(&problems, &out, json).map(|_| 0),
    }
}

/// The mesh a `--nodes`/`--segments` override asks for.
pub fn mesh_override(
    p: &Problem,
    nodes: Option<usize>,
    segments: Option<usize>,
) -> Result<Option<Vec<usize>>, ZpmError> {
    if nodes.is_none() && segments.is_none() {
        return Ok(None);
    }
    let n = nodes.unwrap_or_else(|| p.total_nodes());
    let (lo, hi) = crate::problem::NODES_RANGE;
    if n < lo || n > hi {
        return Err(ZpmError::Usage(format!(
            "--nodes: expected a node count in [{lo}, {hi}], got {n}"
        )));
    }
    let k = match (segments, nodes) {
        (Some(k), _) => k,
        (None, Some(_)) => n.div_ceil(crate::problem::DEFAULT_NODES_PER_SEGMENT),
        (None, None) => p.nodes_per_segment.len(),
    };
    if k == 0 || n < 2 * k {
        return Err(ZpmError::Usage(format!(
            "--segments: expected 1 to {} segments (at least 2 nodes each) for {n} nodes, got {k}",
            n / 2
        )));
    }
    Ok(Some(crate::problem::split_nodes(n, k)))
}

fn cmd_check(paths: &[PathBuf], json: bool) -> Result<i32, ZpmError> {
    let problems: Vec<Problem> = paths
        .iter()
        .map(|p| Problem::load(p))
        .collect::<Result<_, _>>()?;
    let rows: Vec<crate::audit::AuditRow> =
        problems.iter().map(|p| crate::audit::audit(p).0).collect();
    if json {
        println!(
            "{}",
            pretty(&serde_json::to_value(&rows).unwrap_or_default())
        );
    } else {
        print!("{}", crate::audit::table(&rows));
    }
    let undecided = rows
        .iter()
        .any(|r| r.verdict == crate::audit::Verdict::Undecided);
    Ok(i32::from(undecided))
}

fn cmd_converge(path: &std::path::Path, nodes: &[usize], json: bool) -> Result<(), ZpmError> {
    let p = Problem::load(path)?;
    let list: Vec<usize> = if nodes.is_empty() {
        crate::reproduce::STUDY_NODES.to_vec()
    } else {
        nodes.to_vec()
    };
    let (lo, hi) = crate::problem::NODES_RANGE;
    if let Some(n) = list.iter().find(|n| **n < lo.max(4) || **n > hi) {
        return Err(ZpmError::Usage(format!(
            "--nodes: expected counts in [4, {hi}], got {n}"
        )));
    }
    let rows = crate::reproduce::convergence(&p, &list);
    if json {
        println!(
            "{}",
            pretty(&serde_json::to_value(&rows).unwrap_or_default())
        );
    } else {
        print!("{}", crate::reproduce::study_table(&rows));
    }
    Ok(())
}

/// The variants `bench` compares in one run.
struct BenchVariants<'a> {
    kkt: &'a str,
    soc: &'a str,
    presolve: &'a str,
}

fn cmd_bench(
    path: &std::path::Path,
    cases: &[String],
    variants: BenchVariants<'_>,
    repeats: usize,
    max_iterations: Option<usize>,
    json: bool,
) -> Result<(), ZpmError> {
    let mut p = Problem::load(path)?;
    if let Some(m) = max_iterations {
        if m == 0 {
            return Err(ZpmError::Usage(
                "--max-iterations: expected at least 1".into(),
            ));
        }
        p.solver.max_iterations = m;
    }
    let mut list = Vec::new();
    for c in cases {
        let parsed = c.split_once('/').and_then(|(n, k)| {
            Some((
                n.trim().parse::<usize>().ok()?,
                k.trim().parse::<usize>().ok()?,
            ))
        });
        match parsed {
            Some((n, k)) if k >= 1 && n >= 2 * k && n <= 500 => list.push((n, k)),
            _ => {
                return Err(ZpmError::Usage(format!(
                    "--cases: expected N/K with 1 ≤ K, 2K ≤ N ≤ 500, got `{c}`"
                )));
            }
        }
    }
    if list.is_empty() {
        list = crate::bench::DEFAULT_CASES.to_vec();
    }
    let kkts: Vec<zpm_solver::KktSolver> = match variants.kkt {
        "faer" => vec![zpm_solver::KktSolver::Faer],
        "both" => vec![zpm_solver::KktSolver::Qdldl, zpm_solver::KktSolver::Faer],
        _ => vec![zpm_solver::KktSolver::Qdldl],
    };
    use zpm_solver::SecondOrderCorrection as Soc;
    let socs: Vec<Soc> = match variants.soc {
        "subproblem" => vec![Soc::Subproblem],
        "both" => vec![Soc::LeastSquares, Soc::Subproblem],
        _ => vec![Soc::LeastSquares],
    };
    let presolves: Vec<Option<bool>> = match variants.presolve {
        "on" => vec![Some(true)],
        "off" => vec![Some(false)],
        "both" => vec![Some(false), Some(true)],
        _ => vec![None],
    };
    let mut rows = Vec::new();
    for (n, k) in list {
        for &solver in &kkts {
            for &correction in &socs {
                for &presolve in &presolves {
                    let row =
                        crate::bench::measure(&p, n, k, solver, correction, presolve, repeats);
                    if !json {
                        eprint!("{}", crate::bench::table(std::slice::from_ref(&row)));
                    }
                    rows.push(row);
                }
            }
        }
    }
    if json {
        println!(
            "{}",
            pretty(&serde_json::to_value(&rows).unwrap_or_default())
        );
    } else {
        println!("{}: {} repeats per case, fastest kept", p.name, repeats);
        print!("{}", crate::bench::table(&rows));
    }
    Ok(())
}

/// The mesh options of `solve`.
struct MeshArgs {
    nodes: Option<usize>,
    segments: Option<usize>,
    no_refine: bool,
    presolve: bool,
}

fn cmd_solve(
    path: &std::path::Path,
    m: MeshArgs,
    out: Option<PathBuf>,
    json: bool,
    quiet: bool,
    verbose: bool,
) -> Result<i32, ZpmError> {
    let mut p = Problem::load(path)?;
    let mesh = mesh_override(&p, m.nodes, m.segments)?;
    if m.no_refine {
        p.refine = false;
    }
    if m.presolve {
        p.solver.presolve = Some(true);
    }
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(&p.name));
    let report = crate::trajectory::run(p, mesh, verbose);
    let written = if report.outcome == crate::trajectory::Outcome::SubproblemInfeasible {
        Vec::new()
    } else {
        let mut w = report.write(&out)?;
        let title = format!(
            "{}: {}",
            report.problem.name, report.problem.spec.description
        );
        w.extend(crate::plots::figure(&report, &out, "trajectory", &title)?);
        w
    };
    if json {
        println!("{}", pretty(&report.summary()));
    } else if !quiet {
        print!("{}", report.text());
        for w in &written {
            println!("  wrote               {}", w.display());
        }
    }
    Ok(if report.outcome == crate::trajectory::Outcome::Converged {
        0
    } else {
        1
    })
}

fn cmd_bounds(path: &std::path::Path, json: bool) -> Result<(), ZpmError> {
    let p = Problem::load(path)?;
    let b = bounds::compute(&p);
    if json {
        println!("{}", pretty(&bounds_json(&p, &b)));
    } else {
        print!("{}", bounds_text(&p, &b));
    }
    Ok(())
}

fn verdict_text(v: Verdict) -> &'static str {
    match v {
        Verdict::MeetsCondition => "meets the condition (a path may exist; a solve decides)",
        Verdict::BelowBoundaryTerm => {
            "below the boundary (momentum-conservation) term: no ZPM path under the stated assumptions"
        }
        Verdict::BelowProcessTerm => {
            "below the process (average-rate) term: a path is unlikely (the term is an estimate, eq. 34)"
        }
    }
}

fn bounds_json(p: &Problem, b: &Bounds) -> serde_json::Value {
    let verdict = p.cmg.h0_nms.map(|h0| {
        json!({
            "h0_Nms": h0,
            "no_torque": b.no_torque.verdict(h0),
            "gravity_gradient": b.gravity_gradient.verdict(h0),
            "applies_to": if p.gravity_gradient { "gravity_gradient" } else { "no_torque" },
        })
    });
    let mut v = serde_json::to_value(b).unwrap_or_default();
    if let Some(obj) = v.as_object_mut() {
        obj.insert("problem".into(), json!(p.name));
        obj.insert(
            "covered_by_paper".into(),
            json!(matches!(b.coverage, Coverage::Paper { .. })),
        );
        obj.insert("verdict".into(), verdict.unwrap_or(serde_json::Value::Null));
    }
    v
}

fn bounds_text(p: &Problem, b: &Bounds) -> String {
    let m = &p.maneuver;
    let j = &p.inertia_kg_m2;
    let mut s = String::new();
    s += &format!(
        "{}: {:.1}° about [{:.4}, {:.4}, {:.4}] in {} s, n = {} rad/s\n",
        p.name,
        m.angle_rad.to_degrees(),
        m.axis[0],
        m.axis[1],
        m.axis[2],
        m.duration_s,
        p.orbit_rate_rad_s
    );
    if p.principal {
        s += &format!(
            "J = diag({:e}, {:e}, {:e}) kg·m²\n",
            j[(0, 0)],
            j[(1, 1)],
            j[(2, 2)]
        );
    } else {
        s += "J = full tensor (kg·m²)\n";
    }
    let src = |k: KSource| match k {
        KSource::File => "problem file",
        KSource::Geometry => "array geometry",
    };
    s += &format!(
        "CMG: {}, k_min = {:.4} ({}), k for gravity gradient = {:.4}\n",
        p.cmg.kind.as_str(),
        b.k_min,
        src(p.cmg.k_min_source),
        b.k_gravity_gradient
    );
    let (boundary_label, process_label) = match &b.coverage {
        Coverage::Paper { case } => {
            s += &format!("Paper case: {case} (Table 1 applies)\n\n");
            ("boundary term", "process term")
        }
        Coverage::General { reason } => {
            s += &format!(
                "NOT covered by the paper's conditions: {reason}.\n\
                 Shown instead: only what the general inequalities (16), (28), (33) still give.\n\n"
            );
            ("boundary, general (16)/(28)", "process, general (33)")
        }
    };
    s += &format!(
        "{:<28}{:>18}{:>20}\n",
        "per-gyro momentum, N·m·s", "no torque", "gravity gradient"
    );
    let row = |label: &str, a: f64, b: f64| format!("{label:<28}{a:>18.2}{b:>20.2}\n");
    let (nt, gg): (&BoundColumn, &BoundColumn) = (&b.no_torque, &b.gravity_gradient);
    s += &row(boundary_label, nt.boundary_term_nms, gg.boundary_term_nms);
    s += &row(process_label, nt.process_term_nms, gg.process_term_nms);
    s += &row("h0_min", nt.h0_min_nms, gg.h0_min_nms);
    s += &format!(
        "{:<28}{:>18}{:>20}\n",
        "governs",
        format!("{:?}", nt.governs).to_lowercase(),
        format!("{:?}", gg.governs).to_lowercase()
    );
    s += &format!(
        "\nmomentum change between the holds: {:.2} N·m·s (array total)\n\
         gravity-gradient accumulation bound: {:.2} N·m·s, {}\n",
        b.boundary_momentum_nms,
        b.gravity_gradient_accumulation_nms,
        b.gravity_gradient_accumulation_formula
    );
    if let Some(h0) = p.cmg.h0_nms {
        s += &format!("\nHardware h0 = {h0} N·m·s:\n");
        s += &format!("  no torque:        {}\n", verdict_text(nt.verdict(h0)));
        s += &format!("  gravity gradient: {}\n", verdict_text(gg.verdict(h0)));
        s += &format!(
            "  (this problem's environment: {})\n",
            if p.gravity_gradient {
                "gravity gradient"
            } else {
                "no torque"
            }
        );
    }
    s
}

fn cmd_envelope(
    array: &str,
    count: Option<usize>,
    skew_deg: Option<f64>,
    samples: usize,
    json: bool,
) -> Result<(), ZpmError> {
    let kind = match array {
        "pyramid4-sgcmg" => ArrayKind::Pyramid4Sgcmg,
        "pyramid5-sgcmg" => ArrayKind::Pyramid5Sgcmg,
        _ => ArrayKind::Dgcmg,
    };
    if let (Some(n), Some(fixed)) = (count, kind.fixed_count())
        && n != fixed
    {
        return Err(ZpmError::Usage(format!(
            "--count: expected {fixed} for {array} (or omit it), got {n}"
        )));
    }
    if count == Some(0) {
        return Err(ZpmError::Usage(
            "--count: expected at least one gyro, got 0".into(),
        ));
    }
    if let Some(b) = skew_deg {
        if kind == ArrayKind::Dgcmg {
            return Err(ZpmError::Usage(
                "--skew-deg: expected no skew angle for dgcmg".into(),
            ));
        }
        if !(b.is_finite() && b > 0.0 && b < 90.0) {
            return Err(ZpmError::Usage(format!(
                "--skew-deg: expected an angle in (0, 90) deg, got {b}"
            )));
        }
    }
    if samples < 100 {
        return Err(ZpmError::Usage(format!(
            "--samples: expected at least 100, got {samples}"
        )));
    }
    let geo = ArrayGeometry::of(kind, count, skew_deg);
    let env: Envelope = geo.envelope(samples);
    let n = match geo {
        ArrayGeometry::Pyramid { count, .. } | ArrayGeometry::DoubleGimbal { count } => count,
    };
    let (pk_min, pk_max) = kind.paper_constants(n);
    if json {
        let skew = match geo {
            ArrayGeometry::Pyramid { skew_deg, .. } => Some(skew_deg),
            ArrayGeometry::DoubleGimbal { .. } => None,
        };
        let v = json!({
            "array": kind.as_str(), "count": n, "skew_deg": skew, "samples": samples,
            "k_min": env.k_min, "k_max": env.k_max,
            "direction_min": env.direction_min, "direction_max": env.direction_max,
            "paper_k_min": pk_min, "paper_k_max": pk_max,
        });
        println!("{}", pretty(&v));
        return Ok(());
    }
    match geo {
        ArrayGeometry::Pyramid { count, skew_deg } => {
            println!(
                "{}: {count} single-gimbal gyros, skew angle β = {skew_deg}°",
                kind.as_str()
            )
        }
        ArrayGeometry::DoubleGimbal { count } => {
            println!("{}: {count} double-gimbal gyros", kind.as_str())
        }
    }
    if kind == ArrayKind::Dgcmg {
        println!("each double-gimbal rotor points anywhere: k(d) = count in every direction");
    } else {
        println!("reach along d: k(d) = Σ sqrt(1 − (g_i·d)²) (units of one gyro's h0)");
    }
    println!(
        "{:<8}{:>12}{:>12}   direction (array frame)",
        "", "geometry", "paper"
    );
    let d = |v: [f64; 3]| format!("[{:+.4}, {:+.4}, {:+.4}]", v[0], v[1], v[2]);
    println!(
        "{:<8}{:>12.5}{:>12.2}   {}",
        "k_min",
        env.k_min,
        pk_min,
        d(env.direction_min)
    );
    println!(
        "{:<8}{:>12.5}{:>12.2}   {}",
        "k_max",
        env.k_max,
        pk_max,
        d(env.direction_max)
    );
    let differs = (env.k_min - pk_min).abs() > 0.005 || (env.k_max - pk_max).abs() > 0.005;
    if differs {
        println!(
            "note: the geometric values differ from the paper's constants; the paper does not \
             give its geometry, and its k may account for singular surfaces inside the envelope."
        );
    }
    Ok(())
}

fn cmd_table2(
    problems: &std::path::Path,
    out: &std::path::Path,
    json: bool,
) -> Result<(), ZpmError> {
    let rows = table2::compute(problems)?;
    let written = table2::write(&rows, out)?;
    if json {
        println!(
            "{}",
            pretty(&serde_json::to_value(&rows).unwrap_or_default())
        );
        return Ok(());
    }
    println!("Table 2: minimum per-gyro momentum h0 (N·m·s), ours beside the paper's");
    println!(
        "{:<10}{:<18}{:>10}{:>10}  {:<6}{:<9}",
        "maneuver", "environment", "ours", "paper", "match", "governs"
    );
    for r in &rows {
        println!(
            "{:<10}{:<18}{:>10.2}{:>10.1}  {:<6}{:<9}",
            r.maneuver,
            match r.environment {
                table2::Environment::None => "none",
                table2::Environment::GravityGradient => "gravity gradient",
            },
            r.h0_min_nms,
            r.paper_nms,
            if r.matches_paper { "yes" } else { "NO" },
            format!("{:?}", r.governs).to_lowercase()
        );
        for e in &r.printed_value_reproduced_by {
            println!("{:<28}printed value = {e}", "");
        }
    }
    let bad = rows.iter().filter(|r| !r.matches_paper).count();
    println!("{bad} of {} values differ from the paper", rows.len());
    for w in written {
        println!("wrote {}", w.display());
    }
    Ok(())
}

fn pretty(v: &serde_json::Value) -> String {
    serde_json::to_string_pretty(v).unwrap_or_default()
}
