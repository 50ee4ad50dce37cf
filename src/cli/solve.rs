//! `zpm solve`: plan, verify, write the trajectory files and the figure.

use std::path::PathBuf;

use crate::error::ZpmError;
use crate::pipeline::{self, SolveStatus};
use crate::problem::Problem;
use crate::report::{plots, summary, trajectory_file};

/// Arguments of `zpm solve`.
#[derive(Debug, clap::Args)]
pub struct Args {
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
    /// Keep the multi-start's best without the steered re-solves (as
    /// `solver.steer: false`).
    #[arg(long)]
    no_steer: bool,
    /// Starts of the multi-start solve (as `solver.starts`, 1 to 17).
    #[arg(long)]
    starts: Option<usize>,
    /// Wall-time budget of the solve in seconds (as `solver.time_limit_s`;
    /// default 300).
    #[arg(long)]
    time_limit: Option<f64>,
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

pub(super) fn run(a: Args) -> Result<i32, ZpmError> {
    let mut p = Problem::load(&a.problem)?;
    super::warn(&p);
    let mesh = mesh_override(&p, a.nodes, a.segments)?;
    if a.no_refine {
        p.refine = false;
    }
    if a.presolve {
        p.solver.presolve = Some(true);
    }
    if a.no_steer {
        p.solver.steer = false;
    }
    if let Some(t) = a.time_limit {
        let (lo, hi) = crate::problem::TIME_LIMIT_RANGE_S;
        if !(t.is_finite() && t > lo && t <= hi) {
            return Err(ZpmError::Usage(format!(
                "--time-limit: expected a budget in ({lo}, {hi}] s, got {t}"
            )));
        }
        p.time_limit_s = t;
    }
    if let Some(k) = a.starts {
        let max = crate::problem::MAX_STARTS;
        if !(1..=max).contains(&k) {
            return Err(ZpmError::Usage(format!(
                "--starts: expected 1 to {max} starts, got {k}"
            )));
        }
        p.starts = k;
    }
    let out = a.out.unwrap_or_else(|| PathBuf::from("out").join(&p.name));
    let report = pipeline::run(p, mesh.map(zpm_solver::Mesh::equal_segments), a.verbose)?;
    let written = if report.status == SolveStatus::SubproblemInfeasible {
        Vec::new()
    } else {
        let mut w = trajectory_file::write(&report, &out)?;
        let title = plots::title(&report);
        w.extend(plots::figure(&report, &out, "trajectory", &title)?);
        w
    };
    if a.json {
        println!("{}", super::pretty(&summary::summary(&report)));
    } else if !a.quiet {
        print!("{}", summary::text(&report));
        for w in &written {
            println!("  wrote               {}", w.display());
        }
    }
    Ok(match report.status {
        SolveStatus::Converged => 0,
        SolveStatus::Interrupted => 130,
        _ => 1,
    })
}
