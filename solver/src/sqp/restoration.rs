//! Restoration when a subproblem is infeasible (its linearisation is
//! inconsistent): a step of the elastic subproblem that reduces the ℓ1
//! violation, or "subproblem infeasible" when none can.

use std::time::Instant;

use crate::nlp::{Evaluation, Nlp};
use crate::qp::{KktSolver, QpBackend, QpStatus};
use crate::sqp::log::{IterationLog, StepKind};
use crate::sqp::merit::{Merit, inf_norm};
use crate::sqp::settings::inexact_tolerance;
use crate::sqp::subproblem::Subproblem;
use crate::sqp::{Flow, Sqp, Start, along};
use crate::status::Status;

/// The elastic (ℓ1-relaxed) subproblem used when the linearisation is
/// inconsistent: slacks `v, w ≥ 0` on the equalities and `t ≥ 0` on the
/// inequalities, `min ½dᵀPd + gᵀd + ρ_e Σ(v + w + t)`; bounds and cones stay
/// exact. Its optimal slack sum is the least linearised violation.
pub(crate) struct Elastic {
    pub(crate) qp: QpBackend,
    n: usize,
    n_slack: usize,
    slack_jac: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl Elastic {
    /// The elastic subproblem of `nlp` on its Hessian pattern.
    pub(crate) fn new<P: Nlp>(nlp: &P, kkt: KktSolver, tol: f64) -> Self {
        let dims = nlp.dims();
        let (n, m_eq, m_ineq) = (dims.n, dims.m_eq, dims.m_ineq);
        let (p_rows, p_cols) = nlp.hessian_pattern();
        let n_slack = 2 * m_eq + m_ineq;
        let (jac_rows, jac_cols) = nlp.jacobian_pattern();
        let mut rows = jac_rows.to_vec();
        let mut cols = jac_cols.to_vec();
        let mut slack_jac = Vec::with_capacity(n_slack);
        for r in 0..m_eq {
            rows.extend([r, r]);
            cols.extend([n + r, n + m_eq + r]);
            slack_jac.extend([-1.0, 1.0]);
        }
        for i in 0..m_ineq {
            rows.push(m_eq + i);
            cols.push(n + 2 * m_eq + i);
            slack_jac.push(-1.0);
        }
        let mut lower = nlp.lower().to_vec();
        let mut upper = nlp.upper().to_vec();
        lower.extend(std::iter::repeat_n(0.0, n_slack));
        upper.extend(std::iter::repeat_n(f64::INFINITY, n_slack));
        let mut hr = p_rows.to_vec();
        let mut hc = p_cols.to_vec();
        hr.extend(n..n + n_slack);
        hc.extend(n..n + n_slack);
        let qp = QpBackend::new(
            n + n_slack,
            m_eq,
            m_ineq,
            &rows,
            &cols,
            &lower,
            &upper,
            nlp.cones(),
            &hr,
            &hc,
            kkt,
            tol,
            false,
        );
        Self {
            qp,
            n,
            n_slack,
            slack_jac,
            lower,
            upper,
        }
    }

    /// Solve at `y`; returns the step, the duals of the constraint rows and
    /// the least linearised ℓ1 violation, with the interior-point
    /// iterations.
    fn solve(
        &mut self,
        hess: &[f64],
        ev: &Evaluation,
        y: &[f64],
        rho: f64,
        prox: f64,
    ) -> Option<(Vec<f64>, Vec<f64>, f64, u32)> {
        let mut h = hess.to_vec();
        h.extend(std::iter::repeat_n(prox, self.n_slack));
        let mut g = ev.gradient.clone();
        g.extend(std::iter::repeat_n(rho, self.n_slack));
        let mut j = ev.jacobian.clone();
        j.extend_from_slice(&self.slack_jac);
        let mut ye = y.to_vec();
        ye.extend(std::iter::repeat_n(0.0, self.n_slack));
        self.qp
            .load(&h, &g, &j, &ev.constraints, &ye, &self.lower, &self.upper);
        let sol = self.qp.solve();
        if sol.status != QpStatus::Solved {
            return None;
        }
        let slack: f64 = sol.d[self.n..].iter().map(|v| v.max(0.0)).sum();
        Some((sol.d[..self.n].to_vec(), sol.z, slack, sol.iterations))
    }
}

/// An elastic subproblem solved at the current point.
pub(crate) struct ElasticStep {
    /// The step in the NLP's variables.
    d: Vec<f64>,
    /// The duals of the constraint rows (and the rest of Clarabel's).
    z: Vec<f64>,
    /// The least linearised ℓ1 violation (the slack sum).
    lin_viol: f64,
    /// Its interior-point iterations.
    its: u32,
    /// The proximal weight it was solved with.
    prox: f64,
    /// The interior-point tolerance it was solved to.
    tol: f64,
}

/// A restoration step worked out by [`Sqp::plan`], not yet taken.
enum Plan {
    /// The run stops as infeasible: no first-order reduction of the
    /// violation, no accepted step, or too many steps without progress (then
    /// with the point that step reached and its evaluation).
    Stop(Option<(Vec<f64>, Evaluation)>),
    /// The step to `y` of length `alpha`; `stall` the new count of steps
    /// without progress.
    Step {
        y: Vec<f64>,
        alpha: f64,
        stall: usize,
    },
}

/// A restoration step is followed by the elastic subproblem first when the
/// previous one's least linearised violation was above this share of the
/// violation: a linearisation that cannot come within it of feasibility is
/// infeasible, and the normal subproblem's proof of that is saved.
const ELASTIC_FIRST_SHARE: f64 = 1e-4;

/// The interior-point tolerance of the elastic subproblem at a point of
/// scaled violation `viol_inf` ([`inexact_tolerance`] of it), or `tight`
/// without inexact subproblems. Reason: a restoration step only has to
/// reduce the violation, so its accuracy follows the violation as the
/// normal subproblem's follows the KKT residual.
fn elastic_tolerance(viol_inf: f64, tight: f64, inexact: bool) -> f64 {
    if inexact && viol_inf.is_finite() {
        inexact_tolerance(viol_inf, tight)
    } else {
        tight
    }
}

impl<P: Nlp> Sqp<'_, P> {
    /// The elastic subproblem at the current point with Hessian values
    /// `hess` (the NLP's pattern), timed; `None` when it is not solved.
    fn elastic_step(&mut self, hess: &[f64], viol_inf: f64) -> Option<ElasticStep> {
        let clock = Instant::now();
        if self.ws.elastic.is_none() {
            let mut el = Elastic::new(&*self.nlp, self.settings.kkt_solver, self.qp_tol);
            el.qp.set_refinement(self.settings.kkt_refinement);
            self.ws.elastic = Some(el);
        }
        let rho_e = 1e3 * self.st.merit.rho.max(1.0);
        let prox = self.st.prox;
        let tol = elastic_tolerance(viol_inf, self.qp_tol, self.settings.inexact_subproblems);
        let el = self.ws.elastic.as_mut()?;
        el.qp.set_tolerance(tol);
        let solved = el.solve(hess, &self.ev, &self.y, rho_e, prox);
        self.run.timing.qp += clock.elapsed().as_secs_f64();
        let (d, z, lin_viol, its) = solved?;
        self.run.qp_iterations += u64::from(its);
        Some(ElasticStep {
            d,
            z,
            lin_viol,
            its,
            prox,
            tol,
        })
    }

    /// Whether the elastic solution `step` shows the linearisation at the
    /// current point inconsistent beyond doubt: its least linearised
    /// violation above [`ELASTIC_FIRST_SHARE`] of the violation and above
    /// the slack sum the elastic subproblem's own tolerance could leave on
    /// a consistent one (each slack within it).
    fn clearly_inconsistent(&self, step: &ElasticStep, viol_l1: f64) -> bool {
        let floor = self
            .ws
            .elastic
            .as_ref()
            .map_or(f64::INFINITY, |el| el.n_slack as f64 * step.tol);
        step.lin_viol > ELASTIC_FIRST_SHARE * viol_l1 && step.lin_viol > floor
    }

    /// After a restoration step whose linearisation stayed clearly
    /// inconsistent ([`Settings::elastic_first`]): the elastic subproblem
    /// first, and its restoration step where it is still so and the step
    /// does not stop the run (`Some`). Otherwise the iteration goes on with
    /// the normal subproblem, the elastic solution kept for the restoration
    /// should that be infeasible. Reasons: while a run restores, proving
    /// each normal subproblem infeasible costs about as many interior-point
    /// iterations as the elastic subproblem itself; a run only stops as
    /// infeasible after a proof.
    pub(crate) fn elastic_first(&mut self, start: &Start) -> Option<Flow> {
        self.st.elastic_step = None;
        if !std::mem::take(&mut self.st.elastic_first) || self.ws.exact_curvature.is_some() {
            return None;
        }
        // The normal subproblem's Hessian (`Sqp::hessian_model` without the
        // exact curvature, which this rule leaves out).
        let lam_h = self.model_multipliers();
        let clock = Instant::now();
        let hess = self.nlp.hessian(&self.y, &lam_h, self.st.prox, true);
        self.run.timing.hessian += clock.elapsed().as_secs_f64();
        let step = self.elastic_step(&hess, start.viol_inf)?;
        if self.clearly_inconsistent(&step, start.viol_l1) {
            let plan = self.plan(start, &step);
            if !matches!(plan, Plan::Stop(_)) {
                return Some(self.take(start, step, plan, 0));
            }
        }
        self.st.elastic_step = Some(step);
        None
    }

    /// The interior-point iterations of an elastic solution kept by
    /// [`Sqp::elastic_first`] and not used this iteration (for the log).
    pub(crate) fn unused_elastic_iterations(&mut self) -> u32 {
        self.st.elastic_step.take().map_or(0, |e| e.its)
    }

    /// One restoration step from the current point (the infeasible
    /// subproblem `sub`): the elastic step with a backtracking search on
    /// the ℓ1 violation alone.
    pub(crate) fn restoration(&mut self, start: &Start, sub: Subproblem) -> Flow {
        let iter = start.iter;
        let prox = self.st.prox;
        let mut normal_its = sub.qp_its;
        let kept = match self.st.elastic_step.take() {
            Some(e) if sub.which == 0 && e.prox == prox => Some(e),
            Some(e) => {
                normal_its += e.its;
                None
            }
            None => None,
        };
        let step = match kept {
            Some(step) => step,
            None => {
                // On the NLP's pattern (the objective's curvature when the
                // subproblem had the exact one).
                let hess = if sub.which == 0 {
                    sub.hess
                } else {
                    let mcon = self.nlp.dims().rows();
                    self.nlp
                        .hessian(&self.y, &vec![0.0; mcon], self.st.prox, true)
                };
                let Some(step) = self.elastic_step(&hess, start.viol_inf) else {
                    return Flow::Stop(Status::NumericalError, iter);
                };
                step
            }
        };
        let plan = self.plan(start, &step);
        self.take(start, step, plan, normal_its)
    }

    /// The restoration step along the elastic solution `step`, worked out
    /// without changing the run.
    fn plan(&mut self, start: &Start, step: &ElasticStep) -> Plan {
        // No first-order reduction of the violation is possible: a
        // stationary point of the infeasibility.
        let viol_l1 = start.viol_l1;
        if step.lin_viol >= (1.0 - 1e-6) * viol_l1 {
            return Plan::Stop(None);
        }
        let Some((y, alpha)) = self.restoration_search(&step.d, viol_l1, viol_l1 - step.lin_viol)
        else {
            return Plan::Stop(None);
        };
        // Restoration that no longer reduces the violation has found a
        // local minimiser of the infeasibility.
        let te = self.nlp.evaluate(&y, false);
        let (new_l1, _) = Merit::violation(&*self.nlp, &te.constraints, &y);
        let stall = if new_l1 > (1.0 - 1e-3) * viol_l1 {
            self.st.restoration_stall + 1
        } else {
            0
        };
        if stall >= self.settings.restoration_stall_steps.max(1) {
            return Plan::Stop(Some((y, te)));
        }
        Plan::Step { y, alpha, stall }
    }

    /// Take the planned restoration step (after `normal_its`
    /// interior-point iterations on the normal subproblem).
    fn take(&mut self, start: &Start, step: ElasticStep, plan: Plan, normal_its: u32) -> Flow {
        let iter = start.iter;
        let (y_new, alpha, stall) = match plan {
            Plan::Stop(reached) => {
                if let Some((y, te)) = reached {
                    self.y = y;
                    self.ev = te;
                }
                return Flow::Stop(Status::SubproblemInfeasible, iter);
            }
            Plan::Step { y, alpha, stall } => (y, alpha, stall),
        };
        self.st.restoration_stall = stall;
        let entry = self.entry(start, f64::NAN, StepKind::Restoration);
        self.run.record(IterationLog {
            step_norm: inf_norm(&step.d),
            step_length: alpha,
            qp_iterations: normal_its + step.its,
            ..entry
        });
        self.y = y_new;
        let mcon = self.nlp.dims().rows();
        self.lambda.copy_from_slice(&step.z[..mcon]);
        self.ev = self.nlp.evaluate(&self.y, true);
        if !self.ev.is_finite() {
            return Flow::Stop(Status::NumericalError, iter);
        }
        self.st.elastic_first =
            self.settings.elastic_first && self.clearly_inconsistent(&step, start.viol_l1);
        Flow::Next
    }

    /// Backtrack along `d` until the ℓ1 violation falls by an Armijo share
    /// of the predicted `pred` below `viol_l1`.
    fn restoration_search(
        &mut self,
        d: &[f64],
        viol_l1: f64,
        pred: f64,
    ) -> Option<(Vec<f64>, f64)> {
        let mut alpha = 1.0;
        while alpha >= self.settings.min_step {
            let trial = along(&self.y, d, alpha);
            let te = self.nlp.evaluate(&trial, false);
            let (tv, _) = Merit::violation(&*self.nlp, &te.constraints, &trial);
            if tv.is_finite() && tv <= viol_l1 - self.settings.armijo * alpha * pred {
                return Some((trial, alpha));
            }
            alpha *= 0.5;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sqp::settings::{INEXACT_QP_FACTOR, INEXACT_QP_TOL_MAX};

    #[test]
    fn the_elastic_tolerance_follows_the_violation_within_its_range() {
        let tight = 1e-9;
        // Far from feasibility: the loosest.
        assert_eq!(elastic_tolerance(2.0, tight, true), INEXACT_QP_TOL_MAX);
        // In between: a share of the violation.
        let t = elastic_tolerance(1e-4, tight, true);
        assert!((t - INEXACT_QP_FACTOR * 1e-4).abs() < 1e-20, "{t}");
        // Near feasibility, without inexact subproblems, or with no
        // violation to measure: tight.
        assert_eq!(elastic_tolerance(1e-8, tight, true), tight);
        assert_eq!(elastic_tolerance(2.0, tight, false), tight);
        assert_eq!(elastic_tolerance(f64::NAN, tight, true), tight);
    }
}
