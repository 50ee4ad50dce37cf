//! Solve a problem end to end and write the trajectory files (MODEL.md §8).

use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::json;

use crate::bounds::{self, Bounds};
use crate::error::ZpmError;
use crate::model;
use crate::output::write_atomic;
use crate::plan::{self, Plan};
use crate::problem::Problem;
use crate::verify::{self, Verification};

/// Points on the uniform dense grid.
pub const DENSE_POINTS: usize = 2001;

/// The outcome a user reads first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// The SQP converged and propagation confirms the path.
    Converged,
    /// The SQP converged but propagation misses the target.
    NotVerified,
    /// A subproblem was proven infeasible: no path found (likely none exists).
    SubproblemInfeasible,
    /// The SQP did not converge (iteration limit, line search, numerics).
    NotConverged,
}

impl Outcome {
    /// The `status` string of the trajectory file.
    pub fn as_str(self, sqp: zpm_solver::Status) -> String {
        match self {
            Outcome::Converged => "converged".into(),
            Outcome::NotVerified => "not-verified".into(),
            Outcome::SubproblemInfeasible => "subproblem-infeasible".into(),
            Outcome::NotConverged => sqp.as_str().into(),
        }
    }
}

/// A dense sampling of a plan.
#[derive(Debug, Clone, Serialize)]
pub struct Dense {
    /// Times (s).
    pub t_s: Vec<f64>,
    /// MRPs.
    pub sigma: Vec<[f64; 3]>,
    /// Rates (rad/s).
    pub omega_rad_s: Vec<[f64; 3]>,
    /// CMG momentum (N·m·s).
    #[serde(rename = "h_Nms")]
    pub h_nms: Vec<[f64; 3]>,
    /// Control torque (N·m).
    #[serde(rename = "u_Nm")]
    pub u_nm: Vec<[f64; 3]>,
    /// 3-2-1 Euler angles (yaw, pitch, roll) in degrees.
    pub euler_deg: Vec<[f64; 3]>,
    /// `|h|` (N·m·s).
    #[serde(rename = "h_norm_Nms")]
    pub h_norm_nms: Vec<f64>,
}

/// Everything a solve produced.
pub struct Report {
    /// The problem.
    pub problem: Problem,
    /// The plan.
    pub plan: Plan,
    /// Dense sampling.
    pub dense: Dense,
    /// Propagation check.
    pub verification: Verification,
    /// Outcome.
    pub outcome: Outcome,
    /// Analytic bounds.
    pub bounds: Bounds,
    /// Wall time of the SQP (s), all mesh stages.
    pub time_s: f64,
    /// The mesh stages that led here (empty for a single fixed-mesh solve).
    pub stages: Vec<crate::refine::Stage>,
}

fn v3(x: &[f64]) -> [f64; 3] {
    [x[0], x[1], x[2]]
}

/// Sample a plan on `count` uniform points.
pub fn sample(plan: &Plan, duration_s: f64, count: usize) -> Dense {
    let t_s: Vec<f64> = (0..count)
        .map(|i| duration_s * i as f64 / (count - 1) as f64)
        .collect();
    let mut d = Dense {
        sigma: Vec::with_capacity(count),
        omega_rad_s: Vec::with_capacity(count),
        h_nms: Vec::with_capacity(count),
        u_nm: Vec::with_capacity(count),
        euler_deg: Vec::with_capacity(count),
        h_norm_nms: Vec::with_capacity(count),
        t_s: t_s.clone(),
    };
    for &t in &t_s {
        let x = plan.state_at_s(t);
        let u = plan.control_at_s(t);
        let sigma = nalgebra::Vector3::new(x[0], x[1], x[2]);
        let (yaw, pitch, roll) = model::euler321_from_dcm(&model::dcm(&sigma));
        d.sigma.push(v3(&x[0..3]));
        d.omega_rad_s.push(v3(&x[3..6]));
        d.h_nms.push(v3(&x[6..9]));
        d.u_nm.push([u[0], u[1], u[2]]);
        d.euler_deg
            .push([yaw.to_degrees(), pitch.to_degrees(), roll.to_degrees()]);
        d.h_norm_nms
            .push((x[6] * x[6] + x[7] * x[7] + x[8] * x[8]).sqrt());
    }
    d
}

/// Solve `p` (optionally starting on another mesh), sample, verify; adapt
/// the mesh when the problem allows it (see [`crate::refine`]).
pub fn run(p: Problem, nodes_per_segment: Option<Vec<usize>>, verbose: bool) -> Report {
    crate::refine::run(p, nodes_per_segment, verbose)
}

/// One solve on one mesh from a chosen initial guess.
pub fn run_with_guess(
    p: Problem,
    nodes_per_segment: Option<Vec<usize>>,
    kind: plan::GuessKind,
    verbose: bool,
) -> Report {
    let units = plan::Units::of(&p);
    let guess = plan::guess(&p, &units, kind);
    let settings = plan::settings(&p, verbose);
    run_from(p, nodes_per_segment, guess, &settings)
}

/// One solve on one mesh from `guess` (nondimensional).
pub fn run_from(
    p: Problem,
    nodes_per_segment: Option<Vec<usize>>,
    guess: zpm_solver::Guess,
    settings: &zpm_solver::Settings,
) -> Report {
    let plan = Plan::solve(&p, nodes_per_segment, Some(guess), settings);
    let dense = sample(&plan, p.maneuver.duration_s, DENSE_POINTS);
    let verification = verify::verify(&plan, &dense.t_s, &dense.h_norm_nms);
    let outcome = match plan.solution.status {
        zpm_solver::Status::Converged if verification.passed => Outcome::Converged,
        zpm_solver::Status::Converged => Outcome::NotVerified,
        zpm_solver::Status::SubproblemInfeasible => Outcome::SubproblemInfeasible,
        _ => Outcome::NotConverged,
    };
    let bounds = bounds::compute(&p);
    let time_s = plan.solution.timing.total;
    Report {
        problem: p,
        plan,
        dense,
        verification,
        outcome,
        bounds,
        time_s,
        stages: Vec::new(),
    }
}

impl Report {
    /// Largest `|h|` on the dense grid (N·m·s).
    pub fn peak_dense_nms(&self) -> f64 {
        self.dense.h_norm_nms.iter().copied().fold(0.0, f64::max)
    }

    /// `peak / k_min` (N·m·s per gyro).
    pub fn per_gyro_peak_nms(&self) -> f64 {
        self.peak_dense_nms() / self.problem.cmg.k_min
    }

    /// The analytic bound column of the problem's environment.
    pub fn bound_nms(&self) -> f64 {
        if self.problem.gravity_gradient {
            self.bounds.gravity_gradient.h0_min_nms
        } else {
            self.bounds.no_torque.h0_min_nms
        }
    }

    /// The summary (also the `--json` output).
    pub fn summary(&self) -> serde_json::Value {
        let s = &self.plan.solution;
        json!({
            "problem": self.problem.name,
            "status": self.outcome.as_str(s.status),
            "sqp_status": s.status.as_str(),
            "objective": self.plan.objective_si(),
            "peak_momentum_Nms": self.peak_dense_nms(),
            "peak_momentum_nodes_Nms": self.plan.peak_nodes_nms(),
            "propagated_peak_momentum_Nms": self.verification.propagated_peak_momentum_nms,
            "per_gyro_peak_Nms": self.per_gyro_peak_nms(),
            "k_min": self.problem.cmg.k_min,
            "analytic_bound_h0_Nms": self.bound_nms(),
            "bound_environment": if self.problem.gravity_gradient { "gravity-gradient" } else { "none" },
            "momentum_limit_Nms": self.plan.zocp.momentum_limit_nms,
            "verification": self.verification,
            "solver": self.solver_json(),
        })
    }

    fn solver_json(&self) -> serde_json::Value {
        let s = &self.plan.solution;
        json!({
            "iterations": s.iterations,
            "qp_iterations": s.qp_iterations,
            "time_s": self.time_s,
            "status": s.status.as_str(),
            "residuals": {
                "feasibility": s.residuals.feasibility,
                "stationarity": s.residuals.stationarity,
                "complementarity": s.residuals.complementarity,
            },
            "tolerance": self.problem.solver.tolerance,
            "nodes_per_segment": self.plan.zocp.mesh.nodes,
            "presolve": crate::refine::PresolveStage::of(s),
            "mesh_stages": self.stages,
            "timing_s": {
                "derivatives": s.timing.derivatives,
                "hessian": s.timing.hessian,
                "assembly": s.timing.assembly,
                "qp": s.timing.qp,
                "line_search": s.timing.line_search,
                "newton": s.timing.newton,
            },
        })
    }

    /// The trajectory file (MODEL.md §8).
    pub fn trajectory_json(&self) -> serde_json::Value {
        let sol = &self.plan.solution;
        let u = &self.plan.zocp.units;
        let states: Vec<[f64; 9]> = sol.states.iter().map(|x| self.plan.state_si(x)).collect();
        let t_states: Vec<f64> = sol.state_times.iter().map(|t| t * u.time_s()).collect();
        let t_controls: Vec<f64> = sol.node_times.iter().map(|t| t * u.time_s()).collect();
        let controls: Vec<[f64; 3]> = sol
            .controls
            .iter()
            .map(|c| {
                [
                    c[0] * u.torque_nm(),
                    c[1] * u.torque_nm(),
                    c[2] * u.torque_nm(),
                ]
            })
            .collect();
        json!({
            "problem": self.problem.spec,
            "status": self.outcome.as_str(sol.status),
            "objective": self.plan.objective_si(),
            "peak_momentum_Nms": self.peak_dense_nms(),
            "peak_momentum_nodes_Nms": self.plan.peak_nodes_nms(),
            "per_gyro_peak_Nms": self.per_gyro_peak_nms(),
            "states": {
                "t_s": t_states,
                "sigma": states.iter().map(|x| v3(&x[0..3])).collect::<Vec<_>>(),
                "omega_rad_s": states.iter().map(|x| v3(&x[3..6])).collect::<Vec<_>>(),
                "h_Nms": states.iter().map(|x| v3(&x[6..9])).collect::<Vec<_>>(),
            },
            "controls": { "t_s": t_controls, "u_Nm": controls },
            "dense": self.dense,
            "verification": self.verification,
            "bounds": self.bounds,
            "solver": self.solver_json(),
        })
    }

    /// The dense grid as CSV.
    pub fn csv(&self) -> String {
        let d = &self.dense;
        let mut s = String::from(
            "t_s,sigma1,sigma2,sigma3,omega1_rad_s,omega2_rad_s,omega3_rad_s,h1_Nms,h2_Nms,h3_Nms,\
             h_norm_Nms,u1_Nm,u2_Nm,u3_Nm,yaw_deg,pitch_deg,roll_deg\n",
        );
        for i in 0..d.t_s.len() {
            let row: Vec<String> = std::iter::once(d.t_s[i])
                .chain(d.sigma[i])
                .chain(d.omega_rad_s[i])
                .chain(d.h_nms[i])
                .chain([d.h_norm_nms[i]])
                .chain(d.u_nm[i])
                .chain(d.euler_deg[i])
                .map(|v| format!("{v:.12e}"))
                .collect();
            s += &row.join(",");
            s.push('\n');
        }
        s
    }

    /// Write `trajectory.json` and `trajectory.csv` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, ZpmError> {
        let js = dir.join("trajectory.json");
        let csv = dir.join("trajectory.csv");
        let text = serde_json::to_string(&self.trajectory_json()).unwrap_or_default() + "\n";
        write_atomic(&js, text.as_bytes())?;
        write_atomic(&csv, self.csv().as_bytes())?;
        Ok(vec![js, csv])
    }

    /// The human summary.
    pub fn text(&self) -> String {
        let s = &self.plan.solution;
        let v = &self.verification;
        let mut t = String::new();
        let headline = match self.outcome {
            Outcome::Converged => "converged, verified by propagation".to_string(),
            Outcome::NotVerified => {
                "converged, but propagation misses the target: NOT verified".to_string()
            }
            Outcome::SubproblemInfeasible => format!(
                "no path found: the linearised subproblems are infeasible and restoration cannot reduce the \
                 violation below {:.2e} (the problem is likely infeasible)",
                s.residuals.feasibility
            ),
            Outcome::NotConverged => format!("did NOT converge ({})", s.status.as_str()),
        };
        t += &format!("{}: {headline}\n", self.problem.name);
        if let Some(h0) = self.problem.cmg.h0_nms {
            let limit = self.plan.zocp.momentum_limit_nms.unwrap_or(f64::NAN);
            let verdict = match self.outcome {
                Outcome::Converged => "a ZPM path exists (the path below)",
                Outcome::SubproblemInfeasible => "no path found (subproblem proven infeasible)",
                _ => "no path found (the solve did not converge; existence undecided)",
            };
            t += &format!(
                "  hardware            h0 = {h0} N·m·s, |h| ≤ k_min·h0 = {limit:.2} N·m·s: {verdict}\n"
            );
        }
        let show = self.outcome != Outcome::SubproblemInfeasible;
        if show {
            t += &format!("  objective           {:.6}\n", self.plan.objective_si());
            t += &format!(
                "  peak |h|            {:.3} N·m·s dense, {:.3} nodes, {:.3} propagated\n",
                self.peak_dense_nms(),
                self.plan.peak_nodes_nms(),
                v.propagated_peak_momentum_nms
            );
            let b = self.bound_nms();
            t += &format!(
                "  per gyro            {:.3} N·m·s = peak / k_min ({}); analytic bound {:.3} ({}), ratio {:.4}\n",
                self.per_gyro_peak_nms(),
                self.problem.cmg.k_min,
                b,
                if self.problem.gravity_gradient {
                    "gravity gradient"
                } else {
                    "no torque"
                },
                self.per_gyro_peak_nms() / b
            );
            t += &format!(
                "  final errors        attitude {:.2e} (MRP, {:.2e}°), rate {:.2e} rad/s{}\n",
                v.final_attitude_error,
                v.final_attitude_error_deg,
                v.final_rate_error_rad_s,
                v.final_momentum_error_nms
                    .map(|e| format!(", momentum {e:.2e} N·m·s"))
                    .unwrap_or_default()
            );
            if let Some(f) = &v.failure {
                t += &format!("  propagation         {f}\n");
            }
            if self.outcome == Outcome::NotVerified {
                t += &format!(
                    "  hint                the collocated path is not accurate enough for open-loop \
                     propagation; try more nodes, e.g. --nodes {} (`zpm check` does so by itself)\n",
                    (4 * self.plan.zocp.mesh.total_nodes()).min(crate::problem::NODES_RANGE.1)
                );
            }
        }
        t += &format!(
            "  solver              {} SQP iterations ({} QP), {:.3} s, residuals: feasibility {:.1e}, stationarity {:.1e}, complementarity {:.1e} (tolerance {:.0e})\n",
            s.iterations,
            s.qp_iterations,
            self.time_s,
            s.residuals.feasibility,
            s.residuals.stationarity,
            s.residuals.complementarity,
            self.problem.solver.tolerance
        );
        let first_presolve = self
            .stages
            .first()
            .and_then(|st| st.presolve.clone())
            .or_else(|| crate::refine::PresolveStage::of(s));
        if let Some(pre) = first_presolve {
            t += &format!(
                "  presolve            {:?} LG nodes per segment: {}, {} SQP iterations, {:.3} s (included above){}\n",
                pre.nodes_per_segment,
                pre.status,
                pre.iterations,
                pre.time_s,
                if pre.used { "" } else { "; not used" }
            );
        }
        t += &format!(
            "  mesh                {:?} LG nodes per segment\n",
            self.plan.zocp.mesh.nodes
        );
        if self.stages.len() > 1 {
            for (i, st) in self.stages.iter().enumerate() {
                t += &format!(
                    "  mesh stage {}        {} × {} nodes{}: {}, {} iterations, final MRP error {:.2e}, {:.2} s\n",
                    i + 1,
                    st.nodes_per_segment.len(),
                    st.nodes_per_segment.iter().max().copied().unwrap_or(0),
                    if st.warm_start { " (warm)" } else { "" },
                    st.status,
                    st.iterations,
                    st.final_attitude_error,
                    st.time_s
                );
            }
        }
        t
    }
}
