//! The interior-point finish's linear algebra: the inequality items, the
//! condensed KKT matrix's pattern and values, its factorisation and solve.

use clarabel::qdldl::QDLDLFactorisation;

use crate::newton::refined_solve;
use crate::nlp::{ConeInstance, Evaluation, Nlp};
use crate::sparse::Pattern;

/// Iterative refinement ([`refined_solve`]): residual evaluations, at
/// most, and the relative accuracy a solve must reach (directly or
/// through GMRES). 1e-8, not the Newton step's 1e-10: at `μ ≈ 1e-9` the
/// condensed system does not reach 1e-10, and the shifts that make it
/// reach it stall the iteration.
const REFINE_MAX: usize = 10;
const REFINE_ACCEPT: f64 = 1e-8;

/// One inequality of `G ≤ 0`.
#[derive(Clone, Copy)]
pub(super) enum Item {
    /// Inequality row `i` of the NLP.
    Row(usize),
    /// `‖v‖² − t²` of cone `j`.
    Cone(usize),
    /// `−t` of cone `j`.
    Tip(usize),
}

/// The problem's layout: items, the cones' columns and the KKT pattern.
pub(super) struct Layout {
    pub(super) n: usize,
    pub(super) m_eq: usize,
    pub(super) m_ineq: usize,
    pub(super) items: Vec<Item>,
    /// The items' columns.
    pub(super) columns: Columns,
    /// KKT pattern (upper triangle) and the stored position of each
    /// diagonal entry.
    pub(super) pattern: Pattern,
    pub(super) diagonal: Vec<usize>,
    /// Per equality row, its Jacobian triplets.
    pub(super) eq_rows: Vec<Vec<usize>>,
}

/// Where the items' gradients live.
pub(super) struct Columns {
    /// Per cone: sorted distinct columns of all its rows.
    pub(super) cone_cols: Vec<Vec<usize>>,
    /// Per inequality row: its Jacobian triplets.
    pub(super) ineq_rows: Vec<Vec<usize>>,
}

/// The values of `G` at `y` (with `ev`'s inequality rows).
pub(super) fn items_values(
    layout: &Layout,
    cones: &[ConeInstance],
    ev: &Evaluation,
    y: &[f64],
) -> Vec<f64> {
    layout
        .items
        .iter()
        .map(|it| match *it {
            Item::Row(i) => ev.constraints[layout.m_eq + i],
            Item::Cone(j) => {
                let (vals, norm) = cones[j].values(y);
                norm * norm / vals[0] - vals[0]
            }
            Item::Tip(j) => -cones[j].values(y).0[0],
        })
        .collect()
}

/// The values the KKT matrix is assembled from: the exact Hessian's
/// (its pattern's order), the primal diagonal (bound barrier and shift),
/// the items' weights and rows, the items' multipliers and `ρ`.
pub(super) struct Assembly<'a> {
    pub(super) hess: &'a [f64],
    pub(super) diag: &'a [f64],
    /// Per item: the weight on `∇G ∇Gᵀ` (`Σ` condensed, `ρ` in row form),
    /// the factor on its row's coefficients (0 condensed, 1 in row form)
    /// and its row's diagonal (−1 condensed: a decoupled row).
    pub(super) item_weight: &'a [f64],
    pub(super) item_row: &'a [f64],
    pub(super) item_dual: &'a [f64],
    pub(super) w: &'a [f64],
    /// Augmented-Lagrangian weight on `J_EᵀJ_E`.
    pub(super) rho: f64,
    /// Per equality row, its Jacobian triplets (positions in the values).
    pub(super) eq_rows: &'a [Vec<usize>],
    /// Per item, `∇G_q` at the point ([`item_gradient`]).
    pub(super) grads: &'a [Vec<(usize, f64)>],
}

/// The KKT matrix's triplets, always in the same order, as
/// `emit(row, col, value)` with `row ≤ col`: the Lagrangian Hessian, the
/// diagonal, the cones' curvature, the equality rows, `ρ J_EᵀJ_E` and the
/// condensed items `J_Gᵀ Σ J_G`.
pub(super) fn assemble<P: Nlp>(
    nlp: &P,
    layout_items: (&[Item], &Columns, usize, usize),
    ev: &Evaluation,
    y: &[f64],
    a: &Assembly<'_>,
    mut emit: impl FnMut(usize, usize, f64),
) {
    let (items, columns, n, m_eq) = layout_items;
    let cone_cols = &columns.cone_cols;
    let mut put = |r: usize, c: usize, v: f64| {
        if r <= c {
            emit(r, c, v);
        } else {
            emit(c, r, v);
        }
    };
    let (hr, hc) = nlp.exact_hessian_pattern();
    for (k, (&r, &c)) in hr.iter().zip(hc).enumerate() {
        put(r, c, a.hess.get(k).copied().unwrap_or(0.0));
    }
    for i in 0..n {
        put(i, i, a.diag[i]);
    }
    let cones = nlp.cones();
    // The cones' curvature 2w (Σ aᵢaᵢᵀ − a₀a₀ᵀ) on their columns.
    for (q, it) in items.iter().enumerate() {
        if let Item::Cone(j) = *it {
            let cols = &cone_cols[j];
            let dense = cone_dense_rows(&cones[j], cols);
            let (vals, _) = cones[j].values(y);
            let t = vals[0];
            // (2w/t) Σᵢ bᵢbᵢᵀ with bᵢ = aᵢ − (vᵢ/t) a₀: PSD for t > 0.
            let b: Vec<Vec<f64>> = dense[1..]
                .iter()
                .zip(&vals[1..])
                .map(|(ai, vi)| {
                    ai.iter()
                        .zip(&dense[0])
                        .map(|(x, a0)| x - vi / t * a0)
                        .collect()
                })
                .collect();
            let w = a.w[q];
            for p1 in 0..cols.len() {
                for p2 in p1..cols.len() {
                    let v: f64 = b.iter().map(|bi| bi[p1] * bi[p2]).sum();
                    put(cols[p1], cols[p2], 2.0 * w / t * v);
                }
            }
        }
    }
    // Equality rows.
    let (jr, jc) = nlp.jacobian_pattern();
    for (k, (&r, &c)) in jr.iter().zip(jc).enumerate() {
        if r < m_eq {
            put(c, n + r, ev.jacobian.get(k).copied().unwrap_or(0.0));
        }
    }
    for r in 0..m_eq {
        put(n + r, n + r, 0.0);
    }
    // ρ J_EᵀJ_E, row by row over its distinct columns (same order always).
    for row in a.eq_rows {
        let merged = by_column(
            row.iter()
                .map(|&k| (jc[k], ev.jacobian.get(k).copied().unwrap_or(0.0)))
                .collect(),
        );
        for p1 in 0..merged.len() {
            for p2 in p1..merged.len() {
                put(
                    merged[p1].0,
                    merged[p2].0,
                    a.rho * merged[p1].1 * merged[p2].1,
                );
            }
        }
    }
    // The items: weight × ∇G_q ∇G_qᵀ, and each item's row (decoupled where
    // it is condensed).
    for (q, grad) in a.grads.iter().enumerate() {
        for p1 in 0..grad.len() {
            for p2 in p1..grad.len() {
                put(
                    grad[p1].0,
                    grad[p2].0,
                    a.item_weight[q] * grad[p1].1 * grad[p2].1,
                );
            }
        }
        let row = n + m_eq + q;
        for &(c, v) in grad {
            put(c, row, a.item_row[q] * v);
        }
        put(row, row, a.item_dual[q]);
    }
}

/// Every item's gradient at `y` ([`item_gradient`]).
pub(super) fn item_gradients<P: Nlp>(
    nlp: &P,
    items: &[Item],
    ev: &Evaluation,
    y: &[f64],
    columns: &Columns,
) -> Vec<Vec<(usize, f64)>> {
    items
        .iter()
        .map(|&item| item_gradient(nlp, item, ev, y, columns))
        .collect()
}

/// `∇G_q` at `y` as sorted distinct `(column, value)`.
fn item_gradient<P: Nlp>(
    nlp: &P,
    item: Item,
    ev: &Evaluation,
    y: &[f64],
    columns: &Columns,
) -> Vec<(usize, f64)> {
    let cones = nlp.cones();
    let entries: Vec<(usize, f64)> = match item {
        Item::Row(i) => {
            let jc = nlp.jacobian_pattern().1;
            columns.ineq_rows[i]
                .iter()
                .map(|&k| (jc[k], ev.jacobian.get(k).copied().unwrap_or(0.0)))
                .collect()
        }
        Item::Cone(j) => {
            let cols = &columns.cone_cols[j];
            let grad = cone_gradient(&cones[j], cols, y);
            cols.iter().copied().zip(grad).collect()
        }
        Item::Tip(j) => cones[j].rows[0]
            .iter()
            .map(|&(c, coef)| (c, -coef))
            .collect(),
    };
    by_column(entries)
}

/// `(column, value)` entries sorted by column, duplicates summed.
fn by_column(mut entries: Vec<(usize, f64)>) -> Vec<(usize, f64)> {
    entries.sort_by_key(|e| e.0);
    let mut merged: Vec<(usize, f64)> = Vec::with_capacity(entries.len());
    for (c, v) in entries {
        match merged.last_mut() {
            Some(last) if last.0 == c => last.1 += v,
            _ => merged.push((c, v)),
        }
    }
    merged
}

/// A cone's rows as dense vectors over `cols`.
fn cone_dense_rows(cone: &ConeInstance, cols: &[usize]) -> Vec<Vec<f64>> {
    cone.rows
        .iter()
        .map(|row| {
            let mut d = vec![0.0; cols.len()];
            for &(c, coef) in row {
                if let Ok(p) = cols.binary_search(&c) {
                    d[p] += coef;
                }
            }
            d
        })
        .collect()
}

/// `∇(‖v‖²/t − t)` over `cols` at `y`.
pub(super) fn cone_gradient(cone: &ConeInstance, cols: &[usize], y: &[f64]) -> Vec<f64> {
    let (vals, norm) = cone.values(y);
    let t = vals[0];
    let dense = cone_dense_rows(cone, cols);
    let mut g = vec![0.0; cols.len()];
    for (r, row) in dense.iter().enumerate() {
        let f = if r == 0 {
            -(norm * norm) / (t * t) - 1.0
        } else {
            2.0 * vals[r] / t
        };
        for (gp, a) in g.iter_mut().zip(row) {
            *gp += f * a;
        }
    }
    g
}

impl Layout {
    /// The layout of `nlp` (its pattern from the point `y`, evaluation `ev`).
    pub(super) fn new<P: Nlp>(nlp: &P, ev: &Evaluation, y: &[f64]) -> Self {
        let dims = nlp.dims();
        let mut items: Vec<Item> = (0..dims.m_ineq).map(Item::Row).collect();
        let mut cone_cols = Vec::new();
        for (j, cone) in nlp.cones().iter().enumerate() {
            let mut cols: Vec<usize> = cone.rows.iter().flatten().map(|&(c, _)| c).collect();
            cols.sort_unstable();
            cols.dedup();
            cone_cols.push(cols);
            items.push(Item::Cone(j));
            if !cone.rows[0].is_empty() {
                items.push(Item::Tip(j));
            }
        }
        let (n, m_eq) = (dims.n, dims.m_eq);
        let size = n + m_eq + items.len();
        let (mut rows, mut cols) = (Vec::new(), Vec::new());
        let zeros_h = vec![0.0; nlp.exact_hessian_pattern().0.len()];
        let zeros_n = vec![0.0; n];
        let zeros_i = vec![0.0; items.len()];
        let mut eq_rows = vec![Vec::new(); m_eq];
        let mut ineq_rows = vec![Vec::new(); dims.m_ineq];
        for (k, &r) in nlp.jacobian_pattern().0.iter().enumerate() {
            if r < m_eq {
                eq_rows[r].push(k);
            } else {
                ineq_rows[r - m_eq].push(k);
            }
        }
        let columns = Columns {
            cone_cols,
            ineq_rows,
        };
        let grads = item_gradients(nlp, &items, ev, y, &columns);
        let a = Assembly {
            hess: &zeros_h,
            diag: &zeros_n,
            item_weight: &zeros_i,
            item_row: &zeros_i,
            item_dual: &zeros_i,
            w: &zeros_i,
            rho: 0.0,
            eq_rows: &eq_rows,
            grads: &grads,
        };
        assemble(nlp, (&items, &columns, n, m_eq), ev, y, &a, |r, c, _| {
            rows.push(r);
            cols.push(c);
        });
        let pattern = Pattern::new(size, size, &rows, &cols);
        let diagonal: Vec<usize> = (0..size).map(|c| pattern.colptr[c + 1] - 1).collect();
        Self {
            n,
            m_eq,
            m_ineq: dims.m_ineq,
            items,
            columns,
            pattern,
            diagonal,
            eq_rows,
        }
    }
}

/// Solve the factorised system for `rhs` (the unaugmented right-hand
/// side): augmented by `ρ J_Eᵀ b₂`, refined on the stored matrix; `None`
/// if not accurate.
pub(super) fn solve_al<P: Nlp>(
    factor: &mut QDLDLFactorisation<f64>,
    (layout, stored, rho): (&Layout, &[f64], f64),
    nlp: &P,
    ev: &Evaluation,
    rhs: &[f64],
) -> Option<Vec<f64>> {
    let n = layout.n;
    let mut b = rhs.to_vec();
    let (_, jc) = nlp.jacobian_pattern();
    for (r, row) in layout.eq_rows.iter().enumerate() {
        for &k in row {
            b[jc[k]] += rho * ev.jacobian[k] * rhs[n + r];
        }
    }
    refined_solve(
        factor,
        (&layout.pattern, stored),
        b,
        (REFINE_MAX, REFINE_ACCEPT),
    )
}
