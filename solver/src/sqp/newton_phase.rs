//! Active-set Newton steps near a solution ([`crate::newton`]): tried at
//! the start of an iteration on the cones the last subproblem held, taken
//! when the merit accepts the step or its least-squares corrections.

use std::time::Instant;

use crate::correction::{LeastSquaresCorrection, Step};
use crate::newton::{NewtonFailure, NewtonSolver, NewtonStep};
use crate::nlp::{Evaluation, Nlp};
use crate::qp::QpBackend;
use crate::sqp::log::{IterationLog, StepKind};
use crate::sqp::merit::{Acceptance, Merit, inf_norm};
use crate::sqp::{Flow, Settings, Sqp, Start};
use crate::status::Status;

/// Least-squares corrections of a Newton step, at most: each one from
/// the point the last reached, with the same factors (a simplified Newton
/// iteration on the constraints). One leaves most of the defects'
/// curvature, three remove it, five take as many iterations as three.
const NEWTON_CORRECTIONS: usize = 3;

/// A taken Newton step has stalled when the violation it leaves is above
/// the tolerance, at least this share of it on cones it did not hold, and
/// no smaller than the violation before it: those cones are not in its
/// system, so more Newton steps cannot remove it, and the next iteration
/// is a conic subproblem, which holds them.
const NEWTON_STALL_SHARE: f64 = 0.5;

/// Newton steps computed per attempt, at most, while the held set changes
/// (items with negative multipliers released, violated ones added); an
/// attempt also ends when a held set comes back.
const ACTIVE_SET_ROUNDS: usize = 12;

/// Once a released item has come back (the step violated it), only the
/// items whose multipliers are at most this share of the most negative
/// one are released in each later round. Reason: where the held cones are
/// linearly dependent (the peak held along an arc) the least-norm
/// multipliers spread the negative part over neighbours the solution
/// holds; releasing them all drops those too, the next step violates them,
/// and the set cycles until the rounds run out (docs/solver.md §5).
const CAUTIOUS_RELEASE: f64 = 0.25;

/// What a Newton attempt left for the iteration.
pub(crate) enum NewtonPhase {
    /// The step was taken; the iteration ends with this flow.
    Taken(Flow),
    /// The step was refused: the iteration solves the subproblem.
    Refused,
}

/// A taken step: the point it reached, the step and the items it held.
type Taken = (Vec<f64>, NewtonStep, Vec<usize>);

impl<P: Nlp> Sqp<'_, P> {
    /// Try the Newton step on the `held` items (inequality rows, then
    /// cones: [`crate::newton`]) with multipliers `mu`, before the loaded
    /// subproblem is solved (a taken step saves that solve).
    pub(crate) fn newton_phase(
        &mut self,
        start: &Start,
        which: usize,
        (held, mu): (Vec<usize>, Vec<f64>),
    ) -> NewtonPhase {
        let clock = Instant::now();
        let Sqp {
            nlp,
            settings,
            ws,
            y,
            ev,
            lambda,
            st,
            run,
            ..
        } = self;
        let (newton, correction) = (&mut ws.newton, &mut ws.correction);
        let (merit, metric) = (&mut st.merit, st.newton_metric.as_slice());
        let nlp: &mut P = nlp;
        let point = Point {
            ev,
            y: y.as_slice(),
            lambda: lambda.as_slice(),
        };
        let viol = (start.viol_l1, start.viol_inf);
        let mut attempt = || {
            let tools = (&mut *newton, &mut *correction, metric);
            newton_iteration(
                &mut *nlp,
                &point,
                (&held, &mu),
                viol,
                &mut *merit,
                settings,
                tools,
            )
        };
        let taken = attempt();
        run.timing.newton += clock.elapsed().as_secs_f64();
        match taken {
            None => {
                self.st.newton_failed_at = start.iter;
                NewtonPhase::Refused
            }
            Some(taken) => NewtonPhase::Taken(self.take_newton_step(start, which, taken)),
        }
    }

    /// Move to a taken Newton step's point with its multipliers; the next
    /// iteration tries another Newton step on the same items unless this
    /// one stalled on items it did not hold.
    fn take_newton_step(
        &mut self,
        start: &Start,
        which: usize,
        (y_new, step, held): Taken,
    ) -> Flow {
        let entry = self.entry(start, f64::NAN, StepKind::Newton);
        self.run.record(IterationLog {
            step_norm: inf_norm(&step.d),
            step_length: 1.0,
            ..entry
        });
        self.y = y_new;
        let dims = self.nlp.dims();
        let m_eq = dims.m_eq;
        self.lambda[..m_eq].copy_from_slice(&step.lambda);
        self.lambda[m_eq..dims.rows()].fill(0.0);
        for (&item, &m) in held.iter().zip(&step.mu) {
            if item < dims.m_ineq {
                self.lambda[m_eq + item] = m;
            }
        }
        let qp = &self.ws.backends[which];
        self.st.z_step = Some(newton_duals(
            qp,
            &*self.nlp,
            &self.y,
            &step.lambda,
            &held,
            &step.mu,
        ));
        self.reevaluate();
        if !self.ev.is_finite() {
            return Flow::Stop(Status::NumericalError, start.iter);
        }
        let unheld = unheld_violation(&*self.nlp, &self.ev.constraints, &self.y, &held);
        let (_, viol_new) = Merit::violation(&*self.nlp, &self.ev.constraints, &self.y);
        let stalled = newton_stalled(unheld, viol_new, start.viol_inf, self.settings.tolerance);
        self.st.newton_set = (!stalled).then_some((held, step.mu));
        Flow::Next
    }
}

/// The current point as a Newton step reads it.
struct Point<'a> {
    ev: &'a Evaluation,
    y: &'a [f64],
    lambda: &'a [f64],
}

/// One Newton iteration at `point` (ℓ1 and ∞-norm violations `viol`) on
/// the items `held` with multipliers `mu` (those with negative multipliers
/// released, those the step would violate added, a few rounds): the full
/// step, or the point its
/// least-squares corrections reach (in the metric of the last subproblem,
/// up to [`NEWTON_CORRECTIONS`]), if the merit accepts it (as a full
/// subproblem step is judged). `None` sends the iteration back to the
/// conic subproblem, with `penalty` unchanged; a step taken raises it to
/// what the step's multipliers ask.
fn newton_iteration<P: Nlp>(
    nlp: &mut P,
    point: &Point<'_>,
    (held, mu): (&[usize], &[f64]),
    (viol_l1, viol_inf): (f64, f64),
    penalty: &mut Merit,
    settings: &Settings,
    (newton, correction, metric): (&mut NewtonSolver, &mut LeastSquaresCorrection, &[f64]),
) -> Option<Taken> {
    let (ev, y) = (point.ev, point.y);
    // An active-set iteration on the held items: those whose multipliers
    // come out negative are released (the weakly held ones at the ends of
    // an arc; once a released item came back, only the clearly negative
    // ones), those the step would violate are added, and the step is
    // recomputed; the last step computed is taken when the rounds run out
    // or a held set comes back.
    let mut held = held.to_vec();
    let mut mu = mu.to_vec();
    let mut last = None;
    let mut seen = vec![held.clone()];
    let mut released: Vec<usize> = Vec::new();
    let mut cautious = false;
    for _ in 0..ACTIVE_SET_ROUNDS {
        match newton.step(nlp, ev, y, point.lambda, &held, &mu) {
            Err(NewtonFailure::NegativeMultipliers(negative)) => {
                let release = releases(&negative, cautious);
                let keep = |i: &usize| !release.contains(i);
                released.extend(release.iter().map(|&i| held[i]));
                mu = (0..held.len()).filter(keep).map(|i| mu[i]).collect();
                held = (0..held.len()).filter(keep).map(|i| held[i]).collect();
            }
            Err(_) => return None,
            Ok(step) => {
                let trial: Vec<f64> = y.iter().zip(&step.d).map(|(a, b)| a + b).collect();
                let added = violated_items(nlp, &trial, &held, settings.tolerance);
                let mut pairs: Vec<(usize, f64)> =
                    held.iter().copied().zip(step.mu.iter().copied()).collect();
                last = Some((step, held.clone()));
                if added.is_empty() {
                    break;
                }
                cautious |= added.iter().any(|c| released.contains(c));
                pairs.extend(added.iter().map(|&c| (c, 0.0)));
                pairs.sort_by_key(|&(c, _)| c);
                held = pairs.iter().map(|&(c, _)| c).collect();
                mu = pairs.iter().map(|&(_, m)| m).collect();
            }
        }
        // A held set seen before would repeat the rounds since then.
        if seen.contains(&held) {
            break;
        }
        seen.push(held.clone());
    }
    let (step, held) = last?;
    // The penalty this step's multipliers ask for, kept only if the step is
    // taken: a refused Newton step must leave the conic iteration's line
    // search as it found it (a raised penalty there cuts steps the plain
    // solve takes whole).
    let merit = penalty.for_multipliers(inf_norm(&step.lambda).max(inf_norm(&step.mu)));
    let phi0 = merit.value(ev.objective, viol_l1);
    let gd: f64 = ev.gradient.iter().zip(&step.d).map(|(g, d)| g * d).sum();
    let dphi = gd - merit.rho * viol_l1;
    let acceptance = Acceptance::new(viol_inf, ev.objective, gd, phi0, settings);
    let target = phi0 + settings.armijo * dphi.min(0.0) + acceptance.noise;
    let trial: Vec<f64> = y.iter().zip(&step.d).map(|(a, b)| a + b).collect();
    let te = nlp.evaluate(&trial, false);
    let reached = if acceptance.accepts(&merit.of(nlp, &te, &trial), target, 1.0) {
        trial
    } else {
        // Second-order corrections over the equalities and the held items.
        let items = nlp.dims().m_ineq + nlp.cones().len();
        let items: Vec<bool> = (0..items).map(|c| held.contains(&c)).collect();
        let step_at = Step {
            y,
            d: &step.d,
            z: &[],
            jacobian: &ev.jacobian,
            hessian_diagonal: metric,
        };
        let delta = correction.correct_on_items(nlp, &items, &step_at, &te.constraints)?;
        corrected(nlp, correction, trial, delta, (&merit, &acceptance, target))?
    };
    *penalty = merit;
    Some((reached, step, held))
}

/// The positions of `held` to release from those with negative
/// multipliers (`(position, multiplier)`): all of them, or when
/// `cautious` only those at most [`CAUTIOUS_RELEASE`] times the most
/// negative.
fn releases(negative: &[(usize, f64)], cautious: bool) -> Vec<usize> {
    let worst = negative.iter().fold(0.0_f64, |a, p| a.min(p.1));
    let share = if cautious { CAUTIOUS_RELEASE } else { 0.0 };
    negative
        .iter()
        .filter(|p| p.1 <= share * worst)
        .map(|p| p.0)
        .collect()
}

/// Up to [`NEWTON_CORRECTIONS`] least-squares corrections from `trial`
/// (the first `delta`), each from the point the last reached: the first
/// point the merit accepts.
fn corrected<P: Nlp>(
    nlp: &mut P,
    correction: &mut LeastSquaresCorrection,
    mut point: Vec<f64>,
    mut delta: Vec<f64>,
    (merit, acceptance, target): (&Merit, &Acceptance, f64),
) -> Option<Vec<f64>> {
    for k in 1..=NEWTON_CORRECTIONS {
        point.iter_mut().zip(&delta).for_each(|(a, b)| *a += b);
        let ce = nlp.evaluate(&point, false);
        if acceptance.accepts(&merit.of(nlp, &ce, &point), target, 1.0) {
            return Some(point);
        }
        if k < NEWTON_CORRECTIONS {
            delta = correction.repeat(nlp, &point, &ce.constraints)?;
        }
    }
    None
}

/// Subproblem-format duals (all rows of `qp`) for a Newton step's
/// multipliers at `y`: the equality rows' `lambda`, `μ` on held inequality
/// rows, zero on the others and on bounds, and `μ (1, −v/‖v‖)` on each held
/// cone's block (zero on the others), so that `∇f + Aᵀz` is the Lagrangian
/// gradient with `μ g` and `μ (‖v‖ − t)`.
fn newton_duals<P: Nlp>(
    qp: &QpBackend,
    nlp: &P,
    y: &[f64],
    lambda: &[f64],
    held: &[usize],
    mu: &[f64],
) -> Vec<f64> {
    let mut z = vec![0.0; qp.rows()];
    z[..lambda.len()].copy_from_slice(lambda);
    let blocks = qp.cone_blocks();
    let m_ineq = nlp.dims().m_ineq;
    for (&item, &m) in held.iter().zip(mu) {
        if item < m_ineq {
            z[lambda.len() + item] = m;
            continue;
        }
        let c = item - m_ineq;
        let (vals, norm) = nlp.cones()[c].values(y);
        let b = &blocks[c];
        z[b.start] = m;
        if norm > 0.0 {
            for (k, r) in (b.start + 1..b.end).enumerate() {
                z[r] = -m * vals[k + 1] / norm;
            }
        }
    }
    z
}

/// Whether a taken Newton step has stalled: it leaves a violation
/// `viol_new` (∞-norm; `viol_before` before it) above `tolerance`, mostly
/// `unheld`, on cones it did not hold, and no smaller than before
/// ([`NEWTON_STALL_SHARE`]).
fn newton_stalled(unheld: f64, viol_new: f64, viol_before: f64, tolerance: f64) -> bool {
    unheld > tolerance && unheld >= NEWTON_STALL_SHARE * viol_new && viol_new >= viol_before
}

/// The largest violation of the items not in `held` at `y`: `g` of the
/// inequality rows (constraint values `c`), `‖v‖ − t` of the cones.
fn unheld_violation<P: Nlp>(nlp: &P, c: &[f64], y: &[f64], held: &[usize]) -> f64 {
    let dims = nlp.dims();
    let rows = c[dims.m_eq..dims.rows()].iter().copied();
    let cones = nlp.cones().iter().map(|cone| cone.violation(y));
    rows.chain(cones)
        .enumerate()
        .filter(|(j, _)| !held.contains(j))
        .map(|(_, v)| v)
        .fold(0.0, f64::max)
}

/// The items not in `held` that `trial` violates by more than `tolerance`
/// (inequality rows evaluated there only if the NLP has any).
fn violated_items<P: Nlp>(
    nlp: &mut P,
    trial: &[f64],
    held: &[usize],
    tolerance: f64,
) -> Vec<usize> {
    let dims = nlp.dims();
    let mut c = vec![0.0; dims.rows()];
    if dims.m_ineq > 0 {
        c = nlp.evaluate(trial, false).constraints;
    }
    let rows = c[dims.m_eq..dims.rows()].iter().copied();
    let cones = nlp.cones().iter().map(|cone| cone.violation(trial));
    rows.chain(cones)
        .enumerate()
        .filter(|&(j, v)| v > tolerance && !held.contains(&j))
        .map(|(j, _)| j)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{CAUTIOUS_RELEASE, newton_stalled, releases};

    /// Every negative multiplier is released at first; once a released
    /// item came back, only the clearly negative ones.
    #[test]
    fn a_cautious_round_releases_only_the_clearly_negative_items() {
        let negative = [(2, -1e-3), (5, -4e-2), (7, -1e-2), (9, -9e-3)];
        assert_eq!(releases(&negative, false), vec![2, 5, 7, 9]);
        assert_eq!(releases(&negative, true), vec![5, 7]);
        let at_share = [(1, -1.0), (3, -CAUTIOUS_RELEASE)];
        assert_eq!(releases(&at_share, true), vec![1, 3]);
    }

    /// A Newton step has stalled only when the violation it leaves is
    /// above the tolerance, mostly on cones it did not hold, and no
    /// smaller than the one before.
    #[test]
    fn a_newton_step_stalls_on_unheld_cones_it_does_not_reduce() {
        let tol = 1e-8;
        assert!(newton_stalled(6.4e-8, 6.4e-8, 2.5e-8, tol));
        assert!(newton_stalled(6.4e-8, 6.4e-8, 6.4e-8, tol));
        // Reduced: the next Newton step may finish it.
        assert!(!newton_stalled(3.7e-5, 3.7e-5, 4.8e-5, tol));
        assert!(!newton_stalled(4.4e-5, 4.4e-5, 4.6e-4, tol));
        // Mostly on held rows or equalities: the Newton step's own business.
        assert!(!newton_stalled(1e-7, 1e-6, 1e-6, tol));
        // Within the tolerance.
        assert!(!newton_stalled(5e-9, 5e-9, 5e-9, tol));
    }
}
