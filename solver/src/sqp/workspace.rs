//! What one SQP solve sets up once: the subproblem backends and their
//! patterns, the least-squares structures, the Newton solver, screening.

use crate::correction::LeastSquaresCorrection;
use crate::exact_curvature::ExactCurvature;
use crate::multipliers::EqualityFit;
use crate::newton::NewtonSolver;
use crate::nlp::Nlp;
use crate::qp::QpBackend;
use crate::sqp::Handover;
use crate::sqp::exact_gate::ExactGate;
use crate::sqp::log::{Run, print_header};
use crate::sqp::merit::Merit;
use crate::sqp::restoration::Elastic;
use crate::sqp::screening::Screening;
use crate::sqp::settings::QP_TOL_FACTOR;
use crate::sqp::{CheckpointState, HessianModel, SecondOrderCorrection, Settings, Sqp, State};

/// The structures one solve builds once and reuses.
pub(crate) struct Workspace {
    /// The exact-curvature pattern ([`HessianModel::Exact`]).
    pub(crate) exact_curvature: Option<ExactCurvature>,
    /// The subproblem backends: `[0]` on the NLP's Hessian pattern, `[1]`
    /// on the exact-curvature one, whose KKT factorisation costs about
    /// twice as much: kept apart so that the iterations that fall back to
    /// the objective's curvature cost what they do without it.
    pub(crate) backends: Vec<QpBackend>,
    /// Each backend's diagonal triplets `(position, row)`, for the
    /// least-squares correction's metric.
    pub(crate) diagonals: Vec<Vec<(usize, usize)>>,
    /// The elastic subproblem, built at the first restoration.
    pub(crate) elastic: Option<Elastic>,
    pub(crate) correction: LeastSquaresCorrection,
    /// The least-squares fit of the equality multipliers, built at its
    /// first use (`None` inside: the symbolic factorisation failed).
    pub(crate) fit: Option<Option<EqualityFit>>,
    pub(crate) newton: NewtonSolver,
    pub(crate) screening: Screening,
    pub(crate) exact_gate: ExactGate,
}

impl Workspace {
    /// Clarabel's refusal of a set-up, from whichever backend had one.
    pub(crate) fn take_setup_error(&mut self) -> Option<clarabel::solver::SolverError> {
        let elastic = self.elastic.iter_mut().map(|e| &mut e.qp);
        self.backends
            .iter_mut()
            .chain(elastic)
            .find_map(QpBackend::take_setup_error)
    }
}

/// The backends on `patterns` (the NLP's Hessian pattern, then the
/// exact-curvature one, linearisable), with their diagonal triplets.
fn backends<P: Nlp>(
    nlp: &P,
    patterns: &[(&[usize], &[usize])],
    settings: &Settings,
    qp_tol: f64,
) -> (Vec<QpBackend>, Vec<Vec<(usize, usize)>>) {
    let dims = nlp.dims();
    let (jac_rows, jac_cols) = nlp.jacobian_pattern();
    let backends = patterns
        .iter()
        .enumerate()
        .map(|(b, (p_rows, p_cols))| {
            let mut qp = QpBackend::new(
                dims.n,
                dims.m_eq,
                dims.m_ineq,
                jac_rows,
                jac_cols,
                nlp.lower(),
                nlp.upper(),
                nlp.cones(),
                p_rows,
                p_cols,
                settings.kkt_solver,
                qp_tol,
                b == 1,
            );
            qp.set_refinement(settings.kkt_refinement);
            qp
        })
        .collect();
    let diagonals = patterns
        .iter()
        .map(|(rows, cols)| {
            (0..rows.len())
                .filter(|&k| rows[k] == cols[k])
                .map(|k| (k, rows[k]))
                .collect()
        })
        .collect();
    (backends, diagonals)
}

impl<'a, P: Nlp> Sqp<'a, P> {
    /// Scale, evaluate at `y0`, and build every structure of the solve.
    pub(crate) fn new(nlp: &'a mut P, y0: Vec<f64>, settings: &'a Settings) -> Self {
        let mut run = Run::new(settings.verbose);
        let y = y0;
        if settings.autoscale {
            nlp.autoscale(&y);
        }
        let clock = std::time::Instant::now();
        let ev = nlp.evaluate(&y, true);
        run.timing.derivatives += clock.elapsed().as_secs_f64();
        let dims = nlp.dims();
        let qp_tol = (QP_TOL_FACTOR * settings.tolerance).clamp(1e-12, 1e-8);
        let exact_curvature =
            (settings.hessian == HessianModel::Exact).then(|| ExactCurvature::new(&*nlp));
        let mut patterns: Vec<(&[usize], &[usize])> = vec![nlp.hessian_pattern()];
        if let Some(ec) = &exact_curvature {
            patterns.push((&ec.rows, &ec.cols));
        }
        let (mut backends, diagonals) = backends(&*nlp, &patterns, settings, qp_tol);
        let mut correction = LeastSquaresCorrection::default();
        if settings.second_order_correction == SecondOrderCorrection::LeastSquares
            || settings.newton_kkt.is_some()
        {
            correction.prepare(&*nlp);
        }
        let mut lambda = vec![0.0; dims.rows()];
        let mut fit: Option<Option<EqualityFit>> = None;
        if settings.initial_multipliers
            && settings.hessian != HessianModel::Objective
            && let Some(l) = fit
                .get_or_insert_with(|| EqualityFit::new(&*nlp))
                .as_ref()
                .and_then(|f| f.fit(&ev.jacobian, &ev.gradient))
        {
            lambda[..dims.m_eq].copy_from_slice(&l);
        }
        let mut newton = NewtonSolver::new(settings.tolerance);
        if settings.newton_kkt.is_some() {
            newton.prepare(&*nlp, &ev, &y);
        }
        let screening = Screening::new(&*nlp, &y, settings.cone_screening);
        screening.apply(&mut backends);
        if settings.verbose {
            let k = screening.count();
            if k > 0 {
                eprintln!(
                    "screened {k} of {} cones (constant bound, well inside it)",
                    nlp.cones().len()
                );
            }
            print_header();
        }
        Self {
            nlp,
            settings,
            qp_tol,
            ws: Workspace {
                exact_curvature,
                backends,
                diagonals,
                elastic: None,
                correction,
                fit,
                newton,
                screening,
                exact_gate: ExactGate::default(),
            },
            y,
            ev,
            lambda,
            st: State {
                merit: Merit { rho: 1.0 },
                prox: settings.proximal,
                last_kkt: f64::INFINITY,
                restoration_stall: 0,
                z_step: None,
                newton_set: None,
                newton_failed_at: 0,
                newton_metric: Vec::new(),
                held_cones: Vec::new(),
                elastic_first: false,
                elastic_step: None,
            },
            run,
            handover: if settings.interior_finish.is_some() {
                Handover::Watching
            } else {
                Handover::Tried
            },
            checkpoint: CheckpointState::Ahead,
        }
    }
}
