//! The summary of a solve: the JSON of `--json` (and of the trajectory
//! file's `solver` block) and the text a user reads.

use std::fmt::Write as _;

use serde_json::json;

use crate::pipeline::refine::PresolveStage;
use crate::pipeline::verify::MAX_ATTITUDE_ERROR;
use crate::pipeline::{Solve, SolveStatus};

/// The summary (also the `--json` output).
pub fn summary(r: &Solve) -> serde_json::Value {
    let s = &r.plan.solution;
    json!({
        "problem": r.problem.name,
        "status": r.status,
        "sqp_status": s.status.as_str(),
        "objective": r.plan.objective_si(),
        "peak_momentum_Nms": r.peak_dense_nms(),
        "peak_momentum_nodes_Nms": r.plan.peak_nodes_nms(),
        "propagated_peak_momentum_Nms": r.verification.propagated_peak_momentum_nms,
        "per_gyro_peak_Nms": r.per_gyro_peak_nms(),
        "k_min": r.problem.cmg.k_min,
        "analytic_bound_h0_Nms": r.bound_nms(),
        "momentum_floor_Nms": r.momentum_floor_nms(),
        "peak_at_floor": r.peak_at_floor(),
        "bound_environment": if r.problem.gravity_gradient { "gravity-gradient" } else { "none" },
        "momentum_limit_Nms": r.plan.zocp.momentum_limit_nms,
        "peak_momentum_rate_Nm": r.dense.peak_hdot_nm(),
        "momentum_rate_limit_Nm": r.problem.constraints.momentum_rate_max_nm,
        "verification": r.verification,
        "solver": solver_json(r),
    })
}

/// The check of a fixed final CMG momentum against conservation, with how
/// the solve with that momentum free ended when the check refused the
/// problem (null when `h(Δt)` is free).
fn final_momentum_json(r: &Solve) -> serde_json::Value {
    let Some(c) = crate::analysis::bounds::end_momentum_check(&r.problem) else {
        return serde_json::Value::Null;
    };
    let mut v = c.to_json();
    v["free_final_status"] = json!(r.free_final_status);
    v
}

/// The `solver` block: iterations, residuals, mesh, stages, time split.
pub fn solver_json(r: &Solve) -> serde_json::Value {
    let s = &r.plan.solution;
    json!({
        "iterations": s.iterations,
        "qp_iterations": s.qp_iterations,
        "time_s": r.time_s,
        "status": s.status.as_str(),
        "residuals": {
            "feasibility": s.residuals.feasibility,
            "stationarity": s.residuals.stationarity,
            "complementarity": s.residuals.complementarity,
        },
        "tolerance": r.problem.solver.tolerance,
        "nodes_per_segment": r.plan.zocp.mesh.nodes,
        "presolve": PresolveStage::of(s),
        "mesh_history": r.mesh_history,
        "starts": r.starts,
        "steering": r.steering,
        "limit_check": r.limit_check,
        "drive_check": r.drive_check,
        "final_momentum_check": final_momentum_json(r),
        "timing_s": {
            "derivatives": s.timing.derivatives,
            "hessian": s.timing.hessian,
            "assembly": s.timing.assembly,
            "qp": s.timing.qp,
            "line_search": s.timing.line_search,
            "newton": s.timing.newton,
            "interior": s.timing.interior,
        },
    })
}

/// The first line: what happened.
fn headline(r: &Solve) -> String {
    let s = &r.plan.solution;
    match r.status {
        SolveStatus::Converged => "converged, verified by propagation".to_string(),
        SolveStatus::NotVerified if r.verification.passed => {
            let p = r.plan.optimised_peak_nms().unwrap_or(f64::NAN);
            let flown = r
                .peak_dense_nms()
                .max(r.verification.propagated_peak_momentum_nms);
            format!(
                "converged and flown as planned, but |h| exceeds the optimised peak {p:.3} N·m·s \
                 between the nodes ({flown:.3}, {:+.2} %, above {:.1} %): NOT verified as the optimum",
                100.0 * (flown / p - 1.0),
                100.0 * crate::pipeline::refine::PEAK_TOLERANCE
            )
        }
        SolveStatus::NotVerified => {
            "converged, but propagation misses the target: NOT verified".to_string()
        }
        SolveStatus::MeshBudget => format!(
            "converged and verified by propagation, but NOT mesh-converged: the refinement's \
             budget (transcription.max_nodes {}, at most {} meshes after the first) ran out with {}",
            r.problem.max_nodes,
            crate::pipeline::refine::MAX_MESH_ITERATIONS,
            unmet_tolerance(r)
        ),
        SolveStatus::PeakAboveLimit => format!(
            "no path within the momentum limit {:.3} N·m·s: the minimum-peak optimum without it \
             (converged, verified; the path below) needs {:.3} N·m·s",
            r.plan.zocp.momentum_limit_nms.unwrap_or(f64::NAN),
            r.plan.optimised_peak_nms().unwrap_or(f64::NAN)
        ),
        SolveStatus::DriveAboveLimit => format!(
            "no path within the drive limits ({}): the least scale of them at which the turn has \
             a path is {:.4} (converged, verified, without the momentum limit; the path below)",
            drive_limits(r, 1.0),
            r.drive_check
                .as_ref()
                .and_then(|c| c.least_scale)
                .unwrap_or(f64::NAN)
        ),
        SolveStatus::BelowMomentumFloor => {
            let f = floor(r);
            format!(
                "no path within the momentum limit {:.3} N·m·s: {} proves every path needs at \
                 least {:.3} N·m·s (the limited problem not searched); the path below is the \
                 minimum-peak solve without the limit ({})",
                r.plan.zocp.momentum_limit_nms.unwrap_or(f64::NAN),
                f.binding.reason(),
                f.floor_nms,
                r.limit_check
                    .as_ref()
                    .map_or("not run", |c| c.minimum_peak_status.as_str())
            )
        }
        SolveStatus::FinalMomentumUnreachable => {
            let c = crate::analysis::bounds::end_momentum_check(&r.problem);
            let (gap, impulse) = c.map_or((f64::NAN, f64::NAN), |c| (c.gap_nms, c.impulse_nms));
            let why = if impulse > 0.0 {
                format!(
                    "the fixed final CMG momentum is {gap:.3} N·m·s from the one conservation of \
                     angular momentum demands, more than the {impulse:.3} N·m·s the environment \
                     torques can change it by"
                )
            } else {
                format!(
                    "without environment torque, conservation of angular momentum fixes the final \
                     CMG momentum, and the fixed one is {gap:.3} N·m·s from it"
                )
            };
            format!(
                "no path exists: {why} (the problem not searched); the path below is the solve \
                 with h(Δt) free ({})",
                r.free_final_status.map_or("not run", SolveStatus::as_str)
            )
        }
        SolveStatus::SubproblemInfeasible => format!(
            "no path found: the linearised subproblems are infeasible and restoration cannot reduce the \
             violation below {:.2e} (the problem is likely infeasible)",
            s.residuals.feasibility
        ),
        _ => {
            // The solve's status first: a budget can end the refinement
            // between meshes, after a mesh whose SQP converged.
            let (solve, sqp) = (r.status.as_str(), s.status.as_str());
            if solve == sqp {
                format!("did NOT converge ({solve})")
            } else {
                format!("did NOT converge ({solve}; the SQP of the path's mesh: {sqp})")
            }
        }
    }
}

/// The problem's drive limits, each scaled by `scale`, in words.
fn drive_limits(r: &Solve, scale: f64) -> String {
    let c = &r.problem.constraints;
    let torque = c
        .torque_max_nm
        .map(|u| format!("|u| ≤ {:.3} N·m", scale * u));
    let rate = c
        .momentum_rate_max_nm
        .map(|m| format!("|dh/dt| ≤ {:.3} N·m", scale * m));
    torque
        .into_iter()
        .chain(rate)
        .collect::<Vec<_>>()
        .join(", ")
}

/// The momentum floor of the solve's problem.
fn floor(r: &Solve) -> crate::analysis::bounds::MomentumFloor {
    r.momentum_floor()
}

/// The largest segment error of the path's mesh (NaN without a history).
fn last_mesh_error(r: &Solve) -> f64 {
    r.answer_mesh().map_or(f64::NAN, |m| m.max_error)
}

/// What the answer's mesh leaves unmet: its collocation error above the
/// tolerance, or else its excess between the nodes above the allowed one.
fn unmet_tolerance(r: &Solve) -> String {
    let Some(m) = r.answer_mesh() else {
        return "no mesh recorded".to_string();
    };
    let excess_tolerance = crate::pipeline::refine::ph_settings(&r.problem).excess_tolerance;
    if m.max_error > m.tolerance || m.max_excess <= excess_tolerance {
        format!(
            "a segment's collocation error {:.1e} above the tolerance {:.0e}",
            m.max_error, m.tolerance
        )
    } else {
        format!(
            "a cone or path limit exceeded between the nodes by {:.1e} (at most {:.0e} allowed)",
            m.max_excess, excess_tolerance
        )
    }
}

/// The hardware verdict when the problem names `cmg.h0_Nms`.
fn hardware(r: &Solve) -> Option<String> {
    let h0 = r.problem.cmg.h0_nms?;
    let limit = r.plan.zocp.momentum_limit_nms.unwrap_or(f64::NAN);
    let verdict = match r.status {
        SolveStatus::Converged => "a ZPM path exists (the path below)",
        SolveStatus::SubproblemInfeasible => "no path found (subproblem proven infeasible)",
        SolveStatus::PeakAboveLimit => "no path: the minimum peak exceeds the limit",
        SolveStatus::DriveAboveLimit => "no path: the drive limits are below what the turn needs",
        SolveStatus::BelowMomentumFloor => {
            let f = floor(r);
            &format!(
                "no ZPM path exists within this limit: {} proves every path needs at least \
                 {:.2} N·m·s",
                f.binding.reason(),
                f.floor_nms
            )
        }
        SolveStatus::FinalMomentumUnreachable => {
            "no ZPM path exists: conservation of angular momentum contradicts the fixed final \
             momentum"
        }
        _ if r.flies_within_limit() => &format!(
            "a ZPM path exists (the path below flies within the limit, verified by propagation; \
             the solve ended {}, so it is not shown optimal)",
            r.status
        ),
        _ => "no path found (the solve did not converge; existence undecided)",
    };
    Some(format!(
        "  hardware            h0 = {h0} N·m·s, |h| ≤ k_min·h0 = {limit:.2} N·m·s: {verdict}\n"
    ))
}

/// Objective, peaks, the per-gyro figure against the bound, final errors.
fn path_lines(r: &Solve) -> String {
    let v = &r.verification;
    let mut t = String::new();
    let _ = writeln!(t, "  objective           {:.6}", r.plan.objective_si());
    let _ = writeln!(
        t,
        "  peak |h|            {:.3} N·m·s dense, {:.3} nodes, {:.3} propagated",
        r.peak_dense_nms(),
        r.plan.peak_nodes_nms(),
        v.propagated_peak_momentum_nms
    );
    let b = r.bound_nms();
    let _ = writeln!(
        t,
        "  per gyro            {:.3} N·m·s = peak / k_min ({}); analytic bound {:.3} ({}), ratio {:.4}",
        r.per_gyro_peak_nms(),
        r.problem.cmg.k_min,
        b,
        if r.problem.gravity_gradient {
            "gravity gradient"
        } else {
            "no torque"
        },
        r.per_gyro_peak_nms() / b
    );
    let f = floor(r);
    if f.floor_nms > 0.0 {
        let at_floor = match (r.peak_at_floor(), r.optimum_verified()) {
            (false, _) => "",
            (true, true) => ": the peak is within 0.1 % of the least any path can have",
            (true, false) => {
                ": the peak is within 0.1 % of the least any path can have (the rest of the \
                 objective is not shown optimal)"
            }
        };
        let _ = writeln!(
            t,
            "  momentum floor      {:.3} N·m·s: no path has a smaller peak ({}; docs/model.md \
             §6); peak / floor {:.4}{at_floor}",
            f.floor_nms,
            f.binding.reason(),
            r.peak_dense_nms() / f.floor_nms
        );
    }
    let _ = writeln!(
        t,
        "  final errors        attitude {:.2e} (MRP, {:.2e}°), rate {:.2e} rad/s{}",
        v.final_attitude_error,
        v.final_attitude_error_deg,
        v.final_rate_error_rad_s,
        v.final_momentum_error_nms
            .map(|e| format!(", momentum {e:.2e} N·m·s"))
            .unwrap_or_default()
    );
    if let Some(c) = crate::analysis::bounds::end_momentum_check(&r.problem) {
        let v = |x: [f64; 3]| format!("[{:.3}, {:.3}, {:.3}]", x[0], x[1], x[2]);
        let _ = writeln!(
            t,
            "  final momentum      fixed {} N·m·s; conservation without environment torque \
             demands {} N·m·s (body), {:.3e} N·m·s apart, against an impulse bound of {:.3e} \
             N·m·s",
            v(c.fixed_nms),
            v(c.conserved_nms),
            c.gap_nms,
            c.impulse_nms
        );
    }
    if let Some(limit) = r.problem.constraints.momentum_rate_max_nm {
        let _ = writeln!(
            t,
            "  momentum rate       max |dh/dt| {:.3} N·m (dense) against the limit {limit:.3} N·m",
            r.dense.peak_hdot_nm()
        );
    }
    if let Some(f) = &v.failure {
        let _ = writeln!(t, "  propagation         {f}");
    }
    if r.status == SolveStatus::NotVerified && v.passed {
        let _ = writeln!(
            t,
            "  hint                the mesh refinement stopped at {} nodes (transcription.max_nodes {}) \
             before the peak held between the nodes; raise transcription.max_nodes",
            r.plan.zocp.mesh.total_nodes(),
            r.problem.max_nodes
        );
    } else if let Some(g) = v.open_loop_amplification.filter(|g| {
        r.status == SolveStatus::NotVerified && g * last_mesh_error(r) > MAX_ATTITUDE_ERROR
    }) {
        let _ = writeln!(
            t,
            "  hint                open-loop flight of this control is unstable: ‖Φ(tf, 0)‖ = {g:.1e} bounds \
             how much a state error early in the path grows by the end, enough to turn the path's \
             collocation error (at most {:.1e} per segment) into the miss; shorten the maneuver or fly it \
             with feedback",
            last_mesh_error(r),
        );
    } else if r.status == SolveStatus::NotVerified {
        let _ = writeln!(
            t,
            "  hint                the collocated path is not accurate enough for open-loop \
             propagation; try more nodes, e.g. --nodes {}",
            (4 * r.plan.zocp.mesh.total_nodes()).min(crate::problem::NODES_RANGE.1)
        );
    }
    t
}

/// Iterations, time, residuals, the presolve, the mesh and its stages.
fn solver_lines(r: &Solve) -> String {
    let s = &r.plan.solution;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "  solver              {} SQP iterations ({} QP), {:.3} s, residuals: feasibility {:.1e}, stationarity {:.1e}, complementarity {:.1e} (tolerance {:.0e})",
        s.iterations,
        s.qp_iterations,
        r.time_s,
        s.residuals.feasibility,
        s.residuals.stationarity,
        s.residuals.complementarity,
        r.problem.solver.tolerance
    );
    if let Some(pre) = PresolveStage::of(s) {
        let _ = writeln!(
            t,
            "  presolve            {:?} LG nodes per segment: {}, {} SQP iterations, {:.3} s (included above){}",
            pre.nodes_per_segment,
            pre.status,
            pre.iterations,
            pre.time_s,
            if pre.used { "" } else { "; not used" }
        );
    }
    let mesh = &r.plan.zocp.mesh;
    let _ = writeln!(
        t,
        "  mesh                {} segments, {} LG nodes, degrees {:?}",
        mesh.segments(),
        mesh.total_nodes(),
        mesh.nodes
    );
    t += &starts_lines(r);
    t += &steer_lines(r);
    t += &history_lines(r);
    t += &limit_line(r);
    t += &drive_line(r);
    t
}

/// How the drive limits were settled, when the limited solve left them
/// open.
fn drive_line(r: &Solve) -> String {
    let Some(c) = &r.drive_check else {
        return String::new();
    };
    let found = c.least_scale.map_or_else(
        || "undecided".to_string(),
        |s| format!("s* = {s:.4} ({})", drive_limits(r, s)),
    );
    format!(
        "  drive check         within the limits the solve ended {}; least scale of the limits: \
         {}, {} ({:?}), {:.3} s\n",
        c.limited_status, c.least_scale_status, found, c.outcome, c.time_s
    )
}

/// How the momentum limit was settled, when the limited solve left it open.
fn limit_line(r: &Solve) -> String {
    let Some(c) = &r.limit_check else {
        return String::new();
    };
    let found = c
        .minimum_peak_nms
        .map_or_else(|| "undecided".to_string(), |p| format!("p* = {p:.3} N·m·s"));
    let limited = if c.outcome == crate::pipeline::limit::LimitOutcome::BelowFloor {
        format!(
            "{:.3} N·m·s is below the momentum floor {:.3} N·m·s, not searched",
            c.limit_nms, c.momentum_floor_nms
        )
    } else {
        format!(
            "within {:.3} N·m·s the solve ended {}",
            c.limit_nms, c.limited_status
        )
    };
    format!(
        "  limit check         {limited}; minimum peak without the limit: {}, {} ({:?}), {:.3} s\n",
        c.minimum_peak_status, found, c.outcome, c.time_s
    )
}

/// One line per start tried on the first mesh.
fn starts_lines(r: &Solve) -> String {
    let mut t = String::new();
    if r.starts.len() > 1 {
        for (i, st) in r.starts.iter().enumerate() {
            let how = match st.mirror_of {
                Some(m) => format!("mirror image of start {}, not solved", m + 1),
                None if st.status == SolveStatus::Skipped => {
                    "not used: start 1's peak is at the momentum floor".to_string()
                }
                None if st.status == SolveStatus::ScreenedOut => format!(
                    "{} iterations, stopped at the screening tolerance {:.0e}: more than {:.0} % above the lowest start",
                    st.iterations,
                    crate::pipeline::screen::SCREEN_TOLERANCE,
                    100.0 * crate::pipeline::screen::SCREEN_MARGIN
                ),
                None => format!("{} iterations", st.iterations),
            };
            let values = if st.status == SolveStatus::Skipped {
                String::new()
            } else {
                format!(
                    ", objective {:.6}, peak {:.3} N·m·s (nodes)",
                    st.objective, st.peak_nodes_nms
                )
            };
            let _ = writeln!(
                t,
                "  start {:<2}            {:?} {:?}: {}{values}, {how}{}",
                i + 1,
                st.start.guess,
                st.start.sense,
                st.status,
                if st.chosen { "  ← refined" } else { "" }
            );
        }
    }
    t
}

/// One line per steering round: the limit, what converged within it,
/// and what each release reached.
fn steer_lines(r: &Solve) -> String {
    let mut t = String::new();
    for (i, round) in r.steering.iter().enumerate() {
        let within = round
            .starts
            .iter()
            .filter(|s| s.mirror_of.is_none() && s.status.sqp_converged())
            .count();
        let how = if round.releases.is_empty() {
            "none released".to_string()
        } else {
            let last = round.releases.len() - 1;
            let tried: Vec<String> = round
                .releases
                .iter()
                .enumerate()
                .map(|(k, rel)| {
                    let steered = r.starts.get(rel.start).and_then(|s| {
                        round.starts.iter().find(|st| st.start == s.start)
                    });
                    format!(
                        "start {} ({}) {}, objective {:.6}; released: {}, objective {:.6}, peak {:.3} N·m·s (nodes), {} iterations{}",
                        rel.start + 1,
                        steered.map_or_else(String::new, |st| format!(
                            "{:?} {:?}",
                            st.start.guess, st.start.sense
                        )),
                        rel.steered_status,
                        steered.map_or(f64::NAN, |st| st.objective),
                        rel.status,
                        rel.objective,
                        rel.peak_nodes_nms,
                        rel.iterations,
                        if k == last && round.adopted {
                            format!(", below {:.6}  ← refined", rel.best_objective)
                        } else {
                            format!(", not below {:.6}", rel.best_objective)
                        }
                    )
                })
                .collect();
            tried.join("; then ")
        };
        let _ = writeln!(
            t,
            "  steer {:<2}            within |h| ≤ {:.3} N·m·s: {within} of {} steered starts converged, {how}, {:.3} s",
            i + 1,
            round.limit_nms,
            round.starts.len(),
            round.time_s
        );
    }
    t
}

/// One line per mesh of the refinement.
fn history_lines(r: &Solve) -> String {
    let mut t = String::new();
    for (i, m) in r.mesh_history.iter().enumerate() {
        let _ = writeln!(
            t,
            "  mesh {:<2}             {} segments, {} nodes{}: {}, {} iterations, max error {:.1e} (tolerance {:.0e}), peak {:.3} nodes / {:.3} dense, final MRP error {:.1e}",
            i + 1,
            m.nodes_per_segment.len(),
            m.nodes_per_segment.iter().sum::<usize>(),
            if m.warm_start { " (warm)" } else { "" },
            m.status,
            m.iterations,
            m.max_error,
            m.tolerance,
            m.peak_nodes_nms,
            m.peak_dense_nms,
            m.final_attitude_error
        );
    }
    t
}

/// The human summary.
pub fn text(r: &Solve) -> String {
    let mut t = format!("{}: {}\n", r.problem.name, headline(r));
    if let Some(h) = hardware(r) {
        t += &h;
    }
    if r.status != SolveStatus::SubproblemInfeasible {
        t += &path_lines(r);
    }
    t += &solver_lines(r);
    t
}
