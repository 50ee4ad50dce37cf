//! The merit line search along a subproblem's step, with second-order
//! corrections of a rejected full step (least squares first, then the
//! corrected subproblem), and the update that follows an accepted step:
//! the log, the held cones, the new point and the proximal damping.

use std::time::Instant;

use crate::correction::Step;
use crate::nlp::Nlp;
use crate::qp::QpStatus;
use crate::sqp::merit::{Acceptance, Merit, Trial, inf_norm, rounding_level};
use crate::sqp::subproblem::Subproblem;
use crate::sqp::{Flow, SecondOrderCorrection, Sqp, Start, diagonal};
use crate::status::Status;

/// The corrected subproblem is tried only once the last subproblem's KKT
/// residual is at most this. Reason: farther out a rejected full step is
/// the model's fault, not the constraints' curvature (the Maratos effect),
/// and the correction, which costs a subproblem, is seldom accepted there
/// (docs/solver.md §4).
const CORRECTED_SUBPROBLEM_KKT: f64 = 1e-2;

/// An accepted point and what the damping needs to know about the search.
pub(crate) struct Found {
    /// The new point.
    pub(crate) y: Vec<f64>,
    /// Its step length (1 for a corrected point).
    pub(crate) alpha: f64,
    /// The merit at the current point.
    pub(crate) phi0: f64,
    /// The merit's directional derivative along the step.
    pub(crate) dphi: f64,
    /// Interior-point iterations of corrected subproblems on the way.
    pub(crate) qp_its: u32,
}

impl<P: Nlp> Sqp<'_, P> {
    /// Backtrack from the full step on the merit function, with the
    /// penalty raised above the step's multipliers; corrections are tried
    /// at the full step. `None`: no acceptable point above the smallest
    /// step length.
    pub(crate) fn line_search(&mut self, start: &Start, step: &Subproblem) -> Option<Found> {
        let settings = self.settings;
        let (d, z) = (&step.d, &step.z);
        self.st.merit = self.st.merit.for_multipliers(inf_norm(z));
        let merit = Merit {
            rho: self.st.merit.rho,
        };
        let phi0 = merit.value(self.ev.objective, start.viol_l1);
        let gd: f64 = self.ev.gradient.iter().zip(d).map(|(g, di)| g * di).sum();
        let dphi = gd - merit.rho * start.viol_l1;
        let clock = Instant::now();
        // Merit changes at the level of rounding are not evidence against
        // a step; points on the line count as feasible at 0.1 × tolerance.
        let acceptance = Acceptance::new(start.viol_inf, self.ev.objective, gd, phi0, settings);
        let noise = acceptance.noise;
        // A corrected point is judged as a full step, and feasible only at
        // the constraints' rounding level: judged by the objective alone at
        // tolerance level, corrected points let the iterates drift along the
        // tolerance; at the rounding level they end the stall of dense
        // one-segment meshes, whose defects all err by about 3e-13.
        let corrected_target = phi0 + settings.armijo * dphi.min(0.0) + noise;
        let corrected = Acceptance {
            feasible: rounding_level(&*self.nlp, &self.ev, &self.y).min(acceptance.feasible),
            ..acceptance
        };
        let mut alpha = 1.0;
        let mut qp_its = 0;
        let mut accepted: Option<(Vec<f64>, f64)> = None;
        let mut trial = vec![0.0; self.y.len()];
        loop {
            for i in 0..self.y.len() {
                trial[i] = self.y[i] + alpha * d[i];
            }
            let te = self.nlp.evaluate(&trial, false);
            let (tv, tv_inf) = Merit::violation(&*self.nlp, &te.constraints, &trial);
            let phi = merit.value(te.objective, tv);
            let on_line = Trial {
                merit: phi,
                objective: te.objective,
                viol_inf: tv_inf,
            };
            let target = phi0 + settings.armijo * alpha * dphi.min(0.0) + noise;
            if acceptance.accepts(&on_line, target, alpha) {
                accepted = Some((trial.clone(), alpha));
                break;
            }
            if alpha == 1.0 && phi.is_finite() {
                let judge = (&merit, &corrected, corrected_target);
                let (point, its) = self.corrected_point(step, &trial, &te.constraints, judge);
                qp_its += its;
                if let Some(yc) = point {
                    accepted = Some((yc, 1.0));
                    break;
                }
            }
            alpha *= 0.5;
            if alpha < settings.min_step {
                break;
            }
        }
        self.run.timing.line_search += clock.elapsed().as_secs_f64();
        accepted.map(|(y, alpha)| Found {
            y,
            alpha,
            phi0,
            dphi,
            qp_its,
        })
    }

    /// A second-order correction of the rejected full step that the merit
    /// accepts (`judge`: the merit, the test and its target): the
    /// least-squares one, then the corrected subproblem (re-linearised at
    /// `y + d`, the Jacobian at `y`; only near a solution,
    /// [`CORRECTED_SUBPROBLEM_KKT`]), as the settings allow; with the
    /// interior-point iterations the latter took.
    fn corrected_point(
        &mut self,
        step: &Subproblem,
        trial: &[f64],
        trial_constraints: &[f64],
        (merit, test, target): (&Merit, &Acceptance, f64),
    ) -> (Option<Vec<f64>>, u32) {
        let soc = self.settings.second_order_correction;
        let n = self.nlp.dims().n;
        let qp = &mut self.ws.backends[step.which];
        if soc == SecondOrderCorrection::LeastSquares {
            let hessian_diagonal = diagonal(n, &self.ws.diagonals[step.which], &step.hess);
            let at = Step {
                y: &self.y,
                d: &step.d,
                z: &step.z,
                jacobian: &self.ev.jacobian,
                hessian_diagonal: &hessian_diagonal,
            };
            if let Some(delta) = self
                .ws
                .correction
                .correct(&*self.nlp, qp, &at, trial_constraints)
            {
                let yc: Vec<f64> = trial.iter().zip(&delta).map(|(a, b)| a + b).collect();
                if test.accepts(&merit.at(&mut *self.nlp, &yc), target, 1.0) {
                    return (Some(yc), 0);
                }
            }
        }
        if soc == SecondOrderCorrection::Off || self.st.last_kkt > CORRECTED_SUBPROBLEM_KKT {
            return (None, 0);
        }
        let mcon = self.nlp.dims().rows();
        let ad = qp.a_times(&step.d);
        let corrected: Vec<f64> = (0..mcon).map(|r| trial_constraints[r] - ad[r]).collect();
        qp.set_rhs(&corrected, &self.y, self.nlp.lower(), self.nlp.upper());
        let sol = qp.solve();
        self.run.qp_iterations += u64::from(sol.iterations);
        if sol.status != QpStatus::Solved {
            return (None, sol.iterations);
        }
        let yc: Vec<f64> = self.y.iter().zip(&sol.d).map(|(a, b)| a + b).collect();
        let ok = test.accepts(&merit.at(&mut *self.nlp, &yc), target, 1.0);
        (ok.then_some(yc), sol.iterations)
    }

    /// Take the accepted point: log the iteration, keep the cones the
    /// subproblem held (exact curvature), move, re-evaluate, and damp:
    /// a step the line search had to cut to `α` asks for more proximal
    /// weight, by `max(damping_increase, 1/α)`, a full step for less
    /// (asymmetric, so that it settles instead of alternating between long
    /// and cut steps). Why `1/α`: where the weight dominates the
    /// subproblem's curvature (a flat valley) the step's length scales as
    /// its inverse, so the next step is about as long as the one accepted.
    pub(crate) fn accept(&mut self, start: &Start, mut step: Subproblem, found: Found) -> Flow {
        step.qp_its += found.qp_its;
        if step.which == 1 && found.alpha < 1.0 {
            self.ws.exact_gate.pause();
        }
        self.record(start, &step, found.alpha);
        if self.ws.exact_curvature.is_some() {
            let qp = &self.ws.backends[step.which];
            let active = qp.active_set(&step.d, &step.z);
            let blocks = qp.cone_blocks();
            let cones = self.nlp.cones();
            self.st.held_cones = (0..active.cones.len())
                .filter(|&i| active.cones[i] && step.z[blocks[i].start] > 0.0)
                .filter(|&i| cones[i].values(&found.y).1 > 1e-12)
                .map(|i| (i, step.z[blocks[i].start]))
                .collect();
        }
        self.y = found.y;
        let mcon = self.nlp.dims().rows();
        self.lambda.copy_from_slice(&step.z[..mcon]);
        self.st.z_step = Some(step.z);
        if step.newton_next.is_some() {
            self.st.newton_set = step.newton_next;
        }
        self.reevaluate();
        if !self.ev.is_finite() {
            return Flow::Stop(Status::NumericalError, start.iter);
        }
        // A cut step whose predicted merit change is at the subproblem's
        // accuracy is noise, not evidence that the model is too optimistic:
        // more damping would only inflate the KKT residual (‖(H + prox)d‖).
        let s = self.settings;
        let noise_step = found.dphi.abs() <= 10.0 * self.qp_tol * found.phi0.abs().max(1.0);
        self.st.prox = if found.alpha < 0.5 && !noise_step {
            (self.st.prox * s.damping_increase.max(1.0 / found.alpha)).clamp(1e-6, 1e3)
        } else {
            (self.st.prox / s.damping_decrease).max(s.proximal)
        };
        Flow::Next
    }
}
