//! Solving an [`Ocp`] end to end and reading the result in problem units:
//! states, controls, parameters, costate estimates and their interpolants.

use crate::lg::lagrange_basis;
use crate::presolve::PresolveRecord;
use crate::problem::{Derivatives, Guess, Ocp};
use crate::sqp::{self, IterationLog, Residuals, Settings, Status, Timing};
use crate::transcription::{Mesh, Transcription};

/// One segment's interpolation data.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentData {
    /// Start time.
    pub t_start: f64,
    /// Duration.
    pub h: f64,
    /// Support points `[−1, τ_1..τ_N]` and their barycentric weights.
    pub support: Vec<f64>,
    /// Barycentric weights of the support points.
    pub support_bary: Vec<f64>,
    /// LG points and their barycentric weights.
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
    /// The coarse solve that gave the initial guess ([`Settings::presolve`]);
    /// its time is included in [`Solution::timing`], its iterations are not
    /// in [`Solution::iterations`].
    pub presolve: Option<PresolveRecord>,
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
        let s = &self.segments[self.segment_of(t)];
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
        let s = &self.segments[self.segment_of(t)];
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
}

/// Transcribe `ocp` on `mesh`, solve from `guess`, and unscale.
pub fn solve<D: Derivatives>(
    ocp: &Ocp<D>,
    mesh: &Mesh,
    guess: &Guess,
    settings: &Settings,
) -> Solution {
    let Some(pre) = &settings.presolve else {
        return solve_on(ocp, mesh, guess, settings);
    };
    let direct = Settings {
        presolve: None,
        ..settings.clone()
    };
    let coarse_settings = Settings {
        tolerance: pre.tolerance,
        max_iterations: pre.max_iterations,
        stall_window: None,
        ..direct.clone()
    };
    let coarse = solve_on(ocp, &pre.mesh, guess, &coarse_settings);
    let warm = if coarse.status == Status::Converged {
        coarse.as_guess()
    } else {
        None
    };
    let mut sol = solve_on(ocp, mesh, warm.as_ref().unwrap_or(guess), &direct);
    sol.timing.add(&coarse.timing);
    sol.presolve = Some(PresolveRecord {
        nodes_per_segment: pre.mesh.nodes.clone(),
        status: coarse.status,
        iterations: coarse.iterations,
        qp_iterations: coarse.qp_iterations,
        time_s: coarse.timing.total,
        used: warm.is_some(),
    });
    sol
}

/// [`solve`] on `mesh` alone.
fn solve_on<D: Derivatives>(
    ocp: &Ocp<D>,
    mesh: &Mesh,
    guess: &Guess,
    settings: &Settings,
) -> Solution {
    let objective_only = matches!(
        settings.hessian,
        crate::sqp::HessianModel::Objective | crate::sqp::HessianModel::Exact
    );
    let mut tr = Transcription::new(ocp, mesh, objective_only);
    let y0 = tr.pack(guess);
    let res = sqp::solve(&mut tr, y0, settings);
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
        let qr = tr.n_nodes * d.nx + s * d.nx;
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
    }
}
