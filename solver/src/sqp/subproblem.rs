//! The conic subproblem of an iteration: its Hessian model, loading into
//! the backend, the convergence test at the loaded point, the Newton step
//! tried before it, the solve, and its retries (more proximal weight after
//! an unbounded or failed solve; again with the screened cones a step came
//! near).

use std::time::Instant;

use crate::nlp::Nlp;
use crate::qp::{QpSolution, QpStatus};
use crate::sqp::log::StepKind;
use crate::sqp::newton_phase::NewtonPhase;
use crate::sqp::settings::{INEXACT_KKT_MIN, inexact_tolerance};
use crate::sqp::termination::{converged_at_step, kkt_residuals};
use crate::sqp::{Flow, HessianModel, Sqp, Start, diagonal, step_norm};
use crate::status::Status;

/// Retries of an unbounded or failed subproblem, each with a thousandfold
/// proximal weight.
const RETRIES: usize = 3;

/// A solved (or finally failed) subproblem.
pub(crate) struct Subproblem {
    /// Its Hessian values (the backend's pattern order).
    pub(crate) hess: Vec<f64>,
    /// The backend that solved it (1: exact curvature).
    pub(crate) which: usize,
    pub(crate) sol: QpSolution,
    /// Interior-point iterations spent on it this iteration.
    pub(crate) qp_its: u32,
    /// Filled by [`Sqp::measure`]: `‖d‖∞`, the tight-solve flag and the
    /// cones to hold in a Newton step at the next iteration.
    pub(crate) step_norm: f64,
    pub(crate) tight: bool,
    pub(crate) newton_next: Option<(Vec<usize>, Vec<f64>)>,
    /// The step and its duals (after [`Sqp::measure`]).
    pub(crate) d: Vec<f64>,
    pub(crate) z: Vec<f64>,
}

impl<P: Nlp> Sqp<'_, P> {
    /// Inexact subproblems far from the solution: the interior-point
    /// tolerance follows the last KKT residual, down to the final one.
    fn set_subproblem_tolerance(&mut self) {
        if !self.settings.inexact_subproblems {
            return;
        }
        let loose = if self.st.last_kkt >= INEXACT_KKT_MIN {
            inexact_tolerance(self.st.last_kkt, self.qp_tol)
        } else {
            self.qp_tol
        };
        for qp in &mut self.ws.backends {
            qp.set_tolerance(loose);
        }
    }

    /// The subproblem at the current point, or the flow when the iteration
    /// ended before it was solved (converged at the loaded point, a Newton
    /// step taken, non-finite values after it).
    pub(crate) fn subproblem(&mut self, start: &Start) -> Result<Subproblem, Flow> {
        let lam_h = self.model_multipliers();
        let mut q = self.ev.gradient.clone();
        self.set_subproblem_tolerance();
        let mut qp_its = 0;
        let mut retries = 0;
        loop {
            let (hess, which) = self.hessian_model(&lam_h, &mut q);
            let clock = Instant::now();
            self.ws.backends[which].load(
                &hess,
                &q,
                &self.ev.jacobian,
                &self.ev.constraints,
                &self.y,
                self.nlp.lower(),
                self.nlp.upper(),
            );
            self.run.timing.assembly += clock.elapsed().as_secs_f64();
            if let Some(flow) = self.converged_at_loaded_point(start, which) {
                return Err(flow);
            }
            if retries == 0
                && let Some(set) = self.st.newton_set.take()
                && let NewtonPhase::Taken(flow) = self.newton_phase(start, which, set)
            {
                return Err(flow);
            }
            let sol = self.solve_loaded(which);
            qp_its += sol.iterations;
            if sol.status == QpStatus::Solved && self.release_near_step(&sol.d) {
                continue;
            }
            if !matches!(sol.status, QpStatus::Unbounded | QpStatus::Failed) || retries == RETRIES {
                return Ok(Subproblem {
                    hess,
                    which,
                    sol,
                    qp_its,
                    step_norm: 0.0,
                    tight: false,
                    newton_next: None,
                    d: Vec::new(),
                    z: Vec::new(),
                });
            }
            self.st.prox = (self.st.prox * 1e3).max(1e-6);
            retries += 1;
        }
    }

    /// The multipliers the NLP's Hessian model is evaluated with: the
    /// current ones for the Lagrangian model, zero for the objective's
    /// curvature (and for the exact model, whose constraint curvature is
    /// added apart).
    pub(crate) fn model_multipliers(&self) -> Vec<f64> {
        match self.settings.hessian {
            HessianModel::Lagrangian => self.lambda.clone(),
            HessianModel::Objective | HessianModel::Exact => vec![0.0; self.lambda.len()],
        }
    }

    /// The subproblem Hessian and gradient `q`: the exact curvature when
    /// its gate is open and it passes the convexity test (backend 1), else
    /// the NLP's model (backend 0).
    fn hessian_model(&mut self, lam_h: &[f64], q: &mut [f64]) -> (Vec<f64>, usize) {
        let clock = Instant::now();
        let ws = &mut self.ws;
        let exact = match ws.exact_curvature.as_mut() {
            Some(ec) if ws.exact_gate.open() => {
                let c = ec.values(
                    &mut *self.nlp,
                    &self.ev,
                    &self.y,
                    &self.lambda,
                    &self.st.held_cones,
                    self.st.prox,
                );
                ws.exact_gate.tested(c.is_some());
                c
            }
            _ => None,
        };
        let (hess, which) = match exact {
            Some(curvature) => {
                for ((qi, g), s) in q
                    .iter_mut()
                    .zip(&self.ev.gradient)
                    .zip(&curvature.gradient_shift)
                {
                    *qi = g + s;
                }
                (curvature.hessian, 1)
            }
            None => {
                q.copy_from_slice(&self.ev.gradient);
                let h = self.nlp.hessian(&self.y, lam_h, self.st.prox, true);
                (h, 0)
            }
        };
        if self.settings.newton_kkt.is_some() {
            self.st.newton_metric = diagonal(self.nlp.dims().n, &ws.diagonals[which], &hess);
        }
        if which == 1 {
            let held: Vec<usize> = self.st.held_cones.iter().map(|&(j, _)| j).collect();
            ws.backends[which].set_linearized(&held);
        }
        self.run.timing.hessian += clock.elapsed().as_secs_f64();
        (hess, which)
    }

    /// Convergence at the point the last step reached, with that step's
    /// subproblem multipliers (equality ones refitted by least squares): a
    /// KKT residual of the problem itself, so no further subproblem is
    /// needed to confirm it.
    fn converged_at_loaded_point(&mut self, start: &Start, which: usize) -> Option<Flow> {
        let zs = self.st.z_step.take()?;
        let (kkt, zc) = converged_at_step(
            &*self.nlp,
            &mut self.ws.fit,
            &self.ws.backends[which],
            &self.ev,
            zs,
            start.viol_inf,
            self.settings,
        )?;
        self.run.residuals = kkt;
        let entry = self.entry(start, kkt.max(), StepKind::Converged);
        self.run.record(entry);
        let mcon = self.nlp.dims().rows();
        self.lambda.copy_from_slice(&zc[..mcon]);
        Some(Flow::Stop(Status::Converged, start.iter - 1))
    }

    /// Solve the loaded subproblem, duals in the exact cones' form.
    fn solve_loaded(&mut self, which: usize) -> QpSolution {
        let clock = Instant::now();
        let qp = &mut self.ws.backends[which];
        let mut sol = qp.solve();
        qp.exact_form_duals(&self.y, &mut sol.z);
        self.run.timing.qp += clock.elapsed().as_secs_f64();
        sol
    }

    /// Put back the screened cones the step `d` comes near; whether any
    /// was (then the subproblem is solved again with them).
    fn release_near_step(&mut self, d: &[f64]) -> bool {
        let reached: Vec<f64> = self.y.iter().zip(d).map(|(a, b)| a + b).collect();
        let released = self.ws.screening.release(&*self.nlp, &reached);
        if released == 0 {
            return false;
        }
        self.ws.screening.apply(&mut self.ws.backends);
        if self.settings.verbose {
            eprintln!(
                "     {released} screened cones put back (the step came near them), \
                 subproblem solved again"
            );
        }
        true
    }

    /// The step's KKT residuals, solving an inexact subproblem again
    /// tightly when they look converged; the last KKT residual, the exact
    /// gate's record, and the items a Newton step at the next iteration
    /// would hold (when the subproblem holds no bound and
    /// this iteration did not follow a refused Newton step).
    pub(crate) fn measure(&mut self, start: &Start, mut sub: Subproblem) -> Subproblem {
        let qp = &mut self.ws.backends[sub.which];
        let (mut d, mut z) = (
            std::mem::take(&mut sub.sol.d),
            std::mem::take(&mut sub.sol.z),
        );
        let mut kkt = kkt_residuals(qp, &self.ev.gradient, &z, start.viol_inf);
        let mut tight = qp.tolerance() <= self.qp_tol;
        if !tight && kkt.max() <= 10.0 * self.settings.tolerance {
            qp.set_tolerance(self.qp_tol);
            let again = qp.solve();
            sub.qp_its += again.iterations;
            self.run.qp_iterations += u64::from(again.iterations);
            if again.status == QpStatus::Solved {
                (d, z) = (again.d, again.z);
                kkt = kkt_residuals(qp, &self.ev.gradient, &z, start.viol_inf);
                tight = true;
            }
        }
        self.run.residuals = kkt;
        self.st.last_kkt = kkt.max();
        self.ws.exact_gate.record(sub.which == 1, self.st.last_kkt);
        sub.newton_next = self.settings.newton_kkt.and_then(|t| {
            // Held items: the active inequality rows, then the active
            // cones (`m_ineq + c`); an active bound is not a Newton item.
            let active = qp.active_set(&d, &z);
            let m_ineq = self.nlp.dims().m_ineq;
            let (rows, bounds) = active.rows.split_at(m_ineq);
            let flags = rows.iter().chain(&active.cones);
            let held: Vec<usize> = flags.enumerate().filter(|p| *p.1).map(|p| p.0).collect();
            let ready = self.st.last_kkt < t
                && start.iter > self.st.newton_failed_at
                && !bounds.iter().any(|&a| a);
            ready.then(|| {
                let (row0, blocks) = (qp.ineq_rows().start, qp.cone_blocks());
                let dual = |i: usize| match i.checked_sub(m_ineq) {
                    None => z[row0 + i],
                    Some(c) => z[blocks[c].start],
                };
                let mu = held.iter().map(|&i| dual(i)).collect();
                (held, mu)
            })
        });
        sub.step_norm = step_norm(&d);
        sub.tight = tight;
        sub.d = d;
        sub.z = z;
        sub
    }
}
