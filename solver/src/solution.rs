//! Solving an [`Ocp`] on one mesh end to end and reading the result in
//! problem units: states, controls, parameters, costate estimates and
//! their interpolants.

use std::sync::Arc;

use crate::error::SolverError;
use crate::lg::lagrange_basis;
use crate::mesh::Mesh;
use crate::presolve::PresolveRecord;
use crate::problem::{Derivatives, Guess, Ocp};
use crate::sqp::{self, HessianModel, IterationLog, Residuals, Settings, SqpResult, Timing};
use crate::status::Status;
use crate::transcription::Transcription;

/// One segment's interpolation data.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentData {
    /// Start time.
    pub t_start: f64,
    /// Duration.
    pub h: f64,
    /// Support points `[−1, τ_1..τ_N]` of the state polynomial.
    pub support: Vec<f64>,
    /// Barycentric weights of the support points.
    pub support_bary: Vec<f64>,
    /// LG points.
    pub nodes: Vec<f64>,
    /// Barycentric weights of the LG points.
    pub node_bary: Vec<f64>,
    /// Index of the start state point in [`Solution::states`].
    pub sp_start: usize,
    /// Index of the first node in [`Solution::controls`].
    pub node0: usize,
}

/// The solution of an optimal control problem, in problem units.
#[derive(Debug, Clone)]
pub struct Solution {
    /// Outcome of the SQP.
    pub status: Status,
    /// SQP iterations (subproblems).
    pub iterations: usize,
    /// Objective `Φ + ∫L` (problem units).
    pub objective: f64,
    /// Scaled KKT residuals.
    pub residuals: Residuals,
    /// Iteration log.
    pub log: Vec<IterationLog>,
    /// Time split.
    pub timing: Timing,
    /// Total interior-point iterations.
    pub qp_iterations: u64,
    /// The mesh.
    pub mesh: Mesh,
    /// Times of the state points: `t0`, each segment's nodes, segment ends.
    pub state_times: Vec<f64>,
    /// States at `state_times`.
    pub states: Vec<Vec<f64>>,
    /// Times of the collocation nodes.
    pub node_times: Vec<f64>,
    /// Controls at `node_times`.
    pub controls: Vec<Vec<f64>>,
    /// Static parameters.
    pub params: Vec<f64>,
    /// Costate estimates at `node_times` (Gauss pseudospectral mapping of
    /// the defect and quadrature multipliers).
    pub costates: Vec<Vec<f64>>,
    /// Costate at the final time.
    pub final_costate: Vec<f64>,
    /// Per-segment interpolation data.
    pub segments: Vec<SegmentData>,
    /// Number of Jacobian non-zeros of the transcription (pattern entries).
    pub jacobian_nonzeros: usize,
    /// The coarse solve that gave the initial guess
    /// ([`crate::solve_sequenced`]); its time is included in
    /// [`Solution::timing`], its iterations are not in
    /// [`Solution::iterations`].
    pub presolve: Option<PresolveRecord>,
    /// A run that did not converge: the interior-point finish's iterate of
    /// smallest KKT residual, where that is below this point's
    /// ([`crate::SqpResult::unfinished_best`]), as a solution on the same
    /// mesh (same status, iterations, log and timing), for the caller to
    /// check against this one.
    pub unfinished_best: Option<Box<Solution>>,
}

impl Solution {
    fn segment_of(&self, t: f64) -> usize {
        let k = self.segments.len();
        (0..k)
            .find(|&s| t < self.segments[s].t_start + self.segments[s].h)
            .unwrap_or(k - 1)
    }

    /// State at time `t` from the segment's Lagrange polynomial through its
    /// support points; exactly the quadrature final state at `t = tf`.
    pub fn state_at(&self, t: f64) -> Vec<f64> {
        let last = self.segments.len() - 1;
        let end = self.segments[last].t_start + self.segments[last].h;
        if t >= end {
            return self.states[self.states.len() - 1].clone();
        }
        self.state_in(self.segment_of(t), t)
    }

    /// State at time `t` from segment `s`'s polynomial (also outside the
    /// segment: an extrapolation there).
    pub fn state_in(&self, s: usize, t: f64) -> Vec<f64> {
        let s = &self.segments[s];
        let tau = 2.0 * (t - s.t_start) / s.h - 1.0;
        let mut l = vec![0.0; s.support.len()];
        lagrange_basis(&s.support, &s.support_bary, tau, &mut l);
        let nx = self.states[0].len();
        (0..nx)
            .map(|i| {
                (0..l.len())
                    .map(|j| l[j] * self.states[s.sp_start + j][i])
                    .sum()
            })
            .collect()
    }

    /// Control at time `t` from the segment's Lagrange polynomial through
    /// its LG points (the exact interpolant the transcription implies).
    pub fn control_at(&self, t: f64) -> Vec<f64> {
        self.control_in(self.segment_of(t), t)
    }

    /// Control at time `t` from segment `s`'s polynomial.
    pub fn control_in(&self, s: usize, t: f64) -> Vec<f64> {
        let s = &self.segments[s];
        let tau = 2.0 * (t - s.t_start) / s.h - 1.0;
        let mut l = vec![0.0; s.nodes.len()];
        lagrange_basis(&s.nodes, &s.node_bary, tau, &mut l);
        let nu = self.controls.first().map_or(0, Vec::len);
        (0..nu)
            .map(|i| {
                (0..l.len())
                    .map(|j| l[j] * self.controls[s.node0 + j][i])
                    .sum()
            })
            .collect()
    }

    /// Segment boundaries (times where the control interpolant may kink).
    pub fn breaks(&self) -> Vec<f64> {
        self.segments.iter().skip(1).map(|s| s.t_start).collect()
    }

    /// The solution as an initial guess for another mesh (its
    /// interpolants); `None` when a value is not finite.
    pub fn as_guess(&self) -> Option<Guess> {
        let finite = self
            .states
            .iter()
            .chain(&self.controls)
            .flatten()
            .chain(&self.params)
            .all(|v| v.is_finite());
        if !finite {
            return None;
        }
        let a = Arc::new(self.clone());
        let b = Arc::clone(&a);
        Some(Guess {
            state: Box::new(move |t| a.state_at(t)),
            control: Box::new(move |t| b.control_at(t)),
            params: self.params.clone(),
        })
    }
}

/// Transcribe `ocp` on `mesh`, solve from `guess`, and unscale.
///
/// # Errors
/// A [`SolverError`] for a malformed problem, mesh, guess or settings, or
/// a subproblem Clarabel refuses to set up. Every numerical outcome is an
/// `Ok` with its [`Status`].
pub fn solve<D: Derivatives>(
    ocp: &Ocp<D>,
    mesh: &Mesh,
    guess: &Guess,
    settings: &Settings,
) -> Result<Solution, SolverError> {
    ocp.validate()?;
    mesh.validate()?;
    guess.validate(&ocp.dims(), ocp.t0)?;
    settings.validate()?;
    let objective_only = matches!(
        settings.hessian,
        HessianModel::Objective | HessianModel::Exact
    );
    let mut tr = Transcription::new(ocp, mesh, objective_only);
    let y0 = tr.pack(guess);
    let res = sqp::solve(&mut tr, y0, settings)?;
    Ok(unscale(&tr, mesh, res))
}

/// The SQP result on `tr` in problem units.
fn unscale<D: Derivatives>(tr: &Transcription<'_, D>, mesh: &Mesh, mut res: SqpResult) -> Solution {
    let candidate = res.unfinished_best.take().map(|c| {
        let at = SqpResult {
            y: c.y,
            lambda: c.lambda,
            objective: c.objective,
            residuals: c.residuals,
            ..res.clone()
        };
        Box::new(unscale(tr, mesh, at))
    });
    let ocp = tr.ocp;
    let d = ocp.dims();
    let y = &res.y;
    // Problem units of the variable in column `c`.
    let value = |c: usize| y[c] * tr.var_scale[c];
    let states: Vec<Vec<f64>> = (0..tr.n_sp)
        .map(|sp| (0..d.nx).map(|i| value(tr.col_x(sp, i))).collect())
        .collect();
    let controls: Vec<Vec<f64>> = (0..tr.n_nodes)
        .map(|k| (0..d.nu).map(|i| value(tr.col_u(k, i))).collect())
        .collect();
    let params: Vec<f64> = (0..d.np).map(|i| value(tr.col_p(i))).collect();

    // Costates (Benson et al. 2006, Garg et al. 2010): with L = J + Λᵀ C on
    // the unscaled defects, λ(τ_k) = −(Λ_k / w_k + Λ_F) per segment and
    // λ(tf) = −Λ_F of the last segment.
    let unscale = |row: usize, i: usize| res.lambda[row] / (tr.obj_scale * ocp.scaling.x[i]);
    let mut costates = Vec::with_capacity(tr.n_nodes);
    let mut final_costate = vec![0.0; d.nx];
    for (s, seg) in tr.segments.iter().enumerate() {
        let qr = tr.quad_row(s);
        for (kl, w) in seg.lg.weights.iter().enumerate() {
            let k = seg.node0 + kl;
            costates.push(
                (0..d.nx)
                    .map(|i| -(unscale(k * d.nx + i, i) / w + unscale(qr + i, i)))
                    .collect(),
            );
        }
        if s + 1 == tr.segments.len() {
            final_costate = (0..d.nx).map(|i| -unscale(qr + i, i)).collect();
        }
    }
    let segments = tr
        .segments
        .iter()
        .map(|s| SegmentData {
            t_start: s.t_start,
            h: s.h,
            support: s.lg.support.clone(),
            support_bary: s.lg.support_bary.clone(),
            nodes: s.lg.nodes.clone(),
            node_bary: s.lg.node_bary.clone(),
            sp_start: s.sp_start,
            node0: s.node0,
        })
        .collect();
    Solution {
        status: res.status,
        iterations: res.iterations,
        objective: res.objective / tr.obj_scale,
        residuals: res.residuals,
        log: res.log,
        timing: res.timing,
        qp_iterations: res.qp_iterations,
        mesh: mesh.clone(),
        state_times: tr.state_times(),
        states,
        node_times: tr.node_times(),
        controls,
        params,
        costates,
        final_costate,
        segments,
        jacobian_nonzeros: tr.jac_rows.len(),
        presolve: None,
        unfinished_best: candidate,
    }
}
