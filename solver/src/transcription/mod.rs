//! Legendre–Gauss transcription of an [`Ocp`] on a multi-segment mesh into
//! a sparse nonlinear program ([`crate::nlp::Nlp`]).
//!
//! Per segment `s` (duration `h_s`, `N_s` LG points) the state points are
//! the segment start `X_{s,0}`, the collocation points `X_{s,1..N_s}` and
//! the segment end (which is the next segment's start, so states are
//! continuous). Constraints:
//!
//! - collocation: `Σ_j D_kj X_{s,j} − (h_s/2) f(X_{s,k}, U_{s,k}, p) = 0`;
//! - quadrature: `X_{s,end} − X_{s,0} − (h_s/2) Σ_k w_k f(…) = 0`;
//! - fixed boundary components, events `e = 0`, path `g ≤ 0` at the nodes.
//!
//! Within a segment the differentiation matrix is dense, across segments
//! only the shared points couple, so the Jacobian's non-zeros grow linearly
//! in the number of segments. Variables are scaled by the problem's
//! [`crate::problem::Scaling`]; defect rows are divided by their state's scale.

mod cones;
mod evaluate;
mod hessian;
mod structure;

use crate::lg::LgSegment;
use crate::mesh::Mesh;
use crate::nlp::{ConeInstance, Evaluation, Nlp, NlpDims};
use crate::problem::{Derivatives, Dims, Guess, Ocp};

pub use structure::unit_random;

/// One segment's data.
#[derive(Debug, Clone)]
pub(crate) struct Segment {
    pub lg: LgSegment,
    /// Start time.
    pub t_start: f64,
    /// Duration `h_s`.
    pub h: f64,
    /// Index of the segment's start state point.
    pub sp_start: usize,
    /// Global index of its first collocation node.
    pub node0: usize,
}

/// The NLP of an [`Ocp`] on a [`Mesh`]:
/// `min f(y) s.t. c_E(y) = 0, c_I(y) ≤ 0, l ≤ y ≤ u, cones`.
pub struct Transcription<'a, D: Derivatives> {
    pub(crate) ocp: &'a Ocp<D>,
    pub(crate) dims: Dims,
    pub(crate) segments: Vec<Segment>,
    /// Number of state points.
    pub(crate) n_sp: usize,
    /// Number of collocation nodes.
    pub(crate) n_nodes: usize,
    /// Number of variables.
    pub(crate) n: usize,
    /// Equality rows.
    pub(crate) m_eq: usize,
    /// Inequality rows.
    pub(crate) m_ineq: usize,
    /// Variable scales (per variable).
    pub(crate) var_scale: Vec<f64>,
    /// Objective multiplier.
    pub(crate) obj_scale: f64,
    /// Event row multipliers.
    pub(crate) event_scale: Vec<f64>,
    /// Path row multipliers.
    pub(crate) path_scale: Vec<f64>,
    /// Lower variable bounds (scaled).
    pub(crate) lower: Vec<f64>,
    /// Upper variable bounds (scaled).
    pub(crate) upper: Vec<f64>,
    /// Cone instances.
    pub(crate) cones: Vec<ConeInstance>,
    /// Jacobian triplet rows (equality rows first).
    pub(crate) jac_rows: Vec<usize>,
    /// Jacobian triplet columns.
    pub(crate) jac_cols: Vec<usize>,
    /// Hessian (upper triangle) triplet rows.
    pub(crate) hess_rows: Vec<usize>,
    /// Hessian triplet columns.
    pub(crate) hess_cols: Vec<usize>,
    /// Structural non-zeros of the node Jacobian (`outputs × nz`, row-major).
    pub(crate) node_jac_mask: Vec<bool>,
    /// Groups of node variables whose Hessian entries may be non-zero
    /// (connected components of the probed pattern; dense within a group).
    pub(crate) node_hess_groups: Vec<Vec<usize>>,
    /// The same for the endpoint variable.
    pub(crate) end_hess_groups: Vec<Vec<usize>>,
    /// The groups of the full Lagrangian Hessian (node, endpoint): equal to
    /// the above unless the pattern holds the objective's curvature only.
    full_hess_groups: (Vec<Vec<usize>>, Vec<Vec<usize>>),
    /// Their upper-triangle pattern, built at first use.
    full_hess_pattern: std::cell::OnceCell<(Vec<usize>, Vec<usize>)>,
    pub(crate) fixed_initial: Vec<(usize, f64)>,
    pub(crate) fixed_final: Vec<(usize, f64)>,
    // Workspaces: node outputs and Jacobians, endpoint outputs and Jacobian.
    node_out: Vec<f64>,
    node_jac: Vec<f64>,
    end_out: Vec<f64>,
    end_jac: Vec<f64>,
    zbuf: Vec<f64>,
}

/// The segments of `mesh` on `[t0, t0 + span]`, the state points and the
/// nodes they hold.
fn layout(t0: f64, span: f64, mesh: &Mesh) -> (Vec<Segment>, usize, usize) {
    let mut segments = Vec::with_capacity(mesh.nodes.len());
    let mut sp = 0;
    let mut node0 = 0;
    for (s, &n) in mesh.nodes.iter().enumerate() {
        let a = mesh.breaks[s];
        let b = mesh.breaks[s + 1];
        segments.push(Segment {
            lg: LgSegment::new(n),
            t_start: t0 + a * span,
            h: (b - a) * span,
            sp_start: sp,
            node0,
        });
        sp += n + 1;
        node0 += n;
    }
    (segments, sp + 1, node0)
}

/// The fixed components `(index, value)` of a boundary state.
fn fixed(values: &[Option<f64>]) -> Vec<(usize, f64)> {
    values
        .iter()
        .enumerate()
        .filter_map(|(i, v)| v.map(|v| (i, v)))
        .collect()
}

impl<'a, D: Derivatives> Transcription<'a, D> {
    /// Transcribe `ocp` on `mesh` (both validated by the caller). With
    /// `objective_hessian_only` the Hessian pattern holds only the
    /// objective's curvature (the SQP's
    /// [`crate::sqp::HessianModel::Objective`]).
    pub fn new(ocp: &'a Ocp<D>, mesh: &Mesh, objective_hessian_only: bool) -> Self {
        let dims = ocp.dims();
        let (nx, nu, np) = (dims.nx, dims.nu, dims.np);
        let (segments, n_sp, n_nodes) = layout(ocp.t0, ocp.tf - ocp.t0, mesh);
        let n = n_sp * nx + n_nodes * nu + np;
        let fixed_initial = fixed(&ocp.initial_state);
        let fixed_final = fixed(&ocp.final_state);
        let m_eq =
            n_nodes * nx + segments.len() * nx + fixed_initial.len() + fixed_final.len() + dims.ne;
        let m_ineq = n_nodes * dims.ng;
        let (var_scale, lower, upper) = scaled_bounds(ocp, &dims, n_sp, n_nodes);

        let no = dims.node_outputs();
        let nz = dims.nz();
        let (node_jac_mask, node_hess_groups, end_hess_groups) =
            structure::probe(ocp, &dims, objective_hessian_only);
        let full_hess_groups = if objective_hessian_only {
            let (_, node, end) = structure::probe(ocp, &dims, false);
            (node, end)
        } else {
            (node_hess_groups.clone(), end_hess_groups.clone())
        };
        let sc = &ocp.scaling;
        let mut t = Self {
            ocp,
            dims,
            segments,
            n_sp,
            n_nodes,
            n,
            m_eq,
            m_ineq,
            var_scale,
            obj_scale: sc.objective.unwrap_or(1.0),
            event_scale: vec![1.0; dims.ne],
            path_scale: vec![1.0; dims.ng],
            lower,
            upper,
            cones: Vec::new(),
            jac_rows: Vec::new(),
            jac_cols: Vec::new(),
            hess_rows: Vec::new(),
            hess_cols: Vec::new(),
            node_jac_mask,
            node_hess_groups,
            end_hess_groups,
            full_hess_groups,
            full_hess_pattern: std::cell::OnceCell::new(),
            fixed_initial,
            fixed_final,
            node_out: vec![0.0; n_nodes * no],
            node_jac: vec![0.0; n_nodes * no * nz],
            end_out: vec![0.0; dims.endpoint_outputs()],
            end_jac: vec![0.0; dims.endpoint_outputs() * dims.nze()],
            zbuf: vec![0.0; nz.max(dims.nze())],
        };
        t.cones = t.build_cones();
        let (mut rows, mut cols) = (Vec::new(), Vec::new());
        t.for_each_jacobian_entry(|r, c, _| {
            rows.push(r);
            cols.push(c);
        });
        t.jac_rows = rows;
        t.jac_cols = cols;
        let (rows, cols) = t.hessian_pattern_triplets();
        t.hess_rows = rows;
        t.hess_cols = cols;
        t
    }

    /// Column of state component `i` at state point `sp`.
    pub(crate) fn col_x(&self, sp: usize, i: usize) -> usize {
        sp * self.dims.nx + i
    }

    /// Column of control component `i` at node `k`.
    pub(crate) fn col_u(&self, k: usize, i: usize) -> usize {
        self.n_sp * self.dims.nx + k * self.dims.nu + i
    }

    /// Column of parameter `i`.
    pub(crate) fn col_p(&self, i: usize) -> usize {
        self.n - self.dims.np + i
    }

    /// State point of global node `k` in segment `s`.
    fn node_sp(&self, s: usize, k: usize) -> usize {
        self.segments[s].sp_start + 1 + (k - self.segments[s].node0)
    }

    /// Columns of the node variable `z = (x, u, p)` at node `k` (segment `s`).
    pub(crate) fn z_cols(&self, s: usize, k: usize) -> Vec<usize> {
        let sp = self.node_sp(s, k);
        let d = &self.dims;
        let mut v = Vec::with_capacity(d.nz());
        v.extend((0..d.nx).map(|i| self.col_x(sp, i)));
        v.extend((0..d.nu).map(|i| self.col_u(k, i)));
        v.extend((0..d.np).map(|i| self.col_p(i)));
        v
    }

    /// Columns of the endpoint variable `(x0, xf, p)`.
    pub(crate) fn e_cols(&self) -> Vec<usize> {
        let d = &self.dims;
        let mut v = Vec::with_capacity(d.nze());
        v.extend((0..d.nx).map(|i| self.col_x(0, i)));
        v.extend((0..d.nx).map(|i| self.col_x(self.n_sp - 1, i)));
        v.extend((0..d.np).map(|i| self.col_p(i)));
        v
    }

    /// Time of global node `k` in segment `s`.
    pub(crate) fn node_time(&self, s: usize, k: usize) -> f64 {
        let seg = &self.segments[s];
        seg.t_start + (seg.lg.nodes[k - seg.node0] + 1.0) * 0.5 * seg.h
    }

    /// Times of all state points, in order.
    pub(crate) fn state_times(&self) -> Vec<f64> {
        let mut t = Vec::with_capacity(self.n_sp);
        for seg in &self.segments {
            t.push(seg.t_start);
            t.extend(
                seg.lg
                    .nodes
                    .iter()
                    .map(|x| seg.t_start + (x + 1.0) * 0.5 * seg.h),
            );
        }
        t.push(self.ocp.tf);
        t
    }

    /// Times of all collocation nodes, in order.
    pub(crate) fn node_times(&self) -> Vec<f64> {
        let mut t = Vec::with_capacity(self.n_nodes);
        for (s, seg) in self.segments.iter().enumerate() {
            for k in seg.node0..seg.node0 + seg.lg.len() {
                t.push(self.node_time(s, k));
            }
        }
        t
    }

    /// Unscaled node variable at node `k` of segment `s`, into `z`.
    fn gather_z(&self, y: &[f64], s: usize, k: usize, z: &mut [f64]) {
        for (m, c) in self.z_cols(s, k).into_iter().enumerate() {
            z[m] = y[c] * self.var_scale[c];
        }
    }

    /// First defect row of global node `k`.
    fn defect_row(&self, k: usize) -> usize {
        k * self.dims.nx
    }

    /// First quadrature row of segment `s`.
    pub(crate) fn quad_row(&self, s: usize) -> usize {
        self.n_nodes * self.dims.nx + s * self.dims.nx
    }

    /// First boundary-condition row.
    fn bc_row(&self) -> usize {
        self.n_nodes * self.dims.nx + self.segments.len() * self.dims.nx
    }

    /// Scaled decision vector from a guess in problem units, clamped to
    /// the bounds.
    pub fn pack(&self, guess: &Guess) -> Vec<f64> {
        let mut y = self.pack_unclamped(guess);
        for i in 0..self.n {
            y[i] = y[i].clamp(self.lower[i], self.upper[i]);
        }
        y
    }

    /// [`Transcription::pack`] without the clamp to the bounds: each
    /// variable the guess's value of its component, scaled (for maps of the
    /// layout, such as a sign per component).
    pub fn pack_unclamped(&self, guess: &Guess) -> Vec<f64> {
        let d = &self.dims;
        let mut y = vec![0.0; self.n];
        for (sp, t) in self.state_times().into_iter().enumerate() {
            let x = (guess.state)(t);
            for i in 0..d.nx {
                let c = self.col_x(sp, i);
                y[c] = x[i] / self.var_scale[c];
            }
        }
        for (k, t) in self.node_times().into_iter().enumerate() {
            let u = (guess.control)(t);
            for i in 0..d.nu {
                let c = self.col_u(k, i);
                y[c] = u[i] / self.var_scale[c];
            }
        }
        for i in 0..d.np {
            let c = self.col_p(i);
            y[c] = guess.params[i] / self.var_scale[c];
        }
        y
    }
}

/// Per-variable scales and the scaled bounds of the NLP variables.
fn scaled_bounds<D: Derivatives>(
    ocp: &Ocp<D>,
    dims: &Dims,
    n_sp: usize,
    n_nodes: usize,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (nx, nu, np) = (dims.nx, dims.nu, dims.np);
    let n = n_sp * nx + n_nodes * nu + np;
    let mut var_scale = vec![1.0; n];
    let sc = &ocp.scaling;
    for p in 0..n_sp {
        var_scale[p * nx..(p + 1) * nx].copy_from_slice(&sc.x);
    }
    for k in 0..n_nodes {
        let o = n_sp * nx + k * nu;
        var_scale[o..o + nu].copy_from_slice(&sc.u);
    }
    var_scale[n - np..].copy_from_slice(&sc.p);

    let mut lower = vec![f64::NEG_INFINITY; n];
    let mut upper = vec![f64::INFINITY; n];
    for p in 0..n_sp {
        for i in 0..nx {
            lower[p * nx + i] = ocp.state_bounds.lower[i] / sc.x[i];
            upper[p * nx + i] = ocp.state_bounds.upper[i] / sc.x[i];
        }
    }
    for k in 0..n_nodes {
        for i in 0..nu {
            let c = n_sp * nx + k * nu + i;
            lower[c] = ocp.control_bounds.lower[i] / sc.u[i];
            upper[c] = ocp.control_bounds.upper[i] / sc.u[i];
        }
    }
    for i in 0..np {
        lower[n - np + i] = ocp.param_bounds.lower[i] / sc.p[i];
        upper[n - np + i] = ocp.param_bounds.upper[i] / sc.p[i];
    }
    (var_scale, lower, upper)
}

impl<D: Derivatives> Nlp for Transcription<'_, D> {
    fn dims(&self) -> NlpDims {
        NlpDims {
            n: self.n,
            m_eq: self.m_eq,
            m_ineq: self.m_ineq,
        }
    }

    fn lower(&self) -> &[f64] {
        &self.lower
    }

    fn upper(&self) -> &[f64] {
        &self.upper
    }

    fn cones(&self) -> &[ConeInstance] {
        &self.cones
    }

    fn jacobian_pattern(&self) -> (&[usize], &[usize]) {
        (&self.jac_rows, &self.jac_cols)
    }

    fn hessian_pattern(&self) -> (&[usize], &[usize]) {
        (&self.hess_rows, &self.hess_cols)
    }

    fn exact_hessian_pattern(&self) -> (&[usize], &[usize]) {
        let (rows, cols) = self
            .full_hess_pattern
            .get_or_init(|| self.pattern_of(&self.full_hess_groups.0, &self.full_hess_groups.1));
        (rows, cols)
    }

    fn objective_scale(&self) -> f64 {
        self.obj_scale
    }
    fn autoscale(&mut self, y: &[f64]) {
        Transcription::autoscale(self, y);
    }

    fn evaluate(&mut self, y: &[f64], derivatives: bool) -> Evaluation {
        Transcription::evaluate(self, y, derivatives)
    }

    fn hessian(&mut self, y: &[f64], lambda: &[f64], prox: f64, convexify: bool) -> Vec<f64> {
        Transcription::hessian(self, y, lambda, prox, convexify)
    }

    fn exact_hessian(&mut self, y: &[f64], lambda: &[f64]) -> Vec<f64> {
        Transcription::exact_hessian(self, y, lambda)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::autodiff::{AutoDiff, OcpFunctions, Scalar};

    /// `ẋ = t + u`, `L = u²`: exact for polynomial states.
    struct Ramp;

    impl OcpFunctions for Ramp {
        fn dims(&self) -> Dims {
            Dims {
                nx: 1,
                nu: 1,
                np: 0,
                ng: 0,
                ne: 0,
            }
        }
        fn node<T: Scalar>(&self, t: f64, _x: &[T], u: &[T], _p: &[T], out: &mut [T]) {
            out[0] = u[0] + t;
            out[1] = u[0] * u[0];
        }
    }

    fn guess(c: f64) -> Guess {
        Guess {
            state: Box::new(move |t| vec![t * t / 2.0 + c * t]),
            control: Box::new(move |_| vec![c]),
            params: vec![],
        }
    }

    /// The exact solution `x = t²/2 + c t` of `ẋ = t + c` is a polynomial of
    /// degree 2, so every defect and quadrature row vanishes on any mesh of
    /// at least two points per segment, and the objective is `c² T`.
    #[test]
    fn an_exact_polynomial_solution_has_zero_defects() {
        let ocp = Ocp::new(AutoDiff::<_, 2, 2>::new(Ramp), 0.0, 3.0);
        let mesh = Mesh {
            breaks: vec![0.0, 0.2, 0.7, 1.0],
            nodes: vec![2, 5, 3],
        };
        let mut tr = Transcription::new(&ocp, &mesh, false);
        let y = tr.pack(&guess(0.4));
        let ev = tr.evaluate(&y, false);
        let worst = ev.constraints.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(worst < 1e-13, "largest defect {worst}");
        assert!((ev.objective - 0.16 * 3.0).abs() < 1e-13);
    }

    /// State points run `t0`, each segment's nodes, each segment's end, in
    /// increasing time; nodes are strictly inside their segments; the
    /// dimensions add up.
    #[test]
    fn the_layout_is_in_time_order() {
        let ocp = Ocp::new(AutoDiff::<_, 2, 2>::new(Ramp), 1.0, 4.0);
        let mesh = Mesh::equal_segments(vec![3, 1, 4]);
        let tr = Transcription::new(&ocp, &mesh, false);
        let st = tr.state_times();
        assert_eq!(st.len(), 1 + 8 + 3);
        assert_eq!(st[0], 1.0);
        assert_eq!(*st.last().unwrap_or(&0.0), 4.0);
        assert!(st.windows(2).all(|w| w[0] < w[1]), "{st:?}");
        let nt = tr.node_times();
        assert_eq!(nt.len(), 8);
        let d = tr.dims();
        assert_eq!(d.n, st.len() + nt.len());
        // Defects (8), quadrature (3 segments): no fixed ends, no events.
        assert_eq!(d.m_eq, 8 + 3);
        assert_eq!(d.m_ineq, 0);
    }
}
