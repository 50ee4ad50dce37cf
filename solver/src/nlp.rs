//! The nonlinear program the SQP solves, as a trait: any transcription (or
//! a hand-written NLP) that can state its dimensions, bounds, cones,
//! sparsity patterns, values and Hessians can be solved by
//! [`crate::sqp`]. The LG transcription ([`crate::transcription`]) is one.
//!
//! ```text
//! min f(y)  s.t.  c_E(y) = 0,  c_I(y) ≤ 0,  l ≤ y ≤ u,
//!                 ‖(aᵢᵀ y + bᵢ)ᵢ‖ ≤ a₀ᵀ y + b₀   (second-order cones)
//! ```
//!
//! All quantities are in the NLP's own (scaled) variables.

/// Sizes of an NLP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NlpDims {
    /// Variables.
    pub n: usize,
    /// Equality rows `c_E`.
    pub m_eq: usize,
    /// Inequality rows `c_I ≤ 0`.
    pub m_ineq: usize,
}

impl NlpDims {
    /// Equality plus inequality rows.
    pub fn rows(&self) -> usize {
        self.m_eq + self.m_ineq
    }
}

/// Values of the NLP functions at a point.
#[derive(Debug, Clone, Default)]
pub struct Evaluation {
    /// Objective.
    pub objective: f64,
    /// Objective gradient (empty without derivatives).
    pub gradient: Vec<f64>,
    /// Constraints (equalities, then inequalities).
    pub constraints: Vec<f64>,
    /// Jacobian values in the pattern's triplet order (empty without
    /// derivatives).
    pub jacobian: Vec<f64>,
}

impl Evaluation {
    /// Whether every value is finite.
    pub fn is_finite(&self) -> bool {
        self.objective.is_finite()
            && self.constraints.iter().all(|v| v.is_finite())
            && self.gradient.iter().all(|v| v.is_finite())
            && self.jacobian.iter().all(|v| v.is_finite())
    }
}

/// A second-order cone `‖(aᵢᵀ y + bᵢ)ᵢ‖ ≤ a₀ᵀ y + b₀` in the NLP variables,
/// row 0 the bound `t`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConeInstance {
    /// Sparse rows `(column, coefficient)` (row 0 is `t`).
    pub rows: Vec<Vec<(usize, f64)>>,
    /// Constants `bᵢ`.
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

    /// The violation `max(‖v‖ − t, 0)` at `y`.
    pub fn violation(&self, y: &[f64]) -> f64 {
        let (vals, norm) = self.values(y);
        (norm - vals[0]).max(0.0)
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

/// A nonlinear program with exact second-order cones, in the form the SQP
/// needs: fixed sparsity patterns (triplets, duplicates summed) refilled
/// at every point.
pub trait Nlp {
    /// Sizes.
    fn dims(&self) -> NlpDims;
    /// Lower variable bounds (−∞ for none).
    fn lower(&self) -> &[f64];
    /// Upper variable bounds (+∞ for none).
    fn upper(&self) -> &[f64];
    /// The second-order cones, kept exact in every subproblem.
    fn cones(&self) -> &[ConeInstance];
    /// The constraint Jacobian's triplets `(rows, columns)`, equality rows
    /// first; [`Evaluation::jacobian`] holds values in this order.
    fn jacobian_pattern(&self) -> (&[usize], &[usize]);
    /// The upper-triangle triplets of the subproblem Hessian model
    /// ([`Nlp::hessian`]), the full diagonal included.
    fn hessian_pattern(&self) -> (&[usize], &[usize]);
    /// The upper-triangle triplets of the exact Lagrangian Hessian
    /// ([`Nlp::exact_hessian`]), ending with the full diagonal.
    fn exact_hessian_pattern(&self) -> (&[usize], &[usize]);
    /// Choose objective and row scales from the derivatives at the initial
    /// point `y`; later evaluations use them.
    fn autoscale(&mut self, y: &[f64]);
    /// The factor on the objective that the scaling put there (the
    /// objective [`Nlp::evaluate`] returns over the problem's own): 1
    /// unless [`Nlp::autoscale`] chose one.
    fn objective_scale(&self) -> f64 {
        1.0
    }
    /// Objective and constraints at `y`, with the gradient and the
    /// Jacobian when `derivatives`.
    fn evaluate(&mut self, y: &[f64], derivatives: bool) -> Evaluation;
    /// The subproblem Hessian model at `y` with multipliers `lambda`
    /// (equalities then inequalities, `L = f + λᵀc`), its blocks
    /// convexified when `convexify`, `prox` added on the diagonal; values
    /// in [`Nlp::hessian_pattern`]'s order.
    fn hessian(&mut self, y: &[f64], lambda: &[f64], prox: f64, convexify: bool) -> Vec<f64>;
    /// The exact Lagrangian Hessian at `y` with multipliers `lambda`,
    /// values in [`Nlp::exact_hessian_pattern`]'s order.
    fn exact_hessian(&mut self, y: &[f64], lambda: &[f64]) -> Vec<f64>;
}

#[cfg(test)]
pub(crate) mod testing {
    //! A small dense NLP with linear constraints, for unit tests of the
    //! pieces that take any [`Nlp`].

    use super::{ConeInstance, Evaluation, Nlp, NlpDims};

    /// `min ½|y|²` s.t. `A_E y = b_E`, `A_I y ≤ b_I`, with cones.
    pub(crate) struct DenseNlp {
        pub(crate) a_eq: Vec<Vec<f64>>,
        pub(crate) b_eq: Vec<f64>,
        pub(crate) a_ineq: Vec<Vec<f64>>,
        pub(crate) b_ineq: Vec<f64>,
        pub(crate) cones: Vec<ConeInstance>,
        lower: Vec<f64>,
        upper: Vec<f64>,
        jac: (Vec<usize>, Vec<usize>),
        diag: (Vec<usize>, Vec<usize>),
    }

    impl DenseNlp {
        pub(crate) fn new(a_eq: Vec<Vec<f64>>, b_eq: Vec<f64>, n: usize) -> Self {
            let mut jac = (Vec::new(), Vec::new());
            for r in 0..a_eq.len() {
                for c in 0..n {
                    jac.0.push(r);
                    jac.1.push(c);
                }
            }
            Self {
                a_eq,
                b_eq,
                a_ineq: Vec::new(),
                b_ineq: Vec::new(),
                cones: Vec::new(),
                lower: vec![f64::NEG_INFINITY; n],
                upper: vec![f64::INFINITY; n],
                jac,
                diag: ((0..n).collect(), (0..n).collect()),
            }
        }
    }

    impl Nlp for DenseNlp {
        fn dims(&self) -> NlpDims {
            NlpDims {
                n: self.lower.len(),
                m_eq: self.a_eq.len(),
                m_ineq: self.a_ineq.len(),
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
            (&self.jac.0, &self.jac.1)
        }
        fn hessian_pattern(&self) -> (&[usize], &[usize]) {
            (&self.diag.0, &self.diag.1)
        }
        fn exact_hessian_pattern(&self) -> (&[usize], &[usize]) {
            (&self.diag.0, &self.diag.1)
        }
        fn autoscale(&mut self, _y: &[f64]) {}
        fn evaluate(&mut self, y: &[f64], derivatives: bool) -> Evaluation {
            let rows = self.a_eq.iter().zip(&self.b_eq);
            let rows = rows.chain(self.a_ineq.iter().zip(&self.b_ineq));
            let constraints = rows
                .map(|(a, b)| a.iter().zip(y).map(|(ai, yi)| ai * yi).sum::<f64>() - b)
                .collect();
            Evaluation {
                objective: 0.5 * y.iter().map(|v| v * v).sum::<f64>(),
                gradient: if derivatives { y.to_vec() } else { Vec::new() },
                constraints,
                jacobian: if derivatives {
                    self.a_eq
                        .iter()
                        .chain(&self.a_ineq)
                        .flatten()
                        .copied()
                        .collect()
                } else {
                    Vec::new()
                },
            }
        }
        fn hessian(&mut self, y: &[f64], _l: &[f64], prox: f64, _c: bool) -> Vec<f64> {
            vec![1.0 + prox; y.len()]
        }
        fn exact_hessian(&mut self, y: &[f64], _l: &[f64]) -> Vec<f64> {
            vec![1.0; y.len()]
        }
    }
}
