//! Legendre–Gauss transcription of an [`Ocp`] on a multi-segment mesh into
//! a sparse nonlinear program.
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

use crate::lg::LgSegment;
use crate::problem::{Affine, Derivatives, Dims, Ocp};

/// A mesh on the normalised interval `[0, 1]` of `[t0, tf]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Segment boundaries, increasing from 0 to 1 (`K + 1` values).
    pub breaks: Vec<f64>,
    /// LG points per segment (`K` values, each ≥ 1).
    pub nodes: Vec<usize>,
}

impl Mesh {
    /// `k` equal segments of `n` points each.
    pub fn uniform(k: usize, n: usize) -> Self {
        Self::equal_segments(vec![n; k])
    }

    /// Equal-length segments with the given point counts.
    pub fn equal_segments(nodes: Vec<usize>) -> Self {
        let k = nodes.len();
        Self {
            breaks: (0..=k).map(|i| i as f64 / k as f64).collect(),
            nodes,
        }
    }

    /// Total LG points.
    pub fn total_nodes(&self) -> usize {
        self.nodes.iter().sum()
    }
}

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

/// A second-order cone instance in the scaled variables `y`:
/// `‖(aᵢᵀ y + bᵢ)ᵢ‖ ≤ a₀ᵀ y + b₀`, row 0 the bound.
#[derive(Debug, Clone, PartialEq)]
pub struct ConeInstance {
    /// Sparse rows `(column, coefficient)` (row 0 is `t`).
    pub rows: Vec<Vec<(usize, f64)>>,
    /// Constants.
    pub constants: Vec<f64>,
}

impl ConeInstance {
    /// The affine rows at `y`, `(t, v₁, …)`, and `‖v‖`.
    pub fn values(&self, y: &[f64]) -> (Vec<f64>, f64) {
        let vals: Vec<f64> = self
            .rows
            .iter()
            .zip(&self.constants)
            .map(|(row, k)| row.iter().map(|(c, a)| a * y[*c]).sum::<f64>() + k)
            .collect();
        let norm = vals[1..].iter().map(|v| v * v).sum::<f64>().sqrt();
        (vals, norm)
    }

    /// The curvature `μ Σᵢₖ (δᵢₖ − nᵢnₖ) aᵢ aₖᵀ / ‖v‖` of `μ (‖v‖ − t)` at
    /// `y` (`n = v/‖v‖`, `aᵢ` the `v` rows, `μ` clipped at 0) as
    /// `emit(column, column, value)` for every pair of row coefficients,
    /// both orders (duplicates to be summed); always the same entries, so
    /// that a fixed pattern can hold them: zeros at the tip (`‖v‖ = 0`,
    /// where `‖v‖` has no curvature) and for `μ = 0`.
    pub fn curvature(&self, y: &[f64], mu: f64, mut emit: impl FnMut(usize, usize, f64)) {
        let (vals, norm) = self.values(y);
        let (nv, w): (Vec<f64>, f64) = if norm > 0.0 && mu > 0.0 {
            (vals[1..].iter().map(|v| v / norm).collect(), mu / norm)
        } else {
            (vec![0.0; vals.len() - 1], 0.0)
        };
        for (i, ai) in self.rows[1..].iter().enumerate() {
            for (k, ak) in self.rows[1..].iter().enumerate() {
                let coef = w * (f64::from(u8::from(i == k)) - nv[i] * nv[k]);
                for &(c1, a1) in ai {
                    for &(c2, a2) in ak {
                        emit(c1, c2, coef * a1 * a2);
                    }
                }
            }
        }
    }
}

/// The NLP: `min f(y) s.t. c_E(y) = 0, c_I(y) ≤ 0, l ≤ y ≤ u, cones`.
pub struct Transcription<'a, D: Derivatives> {
    pub(crate) ocp: &'a Ocp<D>,
    pub(crate) dims: Dims,
    pub(crate) segments: Vec<Segment>,
    /// Number of state points.
    pub n_sp: usize,
    /// Number of collocation nodes.
    pub n_nodes: usize,
    /// Number of variables.
    pub n: usize,
    /// Equality rows.
    pub m_eq: usize,
    /// Inequality rows.
    pub m_ineq: usize,
    /// Variable scales (per variable).
    pub var_scale: Vec<f64>,
    /// Objective multiplier.
    pub obj_scale: f64,
    /// Event row multipliers.
    pub(crate) event_scale: Vec<f64>,
    /// Path row multipliers.
    pub(crate) path_scale: Vec<f64>,
    /// Lower variable bounds (scaled).
    pub lower: Vec<f64>,
    /// Upper variable bounds (scaled).
    pub upper: Vec<f64>,
    /// Cone instances.
    pub cones: Vec<ConeInstance>,
    /// Jacobian triplet rows / columns (equality rows first).
    pub jac_rows: Vec<usize>,
    /// Jacobian triplet columns.
    pub jac_cols: Vec<usize>,
    /// Hessian (upper triangle) triplet rows.
    pub hess_rows: Vec<usize>,
    /// Hessian triplet columns.
    pub hess_cols: Vec<usize>,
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
    /// Their upper-triangle pattern, built at first use
    /// ([`Transcription::exact_hessian_pattern`]).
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

/// Values of the NLP functions at a point.
#[derive(Debug, Clone, Default)]
pub struct Evaluation {
    /// Objective (scaled).
    pub objective: f64,
    /// Objective gradient.
    pub gradient: Vec<f64>,
    /// Constraints (equalities, then inequalities).
    pub constraints: Vec<f64>,
    /// Jacobian triplet values (in the pattern's order).
    pub jacobian: Vec<f64>,
}

impl<'a, D: Derivatives> Transcription<'a, D> {
    /// Transcribe `ocp` on `mesh`. With `objective_hessian_only` the
    /// Hessian pattern holds only the objective's curvature (the SQP's
    /// [`crate::sqp::HessianModel::Objective`]).
    pub fn new(ocp: &'a Ocp<D>, mesh: &Mesh, objective_hessian_only: bool) -> Self {
        let dims = ocp.dims();
        let (nx, nu, np) = (dims.nx, dims.nu, dims.np);
        let span = ocp.tf - ocp.t0;
        let mut segments = Vec::with_capacity(mesh.nodes.len());
        let mut sp = 0;
        let mut node0 = 0;
        for (s, &n) in mesh.nodes.iter().enumerate() {
            let a = mesh.breaks[s];
            let b = mesh.breaks[s + 1];
            segments.push(Segment {
                lg: LgSegment::new(n),
                t_start: ocp.t0 + a * span,
                h: (b - a) * span,
                sp_start: sp,
                node0,
            });
            sp += n + 1;
            node0 += n;
        }
        let n_sp = sp + 1;
        let n_nodes = node0;
        let n = n_sp * nx + n_nodes * nu + np;

        let fixed_initial: Vec<(usize, f64)> = ocp
            .initial_state
            .iter()
            .enumerate()
            .filter_map(|(i, v)| v.map(|v| (i, v)))
            .collect();
        let fixed_final: Vec<(usize, f64)> = ocp
            .final_state
            .iter()
            .enumerate()
            .filter_map(|(i, v)| v.map(|v| (i, v)))
            .collect();
        let m_eq =
            n_nodes * nx + segments.len() * nx + fixed_initial.len() + fixed_final.len() + dims.ne;
        let m_ineq = n_nodes * dims.ng;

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

        let no = dims.node_outputs();
        let nz = dims.nz();
        let (node_jac_mask, node_hess_groups, end_hess_groups) =
            probe_structure(ocp, &dims, objective_hessian_only);
        let full_hess_groups = if objective_hessian_only {
            let (_, node, end) = probe_structure(ocp, &dims, false);
            (node, end)
        } else {
            (node_hess_groups.clone(), end_hess_groups.clone())
        };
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
        let (rows, cols) = t.hessian_pattern();
        t.hess_rows = rows;
        t.hess_cols = cols;
        t
    }

    /// Choose the objective and row scales from the derivatives at `y`
    /// (gradient-based, as IPOPT: a row whose gradient exceeds 100 in
    /// max-norm is scaled down to 100), unless the problem fixed them.
    pub fn autoscale(&mut self, y: &[f64]) {
        self.obj_scale = 1.0;
        self.event_scale.iter_mut().for_each(|s| *s = 1.0);
        self.path_scale.iter_mut().for_each(|s| *s = 1.0);
        let ev = self.evaluate(y, true);
        let factor = |g: f64| if g > 100.0 { 100.0 / g } else { 1.0 };
        if self.ocp.scaling.objective.is_none() {
            let g = ev.gradient.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            self.obj_scale = factor(g);
        } else {
            self.obj_scale = self.ocp.scaling.objective.unwrap_or(1.0);
        }
        let mut row_max = vec![0.0f64; self.m_eq + self.m_ineq];
        for (k, v) in ev.jacobian.iter().enumerate() {
            let r = self.jac_rows[k];
            row_max[r] = row_max[r].max(v.abs());
        }
        let e0 = self.m_eq - self.dims.ne;
        for j in 0..self.dims.ne {
            self.event_scale[j] = factor(row_max[e0 + j]);
        }
        for j in 0..self.dims.ng {
            let g = (0..self.n_nodes)
                .map(|k| row_max[self.m_eq + k * self.dims.ng + j])
                .fold(0.0, f64::max);
            self.path_scale[j] = factor(g);
        }
    }

    /// Column of state component `i` at state point `sp`.
    pub fn col_x(&self, sp: usize, i: usize) -> usize {
        sp * self.dims.nx + i
    }

    /// Column of control component `i` at node `k`.
    pub fn col_u(&self, k: usize, i: usize) -> usize {
        self.n_sp * self.dims.nx + k * self.dims.nu + i
    }

    /// Column of parameter `i`.
    pub fn col_p(&self, i: usize) -> usize {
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
    pub fn state_times(&self) -> Vec<f64> {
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
    pub fn node_times(&self) -> Vec<f64> {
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

    /// Row offsets: defects of segment `s` start at `defect_row(s)`,
    /// quadrature rows at `quad_row(s)`.
    fn defect_row(&self, k: usize) -> usize {
        k * self.dims.nx
    }

    fn quad_row(&self, s: usize) -> usize {
        self.n_nodes * self.dims.nx + s * self.dims.nx
    }

    fn bc_row(&self) -> usize {
        self.n_nodes * self.dims.nx + self.segments.len() * self.dims.nx
    }

    /// Emit every Jacobian entry `(row, column, value)` from the current
    /// derivative workspaces, in a fixed order (pattern and values share it).
    fn for_each_jacobian_entry(&self, mut emit: impl FnMut(usize, usize, f64)) {
        let d = &self.dims;
        let (nx, nz, no) = (d.nx, d.nz(), d.node_outputs());
        let sx = &self.ocp.scaling.x;
        for (s, seg) in self.segments.iter().enumerate() {
            let n = seg.lg.len();
            for kl in 0..n {
                let k = seg.node0 + kl;
                let zc = self.z_cols(s, k);
                let row0 = self.defect_row(k);
                // D X: support point j of this segment.
                for j in 0..=n {
                    let dkj = seg.lg.d(kl, j);
                    for i in 0..nx {
                        emit(row0 + i, self.col_x(seg.sp_start + j, i), dkj);
                    }
                }
                // −(h/2) ∂f/∂z, scaled.
                let jac = &self.node_jac[k * no * nz..(k + 1) * no * nz];
                for i in 0..nx {
                    let f = -0.5 * seg.h / sx[i];
                    for (m, &c) in zc.iter().enumerate() {
                        if self.node_jac_mask[i * nz + m] {
                            emit(row0 + i, c, f * jac[i * nz + m] * self.var_scale[c]);
                        }
                    }
                }
            }
            // Quadrature: X_end − X_start − (h/2) Σ w_k f_k.
            let qr = self.quad_row(s);
            for i in 0..nx {
                emit(qr + i, self.col_x(seg.sp_start + n + 1, i), 1.0);
                emit(qr + i, self.col_x(seg.sp_start, i), -1.0);
            }
            for kl in 0..n {
                let k = seg.node0 + kl;
                let zc = self.z_cols(s, k);
                let jac = &self.node_jac[k * no * nz..(k + 1) * no * nz];
                for i in 0..nx {
                    let f = -0.5 * seg.h * seg.lg.weights[kl] / sx[i];
                    for (m, &c) in zc.iter().enumerate() {
                        if self.node_jac_mask[i * nz + m] {
                            emit(qr + i, c, f * jac[i * nz + m] * self.var_scale[c]);
                        }
                    }
                }
            }
        }
        let mut r = self.bc_row();
        for &(i, _) in &self.fixed_initial {
            emit(r, self.col_x(0, i), 1.0);
            r += 1;
        }
        for &(i, _) in &self.fixed_final {
            emit(r, self.col_x(self.n_sp - 1, i), 1.0);
            r += 1;
        }
        let ec = self.e_cols();
        let nze = d.nze();
        for j in 0..d.ne {
            for (m, &c) in ec.iter().enumerate() {
                emit(
                    r + j,
                    c,
                    self.event_scale[j] * self.end_jac[(1 + j) * nze + m] * self.var_scale[c],
                );
            }
        }
        // Path inequalities at the nodes.
        for (s, seg) in self.segments.iter().enumerate() {
            for k in seg.node0..seg.node0 + seg.lg.len() {
                let zc = self.z_cols(s, k);
                let jac = &self.node_jac[k * no * nz..(k + 1) * no * nz];
                for j in 0..d.ng {
                    let row = self.m_eq + k * d.ng + j;
                    for (m, &c) in zc.iter().enumerate() {
                        if self.node_jac_mask[(nx + 1 + j) * nz + m] {
                            emit(
                                row,
                                c,
                                self.path_scale[j] * jac[(nx + 1 + j) * nz + m] * self.var_scale[c],
                            );
                        }
                    }
                }
            }
        }
    }

    /// Evaluate objective, constraints and (with `derivatives`) the
    /// gradient and Jacobian at scaled point `y`.
    pub fn evaluate(&mut self, y: &[f64], derivatives: bool) -> Evaluation {
        let d = self.dims;
        let (nx, nz, no, nze) = (d.nx, d.nz(), d.node_outputs(), d.nze());
        let mut z = std::mem::take(&mut self.zbuf);
        // Node functions.
        for s in 0..self.segments.len() {
            let seg_node0 = self.segments[s].node0;
            for k in seg_node0..seg_node0 + self.segments[s].lg.len() {
                self.gather_z(y, s, k, &mut z[..nz]);
                let t = self.node_time(s, k);
                let out = &mut self.node_out[k * no..(k + 1) * no];
                if derivatives {
                    let jac = &mut self.node_jac[k * no * nz..(k + 1) * no * nz];
                    self.ocp.functions.node_jacobian(t, &z[..nz], out, jac);
                } else {
                    self.ocp.functions.node(t, &z[..nz], out);
                }
            }
        }
        let ec = self.e_cols();
        for (m, &c) in ec.iter().enumerate() {
            z[m] = y[c] * self.var_scale[c];
        }
        if derivatives {
            self.ocp
                .functions
                .endpoint_jacobian(&z[..nze], &mut self.end_out, &mut self.end_jac);
        } else {
            self.ocp.functions.endpoint(&z[..nze], &mut self.end_out);
        }
        self.zbuf = z;

        let sx = &self.ocp.scaling.x;
        let mut c = vec![0.0; self.m_eq + self.m_ineq];
        let mut obj = self.end_out[0];
        for (s, seg) in self.segments.iter().enumerate() {
            let n = seg.lg.len();
            for kl in 0..n {
                let k = seg.node0 + kl;
                let row0 = self.defect_row(k);
                let f = &self.node_out[k * no..k * no + nx];
                for i in 0..nx {
                    let mut dx = 0.0;
                    for j in 0..=n {
                        dx += seg.lg.d(kl, j) * y[self.col_x(seg.sp_start + j, i)];
                    }
                    c[row0 + i] = dx - 0.5 * seg.h * f[i] / sx[i];
                }
                obj += 0.5 * seg.h * seg.lg.weights[kl] * self.node_out[k * no + nx];
            }
            let qr = self.quad_row(s);
            for i in 0..nx {
                let mut q = y[self.col_x(seg.sp_start + n + 1, i)] - y[self.col_x(seg.sp_start, i)];
                for kl in 0..n {
                    let k = seg.node0 + kl;
                    q -= 0.5 * seg.h * seg.lg.weights[kl] * self.node_out[k * no + i] / sx[i];
                }
                c[qr + i] = q;
            }
        }
        let mut r = self.bc_row();
        for &(i, v) in &self.fixed_initial {
            c[r] = y[self.col_x(0, i)] - v / sx[i];
            r += 1;
        }
        for &(i, v) in &self.fixed_final {
            c[r] = y[self.col_x(self.n_sp - 1, i)] - v / sx[i];
            r += 1;
        }
        for j in 0..d.ne {
            c[r + j] = self.event_scale[j] * self.end_out[1 + j];
        }
        for k in 0..self.n_nodes {
            for j in 0..d.ng {
                c[self.m_eq + k * d.ng + j] =
                    self.path_scale[j] * self.node_out[k * no + nx + 1 + j];
            }
        }

        let mut ev = Evaluation {
            objective: self.obj_scale * obj,
            gradient: Vec::new(),
            constraints: c,
            jacobian: Vec::new(),
        };
        if derivatives {
            let mut g = vec![0.0; self.n];
            for (m, &col) in ec.iter().enumerate() {
                g[col] += self.obj_scale * self.end_jac[m] * self.var_scale[col];
            }
            for (s, seg) in self.segments.iter().enumerate() {
                for kl in 0..seg.lg.len() {
                    let k = seg.node0 + kl;
                    let w = self.obj_scale * 0.5 * seg.h * seg.lg.weights[kl];
                    let jac = &self.node_jac[k * no * nz..(k + 1) * no * nz];
                    for (m, col) in self.z_cols(s, k).into_iter().enumerate() {
                        g[col] += w * jac[nx * nz + m] * self.var_scale[col];
                    }
                }
            }
            let mut vals = Vec::with_capacity(self.jac_rows.len());
            self.for_each_jacobian_entry(|_, _, v| vals.push(v));
            ev.gradient = g;
            ev.jacobian = vals;
        }
        ev
    }

    fn hessian_pattern(&self) -> (Vec<usize>, Vec<usize>) {
        self.pattern_of(&self.node_hess_groups, &self.end_hess_groups)
    }

    /// The upper-triangle pattern of node blocks `node_groups`, the endpoint
    /// block `end_groups` and the diagonal.
    fn pattern_of(
        &self,
        node_groups: &[Vec<usize>],
        end_groups: &[Vec<usize>],
    ) -> (Vec<usize>, Vec<usize>) {
        let (mut rows, mut cols) = (Vec::new(), Vec::new());
        let mut block = |cs: &[usize], groups: &[Vec<usize>]| {
            for g in groups {
                for a in 0..g.len() {
                    for b in a..g.len() {
                        let (ca, cb) = (cs[g[a]], cs[g[b]]);
                        rows.push(ca.min(cb));
                        cols.push(ca.max(cb));
                    }
                }
            }
        };
        for (s, seg) in self.segments.iter().enumerate() {
            for k in seg.node0..seg.node0 + seg.lg.len() {
                block(&self.z_cols(s, k), node_groups);
            }
        }
        block(&self.e_cols(), end_groups);
        for i in 0..self.n {
            rows.push(i);
            cols.push(i);
        }
        (rows, cols)
    }

    /// Lagrangian Hessian in the scaled variables at `y` with multipliers
    /// `lambda` (equalities then inequalities, `L = f + λᵀc`), convexified by
    /// clipping each node block's and the endpoint block's eigenvalues at
    /// zero, plus `prox` on the diagonal. Values in the pattern's order.
    pub fn hessian(&mut self, y: &[f64], lambda: &[f64], prox: f64, convexify: bool) -> Vec<f64> {
        let groups = (
            std::mem::take(&mut self.node_hess_groups),
            std::mem::take(&mut self.end_hess_groups),
        );
        let vals = self.hessian_values(y, lambda, prox, convexify, &groups);
        (self.node_hess_groups, self.end_hess_groups) = groups;
        vals
    }

    /// The upper-triangle triplet pattern `(rows, cols)` of the exact
    /// Lagrangian Hessian ([`Transcription::exact_hessian`]), whatever
    /// curvature the subproblem pattern holds; built once.
    pub fn exact_hessian_pattern(&self) -> (&[usize], &[usize]) {
        let (rows, cols) = self
            .full_hess_pattern
            .get_or_init(|| self.pattern_of(&self.full_hess_groups.0, &self.full_hess_groups.1));
        (rows, cols)
    }

    /// The exact (unconvexified) Lagrangian Hessian at `y` with multipliers
    /// `lambda`: values on [`Transcription::exact_hessian_pattern`]'s
    /// triplets (duplicates to be summed).
    pub fn exact_hessian(&mut self, y: &[f64], lambda: &[f64]) -> Vec<f64> {
        let groups = std::mem::take(&mut self.full_hess_groups);
        let vals = self.hessian_values(y, lambda, 0.0, false, &groups);
        self.full_hess_groups = groups;
        vals
    }

    fn hessian_values(
        &mut self,
        y: &[f64],
        lambda: &[f64],
        prox: f64,
        convexify: bool,
        groups: &(Vec<Vec<usize>>, Vec<Vec<usize>>),
    ) -> Vec<f64> {
        let (node_groups, end_groups) = (&groups.0, &groups.1);
        let d = self.dims;
        let (nx, nz, no, nze) = (d.nx, d.nz(), d.node_outputs(), d.nze());
        let sx = &self.ocp.scaling.x;
        let mut vals = Vec::with_capacity(self.hess_rows.len());
        let mut z = vec![0.0; nz.max(nze)];
        let mut w = vec![0.0; no.max(d.endpoint_outputs())];
        let mut h = vec![0.0; nz.max(nze) * nz.max(nze)];
        for s in 0..self.segments.len() {
            let seg = &self.segments[s];
            for kl in 0..seg.lg.len() {
                let k = seg.node0 + kl;
                self.gather_z(y, s, k, &mut z[..nz]);
                let t = self.node_time(s, k);
                let qr = self.quad_row(s);
                let dr = self.defect_row(k);
                for i in 0..nx {
                    w[i] = -0.5 * seg.h / sx[i]
                        * (lambda[dr + i] + seg.lg.weights[kl] * lambda[qr + i]);
                }
                w[nx] = self.obj_scale * 0.5 * seg.h * seg.lg.weights[kl];
                for j in 0..d.ng {
                    w[nx + 1 + j] = self.path_scale[j] * lambda[self.m_eq + k * d.ng + j];
                }
                self.ocp.functions.node_hessian_groups(
                    t,
                    &z[..nz],
                    &w[..no],
                    node_groups,
                    &mut h[..nz * nz],
                );
                let cols = self.z_cols(s, k);
                push_block(
                    &mut vals,
                    &mut h[..nz * nz],
                    &cols,
                    &self.var_scale,
                    node_groups,
                    convexify,
                );
            }
        }
        let ec = self.e_cols();
        for (m, &c) in ec.iter().enumerate() {
            z[m] = y[c] * self.var_scale[c];
        }
        w[0] = self.obj_scale;
        let e0 = self.bc_row() + self.fixed_initial.len() + self.fixed_final.len();
        for j in 0..d.ne {
            w[1 + j] = self.event_scale[j] * lambda[e0 + j];
        }
        self.ocp.functions.endpoint_hessian(
            &z[..nze],
            &w[..d.endpoint_outputs()],
            &mut h[..nze * nze],
        );
        push_block(
            &mut vals,
            &mut h[..nze * nze],
            &ec,
            &self.var_scale,
            end_groups,
            convexify,
        );
        vals.extend(std::iter::repeat_n(prox, self.n));
        vals
    }

    fn build_cones(&self) -> Vec<ConeInstance> {
        let d = &self.dims;
        let mut out = Vec::new();
        for cone in &self.ocp.cones {
            let uses_control = std::iter::once(&cone.t)
                .chain(cone.v.iter())
                .any(|a| a.terms.iter().any(|(i, _)| *i >= d.nx && *i < d.nx + d.nu));
            let map = |a: &Affine, cols: &[usize]| -> Vec<(usize, f64)> {
                a.terms
                    .iter()
                    .filter(|(_, c)| *c != 0.0)
                    .map(|(i, c)| (cols[*i], c * self.var_scale[cols[*i]]))
                    .collect()
            };
            let mut push = |cols: &[usize]| {
                let mut rows = vec![map(&cone.t, cols)];
                let mut constants = vec![cone.t.constant];
                for v in &cone.v {
                    rows.push(map(v, cols));
                    constants.push(v.constant);
                }
                out.push(ConeInstance { rows, constants });
            };
            if uses_control {
                for (s, seg) in self.segments.iter().enumerate() {
                    for k in seg.node0..seg.node0 + seg.lg.len() {
                        push(&self.z_cols(s, k));
                    }
                }
            } else {
                for sp in 0..self.n_sp {
                    let mut cols: Vec<usize> = (0..d.nx).map(|i| self.col_x(sp, i)).collect();
                    cols.extend(std::iter::repeat_n(usize::MAX, d.nu));
                    cols.extend((0..d.np).map(|i| self.col_p(i)));
                    push(&cols);
                }
            }
        }
        out
    }

    /// Scaled decision vector from a guess in problem units.
    pub fn pack(&self, guess: &crate::problem::Guess) -> Vec<f64> {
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
        for i in 0..self.n {
            y[i] = y[i].clamp(self.lower[i], self.upper[i]);
        }
        y
    }
}

/// Scale a symmetric block to the NLP's variables (`S H S`), optionally
/// clip each group's eigenvalues at zero (groups are the connected
/// components of the block's pattern, so clipping them one by one is the
/// same as clipping the block), and push each group's upper triangle in
/// pattern order.
fn push_block(
    vals: &mut Vec<f64>,
    h: &mut [f64],
    cols: &[usize],
    scale: &[f64],
    groups: &[Vec<usize>],
    convexify: bool,
) {
    let n = cols.len();
    for a in 0..n {
        for b in 0..n {
            h[a * n + b] *= scale[cols[a]] * scale[cols[b]];
        }
    }
    for g in groups {
        let m = g.len();
        let sub = nalgebra::DMatrix::from_fn(m, m, |i, j| {
            0.5 * (h[g[i] * n + g[j]] + h[g[j] * n + g[i]])
        });
        let zero = sub.iter().all(|v| *v == 0.0);
        let psd = if !convexify || zero {
            sub
        } else {
            let eig = sub.symmetric_eigen();
            let clipped = eig.eigenvalues.map(|l| l.max(0.0));
            &eig.eigenvectors
                * nalgebra::DMatrix::from_diagonal(&clipped)
                * eig.eigenvectors.transpose()
        };
        for a in 0..m {
            for b in a..m {
                vals.push(psd[(a, b)]);
            }
        }
    }
}

/// The next number in [0, 1) of a deterministic linear congruential
/// sequence (structure probes, the Newton step's null-direction search).
pub(crate) fn unit_random(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 11) as f64) / ((1u64 << 53) as f64)
}

/// Deterministic pseudo-random numbers in ±[0.2, 1] for structure probes.
fn probe_value(state: &mut u64) -> f64 {
    let u = unit_random(state);
    let r = 0.2 + 0.8 * u;
    if (*state >> 7) & 1 == 0 { r } else { -r }
}

/// Probe the node and endpoint functions at three pseudo-random points
/// (scaled by the problem's variable scales) for the structural non-zeros
/// of the node Jacobian and the Hessian groups. An entry that is zero at
/// all three generic points is structurally zero.
fn probe_structure<D: Derivatives>(
    ocp: &Ocp<D>,
    d: &Dims,
    objective_only: bool,
) -> (Vec<bool>, Vec<Vec<usize>>, Vec<Vec<usize>>) {
    let (nz, no, nze, ne) = (d.nz(), d.node_outputs(), d.nze(), d.endpoint_outputs());
    let sc = &ocp.scaling;
    let zscale: Vec<f64> = sc.x.iter().chain(&sc.u).chain(&sc.p).copied().collect();
    let escale: Vec<f64> = sc.x.iter().chain(&sc.x).chain(&sc.p).copied().collect();
    let mut rng = 0x5eed_u64;
    let mut jac_mask = vec![false; no * nz];
    let mut hmask = vec![false; nz * nz];
    let mut emask = vec![false; nze * nze];
    let (mut out, mut jac, mut hess) = (vec![0.0; no], vec![0.0; no * nz], vec![0.0; nz * nz]);
    let mut ehess = vec![0.0; nze * nze];
    let mark = |mask: &mut [bool], vals: &[f64]| {
        for (m, v) in mask.iter_mut().zip(vals) {
            *m |= *v != 0.0 || !v.is_finite();
        }
    };
    for probe in 0..3 {
        let t = ocp.t0 + (ocp.tf - ocp.t0) * (0.23 + 0.27 * probe as f64);
        let z: Vec<f64> = zscale.iter().map(|s| s * probe_value(&mut rng)).collect();
        ocp.functions.node_jacobian(t, &z, &mut out, &mut jac);
        mark(&mut jac_mask, &jac);
        let w: Vec<f64> = (0..no)
            .map(|i| {
                let v = probe_value(&mut rng);
                if objective_only && i != d.nx { 0.0 } else { v }
            })
            .collect();
        ocp.functions.node_hessian(t, &z, &w, &mut hess);
        mark(&mut hmask, &hess);
        let ze: Vec<f64> = escale.iter().map(|s| s * probe_value(&mut rng)).collect();
        let we: Vec<f64> = (0..ne)
            .map(|i| {
                let v = probe_value(&mut rng);
                if objective_only && i != 0 { 0.0 } else { v }
            })
            .collect();
        ocp.functions.endpoint_hessian(&ze, &we, &mut ehess);
        mark(&mut emask, &ehess);
    }
    (jac_mask, components(&hmask, nz), components(&emask, nze))
}

/// Connected components (each ascending) of the variables `mask` touches.
fn components(mask: &[bool], n: usize) -> Vec<Vec<usize>> {
    fn find(p: &mut [usize], i: usize) -> usize {
        let mut r = i;
        while p[r] != r {
            r = p[r];
        }
        p[i] = r;
        r
    }
    let mut parent: Vec<usize> = (0..n).collect();
    let mut used = vec![false; n];
    for a in 0..n {
        for b in 0..n {
            if mask[a * n + b] {
                used[a] = true;
                used[b] = true;
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                if ra != rb {
                    parent[ra] = rb;
                }
            }
        }
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut group_of_root: Vec<Option<usize>> = vec![None; n];
    for i in (0..n).filter(|&i| used[i]) {
        let r = find(&mut parent, i);
        match group_of_root[r] {
            Some(g) => groups[g].push(i),
            None => {
                group_of_root[r] = Some(groups.len());
                groups.push(vec![i]);
            }
        }
    }
    groups
}
