//! Termination: the scaled KKT residuals, the convergence test at the
//! point a step reached, and the stall test.

use crate::multipliers::EqualityFit;
use crate::nlp::{Evaluation, Nlp};
use crate::qp::QpBackend;
use crate::sqp::Settings;
use crate::sqp::log::{IterationLog, Residuals, StepKind};
use crate::sqp::merit::inf_norm;

/// Scaled KKT residuals at the loaded point with the subproblem's
/// multipliers `z` (stationarity and complementarity divided by
/// `max(‖z‖∞, 100)/100`, as IPOPT scales them).
pub(crate) fn kkt_residuals(
    qp: &QpBackend,
    gradient: &[f64],
    z: &[f64],
    feasibility: f64,
) -> Residuals {
    let sd = (inf_norm(z).max(100.0)) / 100.0;
    let stat = inf_norm(&qp.lagrangian_gradient(gradient, z)) / sd;
    let mut comp: f64 = 0.0;
    for r in qp.ineq_rows() {
        comp = comp.max((z[r] * qp.b[r]).abs());
    }
    for blk in qp.cone_blocks() {
        let s: f64 = blk.clone().map(|r| z[r] * qp.b[r]).sum();
        comp = comp.max(s.abs());
    }
    Residuals {
        feasibility,
        stationarity: stat,
        complementarity: comp / sd,
    }
}

/// The KKT residuals at the loaded point `y` with the previous step's
/// subproblem duals `z`, their equality part refitted by least squares
/// (`argmin ‖∇f + Aᵀz‖₂` over the free-signed equality multipliers, the
/// bound and cone duals kept): `Some` with the residuals and the
/// multipliers when they meet the tolerance. Without the refit the step's
/// stationarity error `(H − P) d` — the constraint curvature the subproblem
/// Hessian leaves out — stays in the residual. The refit (one sparse
/// Cholesky of `J_E J_Eᵀ`) is only tried when feasibility and
/// complementarity already pass.
pub(crate) fn converged_at_step<P: Nlp>(
    nlp: &P,
    fit: &mut Option<Option<EqualityFit>>,
    qp: &QpBackend,
    ev: &Evaluation,
    mut z: Vec<f64>,
    feasibility: f64,
    settings: &Settings,
) -> Option<(Residuals, Vec<f64>)> {
    let tol = settings.tolerance;
    let first = kkt_residuals(qp, &ev.gradient, &z, feasibility);
    if first.feasibility > tol || first.complementarity > tol {
        return None;
    }
    if first.stationarity <= tol {
        return Some((first, z));
    }
    let r = qp.lagrangian_gradient(&ev.gradient, &z);
    let dl = fit
        .get_or_insert_with(|| EqualityFit::new(nlp))
        .as_ref()?
        .fit(&ev.jacobian, &r)?;
    for (zi, di) in z.iter_mut().zip(&dl) {
        *zi += di;
    }
    let kkt = kkt_residuals(qp, &ev.gradient, &z, feasibility);
    (kkt.max() <= tol).then_some((kkt, z))
}

/// No finite KKT residual of the last `window` iterations is below half
/// the one `window + 1` iterations back.
pub(crate) fn stalled(log: &[IterationLog], window: usize) -> bool {
    let Some(then) = log.len().checked_sub(window + 1).map(|i| log[i].kkt) else {
        return false;
    };
    let best = log[log.len() - window..]
        .iter()
        .map(|e| e.kkt)
        .filter(|k| k.is_finite())
        .fold(f64::INFINITY, f64::min);
    then.is_finite() && best > 0.5 * then
}

/// The last `window` iterations were all restoration steps, and the least
/// violation among them is not below half the least before them (there
/// must be some before them).
pub(crate) fn restoration_wandering(log: &[IterationLog], window: usize) -> bool {
    let Some(split) = log.len().checked_sub(window).filter(|&i| i > 0) else {
        return false;
    };
    let (head, tail) = log.split_at(split);
    let least = |part: &[IterationLog]| {
        part.iter()
            .map(|e| e.constraint_violation)
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min)
    };
    tail.iter().all(|e| e.kind == StepKind::Restoration)
        && least(head).is_finite()
        && least(tail) > 0.5 * least(head)
}

/// Iterations whose KKT residuals measure the convergence rate for the
/// hand-over to the interior-point finish: enough to tell a linear rate
/// from one iteration's noise, few enough to act on it early.
pub(crate) const HANDOVER_WINDOW: usize = 3;
/// Hand over when, at the measured rate, more than this many iterations
/// are left to the tolerance: a superlinear run is left alone.
pub(crate) const HANDOVER_ITERATIONS: f64 = 5.0;
/// Hand over only from points this feasible (scaled): from farther out the
/// interior-point method has no filter to keep it near the SQP's basin.
pub(crate) const HANDOVER_FEASIBILITY: f64 = 1e-4;

/// Whether the run converges linearly near a solution: the last
/// [`HANDOVER_WINDOW`] iterations took full steps from points within
/// [`HANDOVER_FEASIBILITY`], and at their KKT residuals' rate of decrease
/// more than [`HANDOVER_ITERATIONS`] are left to `tolerance`. Such a run
/// lacks the constraint curvature its subproblems leave out, which the
/// interior-point finish has.
pub(crate) fn converging_linearly(log: &[IterationLog], tolerance: f64) -> bool {
    let Some(i0) = log.len().checked_sub(HANDOVER_WINDOW + 1) else {
        return false;
    };
    let then = log[i0].kkt;
    let tail = &log[i0 + 1..];
    let near = tail.iter().all(|e| {
        e.kkt.is_finite() && e.step_length >= 0.99 && e.constraint_violation <= HANDOVER_FEASIBILITY
    });
    let now = log[log.len() - 1].kkt;
    if !(near && then.is_finite() && then > 0.0 && now > tolerance) {
        return false;
    }
    let rate = (now / then).powf(1.0 / HANDOVER_WINDOW as f64);
    rate >= 1.0 || (tolerance / now).ln() / rate.ln() > HANDOVER_ITERATIONS
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log(kkt: &[f64]) -> Vec<IterationLog> {
        kkt.iter()
            .enumerate()
            .map(|(i, &k)| IterationLog {
                iteration: i + 1,
                objective: 0.0,
                constraint_violation: 0.0,
                kkt: k,
                step_norm: 0.0,
                step_length: 1.0,
                qp_iterations: 0,
                milliseconds: 0.0,
                kind: StepKind::Subproblem,
            })
            .collect()
    }

    #[test]
    fn a_run_is_stalled_when_its_kkt_residual_does_not_halve_over_the_window() {
        // Too short to judge.
        assert!(!stalled(&log(&[1.0, 1.0, 1.0]), 3));
        // Flat over the window.
        assert!(stalled(&log(&[1.0, 0.9, 0.8, 0.7]), 3));
        // Halved once in the window (a later rise does not matter).
        assert!(!stalled(&log(&[1.0, 0.9, 0.4, 0.8]), 3));
        // Restoration steps (no KKT residual) are no progress.
        assert!(stalled(&log(&[1.0, f64::NAN, f64::NAN, 0.6]), 3));
        // Judged on the last window only.
        assert!(stalled(&log(&[10.0, 1.0, 0.9, 0.8, 0.7]), 3));
    }

    #[test]
    fn a_restoration_wanders_when_its_violation_does_not_halve_over_the_window() {
        let restoring = |viol: &[f64]| {
            let mut l = log(&vec![f64::NAN; viol.len()]);
            for (e, &v) in l.iter_mut().zip(viol) {
                e.constraint_violation = v;
                e.kind = StepKind::Restoration;
            }
            l
        };
        // Nothing before the window to compare with.
        assert!(!restoration_wandering(&restoring(&[1.0, 0.9, 0.8]), 3));
        // Up and down about the same level.
        assert!(restoration_wandering(
            &restoring(&[0.3, 0.2, 0.25, 0.21, 0.24]),
            3
        ));
        // Halved within the window.
        assert!(!restoration_wandering(
            &restoring(&[0.3, 0.2, 0.25, 0.09, 0.24]),
            3
        ));
        // A subproblem step in the window.
        let mut mixed = restoring(&[0.3, 0.2, 0.25, 0.21, 0.24]);
        mixed[3].kind = StepKind::Subproblem;
        assert!(!restoration_wandering(&mixed, 3));
    }

    #[test]
    fn a_run_converging_linearly_near_a_solution_is_handed_over() {
        let tol = 1e-8;
        // Too short to judge.
        assert!(!converging_linearly(&log(&[1e-5, 0.9e-5, 0.8e-5]), tol));
        // Rate 0.9 per iteration, now 7.3e-6: about 63 iterations left.
        assert!(converging_linearly(
            &log(&[1e-5, 0.9e-5, 0.81e-5, 0.729e-5]),
            tol
        ));
        // No decrease at all near a solution.
        assert!(converging_linearly(&log(&[1e-5, 1e-5, 1.1e-5, 1e-5]), tol));
        // Rate 0.1 per iteration: one left, superlinear enough.
        assert!(!converging_linearly(&log(&[1e-4, 1e-5, 1e-6, 1e-7]), tol));
        // A restoration step (no KKT residual) in the window.
        assert!(!converging_linearly(
            &log(&[1e-5, 0.9e-5, f64::NAN, 0.729e-5]),
            tol
        ));
        // Already converged.
        assert!(!converging_linearly(&log(&[1e-8, 1e-8, 1e-8, 1e-9]), tol));
        // A cut step in the window: still globalising.
        let mut cut = log(&[1e-5, 0.9e-5, 0.81e-5, 0.729e-5]);
        cut[2].step_length = 0.5;
        assert!(!converging_linearly(&cut, tol));
        // Far from feasible.
        let mut far = log(&[1e-5, 0.9e-5, 0.81e-5, 0.729e-5]);
        far[3].constraint_violation = 1e-2;
        assert!(!converging_linearly(&far, tol));
    }
}
