//! SQP settings: one flat struct with defaults, checked by
//! [`Settings::validate`] before a solve.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::error::SolverError;
use crate::qp::KktSolver;

/// SQP settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Tolerance on the scaled KKT residuals (feasibility, stationarity,
    /// complementarity), in (0, 1).
    pub tolerance: f64,
    /// Iteration limit (subproblems solved), ≥ 1.
    pub max_iterations: usize,
    /// Print the iteration log to stderr.
    pub verbose: bool,
    /// Clarabel's KKT factorisation.
    pub kkt_solver: KktSolver,
    /// Clarabel's iterative refinement of its KKT solves. Off, each
    /// interior-point iteration costs less (its triangular solves and
    /// mat-vecs are about a third of a subproblem).
    pub kkt_refinement: bool,
    /// Armijo constant η of the line search, in (0, ½).
    pub armijo: f64,
    /// Smallest step length before the line search fails, in (0, 1).
    pub min_step: f64,
    /// Smallest diagonal added to the convexified Hessian (scaled
    /// variables), in [0, 1e3]. After a step cut to `α` below one half it
    /// is multiplied by `max(damping_increase, 1/α)` (capped at 1e3) and
    /// after a longer one divided by `damping_decrease`, as in
    /// Levenberg–Marquardt.
    pub proximal: f64,
    /// Least factor (> 1) on the proximal weight after a cut step (the
    /// factor is `1/α` where that is larger).
    pub damping_increase: f64,
    /// Divisor (> 1) of the proximal weight after a long step.
    pub damping_decrease: f64,
    /// The second-order correction tried when the full step is rejected.
    pub second_order_correction: SecondOrderCorrection,
    /// Choose objective and row scales from the initial guess's derivatives.
    pub autoscale: bool,
    /// Start from least-squares multipliers (else zero). Only the
    /// Lagrangian and exact-curvature Hessians read multipliers before the
    /// first subproblem's duals replace them, so the objective-curvature
    /// model skips the fit.
    pub initial_multipliers: bool,
    /// While the last KKT residual is above 1e-4, solve subproblems to 0.1 %
    /// of it (within [0.1·tolerance, 1e-6]) instead of to 0.1·tolerance;
    /// convergence is only declared on a tightly solved subproblem.
    pub inexact_subproblems: bool,
    /// Which curvature the subproblem Hessian carries.
    pub hessian: HessianModel,
    /// Stop with [`crate::Status::Stalled`] when no KKT residual of the
    /// last this many iterations is below half the one before them: for
    /// callers that have something better to do with a stalled run (a mesh
    /// refinement tries the next mesh). `None`: run to the iteration limit.
    pub stall_window: Option<usize>,
    /// Restoration steps in a row that each reduce the ℓ1 violation by
    /// less than 0.1 % before the run stops as
    /// [`crate::Status::SubproblemInfeasible`] (a local minimiser of the
    /// infeasibility); default [`RESTORATION_STALL_STEPS`]. A caller that
    /// only wants to know whether a run finds a feasible point sets fewer.
    pub restoration_stall_steps: usize,
    /// Stop with [`crate::Status::SubproblemInfeasible`] when the last
    /// this many iterations were all restoration steps and the least
    /// violation among them is not below half the least before them: a
    /// restoration whose violation falls and rises about one level, which
    /// the step-by-step test of [`Settings::restoration_stall_steps`] does
    /// not see, as far as it can tell a local minimiser of the
    /// infeasibility. `None`: no such test.
    pub restoration_window: Option<usize>,
    /// After a restoration step whose linearisation stayed clearly
    /// inconsistent, solve the elastic subproblem before the normal one and
    /// restore from it where it is still so, without proving the normal
    /// subproblem infeasible again (a step that would stop the run waits
    /// for that proof). Reason: the proof costs about as many
    /// interior-point iterations as the elastic subproblem. Inert with
    /// [`HessianModel::Exact`].
    pub elastic_first: bool,
    /// Take active-set Newton steps on the inequality rows and cones a
    /// subproblem with a KKT residual below this held, when it held no
    /// bound; back to the conic subproblem when a step fails, and after a
    /// failed step the next iteration is conic too. `None`: conic
    /// subproblems only.
    pub newton_kkt: Option<f64>,
    /// Hand a run that converges linearly near a solution (once), stalls
    /// or reaches the iteration limit to the interior-point finish
    /// ([`crate::interior`]), which converges where the subproblem's
    /// missing curvature leaves the SQP linear; its iterations, at most.
    pub interior_finish: Option<usize>,
    /// Leave out of the subproblems the cones with a constant bound
    /// (`‖v‖ ≤ t`, `t` a constant) that sit well inside it at the initial
    /// guess (at most half the bound), and put them back once an iterate
    /// or a subproblem's step brings one near it (above 0.9 of the bound;
    /// a subproblem whose step did is solved again with them). A step that
    /// leaves such a cone strictly inside is the full subproblem's step
    /// too, so the iterates are the same to the subproblems' accuracy, with
    /// smaller factorisations.
    pub cone_screening: bool,
    /// Wall-time budget of the solve (s): checked before every iteration,
    /// and the run stops with [`crate::Status::TimeLimit`] once it is
    /// spent. `None`: no budget.
    pub time_limit_s: Option<f64>,
    /// An absolute deadline, for a caller whose budget spans several
    /// solves: checked with [`Settings::time_limit_s`], the run stops with
    /// [`crate::Status::TimeLimit`] once it has passed.
    pub deadline: Option<std::time::Instant>,
    /// A flag another thread (a signal handler) sets to stop the solve at
    /// the next iteration with [`crate::Status::Interrupted`].
    pub interrupt: Option<Interrupt>,
    /// A caller's decision point: the run reports its objective once, when
    /// its KKT residual first reaches the checkpoint's tolerance, and stops
    /// with [`crate::Status::Screened`] if the caller says so. `None`: no
    /// checkpoint.
    pub checkpoint: Option<Checkpoint>,
}

/// A decision point a caller puts in a run ([`Settings::checkpoint`]): a
/// multi-start screens its starts by their objectives part-way.
#[derive(Clone)]
pub struct Checkpoint {
    /// The scaled KKT residual (as the termination test measures it) at or
    /// below which the run reports, once, and asks until decided.
    pub tolerance: f64,
    /// The caller's decision, `decide(objective, wait)`, with the objective
    /// at that point (in the units of the problem's own objective: the
    /// NLP's objective scale undone): `Some(go_on)`, `Some(false)` stopping
    /// the run; or, only when `wait` is false, `None` while the decision is
    /// not made and the run may go on meanwhile. The run then asks again
    /// before each iteration and with `wait` before it ends, and a run told
    /// to stop ends at the checkpoint's point, as if it had stopped there.
    /// The time a call takes is not the run's: neither in its timing nor
    /// against its `time_limit_s` (the `deadline` still holds).
    pub decide: Arc<dyn Fn(f64, bool) -> Option<bool> + Send + Sync>,
}

impl std::fmt::Debug for Checkpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Checkpoint")
            .field("tolerance", &self.tolerance)
            .finish_non_exhaustive()
    }
}

impl PartialEq for Checkpoint {
    /// Two checkpoints are equal when they share the decision.
    fn eq(&self, other: &Self) -> bool {
        self.tolerance == other.tolerance && Arc::ptr_eq(&self.decide, &other.decide)
    }
}

/// A shared stop flag ([`Settings::interrupt`]), raised by its own
/// [`Interrupt::raise`] or by that of any flag it was made a
/// [`Interrupt::child`] of.
#[derive(Debug, Clone, Default)]
pub struct Interrupt {
    own: Arc<AtomicBool>,
    /// The flags of the parents, nearest first.
    parents: Vec<Arc<AtomicBool>>,
}

impl Interrupt {
    /// A flag that is not set.
    pub fn new() -> Self {
        Self::default()
    }

    /// A flag raised with this one, or on its own (its raise leaves this one
    /// down): for work that a caller may stop while the whole solve goes on,
    /// and that a stop of the whole solve stops too.
    pub fn child(&self) -> Self {
        let mut parents = vec![Arc::clone(&self.own)];
        parents.extend(self.parents.iter().cloned());
        Self {
            own: Arc::new(AtomicBool::new(false)),
            parents,
        }
    }

    /// Set the flag: every solve that holds it (or a child of it) stops at
    /// its next check.
    pub fn raise(&self) {
        self.own.store(true, Ordering::SeqCst);
    }

    /// Whether the flag or a parent's is set.
    pub fn is_raised(&self) -> bool {
        self.own.load(Ordering::SeqCst) || self.parents.iter().any(|p| p.load(Ordering::SeqCst))
    }
}

impl PartialEq for Interrupt {
    /// Two handles are equal when they share the flag.
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.own, &other.own)
    }
}

/// Tight subproblem tolerance relative to the SQP tolerance (0.01 cost
/// iterations: Clarabel often stops at "almost solved").
pub(crate) const QP_TOL_FACTOR: f64 = 0.1;
/// Loosest interior-point tolerance of an inexact subproblem.
pub(crate) const INEXACT_QP_TOL_MAX: f64 = 1e-6;
/// Inexact subproblem tolerance relative to the last KKT residual: at 1e-1
/// the subproblem error feeds back into the KKT residual and the iteration
/// stalls, 1e-2 costs SQP iterations, 1e-3 does not.
pub(crate) const INEXACT_QP_FACTOR: f64 = 1e-3;
/// Below this KKT residual every subproblem is solved tightly: inexact
/// multipliers near a solution stall the iteration.
pub(crate) const INEXACT_KKT_MIN: f64 = 1e-4;

/// The interior-point tolerance of an inexact subproblem at a point whose
/// residual (the KKT residual for the normal subproblem, the violation for
/// the elastic one) is `residual`: [`INEXACT_QP_FACTOR`] of it, within
/// `[tight, INEXACT_QP_TOL_MAX]`.
pub(crate) fn inexact_tolerance(residual: f64, tight: f64) -> f64 {
    (INEXACT_QP_FACTOR * residual).clamp(tight, INEXACT_QP_TOL_MAX.max(tight))
}

/// The curvature in the subproblem Hessian (always convexified per node
/// block by eigenvalue clipping).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HessianModel {
    /// The exact Lagrangian Hessian: objective and constraint curvature.
    #[default]
    Lagrangian,
    /// The objective's curvature only (a Gauss–Newton-like model). Node
    /// clipping adds the full magnitude of every node's indefinite
    /// constraint curvature, which can far exceed the small curvature that
    /// survives in the reduced space; where that happens this model
    /// converges much faster.
    Objective,
    /// The exact Lagrangian Hessian with the curvature of the cones the
    /// last subproblem held, those cones linearised, in iterations where
    /// that Hessian is positive definite on the null space of the equality
    /// Jacobian; the objective's curvature in the others.
    Exact,
}

/// The second-order correction of a rejected full step (the Maratos
/// effect): the constraints re-linearised at `y + d` with the Jacobian at `y`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SecondOrderCorrection {
    /// The least-squares correction over the subproblem's active rows (one
    /// sparse factorisation); if the merit function rejects it too, the
    /// corrected subproblem.
    #[default]
    LeastSquares,
    /// The corrected subproblem only (an interior-point solve).
    Subproblem,
    /// None.
    Off,
}

/// Default [`Settings::restoration_stall_steps`]: enough for a violation
/// that falls slowly to show it.
pub const RESTORATION_STALL_STEPS: usize = 5;

/// Iterations of the interior-point finish, at most: it takes 50–200 on
/// the stalled torque-free family cases, from the SQP's point.
pub const INTERIOR_ITERATIONS: usize = 300;

impl Default for Settings {
    fn default() -> Self {
        Self {
            tolerance: 1e-8,
            max_iterations: 200,
            verbose: false,
            kkt_solver: KktSolver::Qdldl,
            kkt_refinement: true,
            armijo: 1e-4,
            min_step: 1e-10,
            // Well above Clarabel's static regularisation (1e-8), so that the
            // subproblem's curvature, not the regularisation, sets its KKT
            // solves: flat subproblems otherwise end "almost solved" with
            // poor steps.
            proximal: 1e-6,
            // ×3/÷1.5 settles where stronger factors alternate between cut
            // and long steps.
            damping_increase: 3.0,
            damping_decrease: 1.5,
            second_order_correction: SecondOrderCorrection::default(),
            autoscale: true,
            initial_multipliers: true,
            inexact_subproblems: true,
            hessian: HessianModel::default(),
            stall_window: None,
            restoration_stall_steps: RESTORATION_STALL_STEPS,
            restoration_window: None,
            elastic_first: true,
            newton_kkt: None,
            interior_finish: Some(INTERIOR_ITERATIONS),
            cone_screening: true,
            time_limit_s: None,
            deadline: None,
            interrupt: None,
            checkpoint: None,
        }
    }
}

impl Settings {
    /// Whether the caller's budget is spent: the status to stop with.
    pub fn budget_spent(&self) -> Option<crate::Status> {
        if self.interrupt.as_ref().is_some_and(Interrupt::is_raised) {
            return Some(crate::Status::Interrupted);
        }
        if self
            .deadline
            .is_some_and(|d| std::time::Instant::now() >= d)
        {
            return Some(crate::Status::TimeLimit);
        }
        None
    }

    /// Check every setting's range; the error names the first one outside.
    pub fn validate(&self) -> Result<(), SolverError> {
        let bad = |name: &str, expect: &str, got: String| {
            Err(SolverError::settings(format!(
                "{name}: expected {expect}, got {got}"
            )))
        };
        let open_unit = |x: f64| x.is_finite() && x > 0.0 && x < 1.0;
        if !open_unit(self.tolerance) {
            return bad("tolerance", "a value in (0, 1)", self.tolerance.to_string());
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "at least 1", "0".into());
        }
        if !(self.armijo.is_finite() && self.armijo > 0.0 && self.armijo < 0.5) {
            return bad("armijo", "a value in (0, 0.5)", self.armijo.to_string());
        }
        if !open_unit(self.min_step) {
            return bad("min_step", "a value in (0, 1)", self.min_step.to_string());
        }
        if !(self.proximal.is_finite() && self.proximal >= 0.0 && self.proximal <= 1e3) {
            return bad("proximal", "a value in [0, 1e3]", self.proximal.to_string());
        }
        for (name, v) in [
            ("damping_increase", self.damping_increase),
            ("damping_decrease", self.damping_decrease),
        ] {
            if !(v.is_finite() && v > 1.0) {
                return bad(name, "a finite factor > 1", v.to_string());
            }
        }
        if self.stall_window == Some(0) {
            return bad("stall_window", "at least 1 iteration", "0".into());
        }
        if self.restoration_window == Some(0) {
            return bad("restoration_window", "at least 1 iteration", "0".into());
        }
        if let Some(k) = self.newton_kkt
            && !(k.is_finite() && k > 0.0)
        {
            return bad("newton_kkt", "a finite value > 0", k.to_string());
        }
        if let Some(t) = self.time_limit_s
            && !(t.is_finite() && t > 0.0)
        {
            return bad("time_limit_s", "a finite budget > 0 s", t.to_string());
        }
        if let Some(c) = &self.checkpoint
            && !(c.tolerance.is_finite() && c.tolerance > 0.0)
        {
            let got = c.tolerance.to_string();
            return bad("checkpoint.tolerance", "a finite value > 0", got);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_outside_their_ranges_are_refused() {
        assert!(Settings::default().validate().is_ok());
        let cases = [
            Settings {
                tolerance: 0.0,
                ..Settings::default()
            },
            Settings {
                tolerance: f64::NAN,
                ..Settings::default()
            },
            Settings {
                max_iterations: 0,
                ..Settings::default()
            },
            Settings {
                armijo: 0.7,
                ..Settings::default()
            },
            Settings {
                damping_increase: 1.0,
                ..Settings::default()
            },
            Settings {
                stall_window: Some(0),
                ..Settings::default()
            },
            Settings {
                time_limit_s: Some(-1.0),
                ..Settings::default()
            },
        ];
        for s in cases {
            let e = s.validate().expect_err("out of range");
            assert!(e.to_string().starts_with("invalid settings:"), "{e}");
        }
    }

    #[test]
    fn interrupts_are_shared_flags() {
        let a = Interrupt::new();
        let b = a.clone();
        assert_eq!(a, b);
        assert_ne!(a, Interrupt::new());
        assert!(!b.is_raised());
        a.raise();
        assert!(b.is_raised());
    }

    #[test]
    fn a_child_is_raised_with_its_parent_but_not_the_other_way() {
        let parent = Interrupt::new();
        let child = parent.child();
        let grandchild = child.child();
        assert_ne!(parent, child);
        child.raise();
        assert!(child.is_raised() && grandchild.is_raised());
        assert!(!parent.is_raised());
        let other = parent.child().child();
        assert!(!other.is_raised());
        parent.raise();
        assert!(other.is_raised());
    }
}
