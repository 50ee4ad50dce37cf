//! Lagrangian Hessians of the transcribed NLP: the subproblem model on the
//! probed pattern (node blocks convexified by eigenvalue clipping) and the
//! exact one.

use super::Transcription;
use crate::problem::Derivatives;

impl<D: Derivatives> Transcription<'_, D> {
    /// The upper-triangle pattern of the subproblem Hessian.
    pub(super) fn hessian_pattern_triplets(&self) -> (Vec<usize>, Vec<usize>) {
        self.pattern_of(&self.node_hess_groups, &self.end_hess_groups)
    }

    /// The upper-triangle pattern of node blocks `node_groups`, the endpoint
    /// block `end_groups` and the diagonal (last).
    pub(super) fn pattern_of(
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
    pub(crate) fn hessian(
        &mut self,
        y: &[f64],
        lambda: &[f64],
        prox: f64,
        convexify: bool,
    ) -> Vec<f64> {
        let groups = (
            std::mem::take(&mut self.node_hess_groups),
            std::mem::take(&mut self.end_hess_groups),
        );
        let vals = self.hessian_values(y, lambda, prox, convexify, &groups);
        (self.node_hess_groups, self.end_hess_groups) = groups;
        vals
    }

    /// The exact (unconvexified) Lagrangian Hessian at `y` with multipliers
    /// `lambda`: values on the exact pattern's triplets (duplicates to be
    /// summed).
    pub(crate) fn exact_hessian(&mut self, y: &[f64], lambda: &[f64]) -> Vec<f64> {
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
            psd_part(sub)
        };
        for a in 0..m {
            for b in a..m {
                vals.push(psd[(a, b)]);
            }
        }
    }
}

/// Implicit QR iterations allowed to one block's eigen-decomposition (a
/// few per eigenvalue suffice on the model's blocks).
const EIGEN_MAX_ITERATIONS: usize = 1000;

/// The positive semidefinite part of a symmetric block (negative
/// eigenvalues clipped to 0); a block that is not finite, or whose
/// decomposition does not converge, gives 0 (the safe convex model),
/// because nalgebra's unbounded `symmetric_eigen` never returns on NaN.
fn psd_part(sub: nalgebra::DMatrix<f64>) -> nalgebra::DMatrix<f64> {
    let m = sub.nrows();
    if !sub.iter().all(|v| v.is_finite()) {
        return nalgebra::DMatrix::zeros(m, m);
    }
    match sub.try_symmetric_eigen(f64::EPSILON, EIGEN_MAX_ITERATIONS) {
        Some(eig) => {
            let clipped = eig.eigenvalues.map(|l| l.max(0.0));
            &eig.eigenvectors
                * nalgebra::DMatrix::from_diagonal(&clipped)
                * eig.eigenvectors.transpose()
        }
        None => nalgebra::DMatrix::zeros(m, m),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An indefinite block loses its negative eigenvalue; a block with a
    /// NaN gives 0 at once instead of an endless eigen-iteration.
    #[test]
    fn the_psd_part_clips_and_survives_nan() {
        let a = nalgebra::DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let p = psd_part(a);
        let expect = nalgebra::DMatrix::from_element(2, 2, 1.5);
        assert!((p - expect).amax() < 1e-14);
        let bad = nalgebra::DMatrix::from_row_slice(2, 2, &[f64::NAN, 0.0, 0.0, 1.0]);
        assert_eq!(psd_part(bad), nalgebra::DMatrix::zeros(2, 2));
    }
}
