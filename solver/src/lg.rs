//! Legendre–Gauss points, weights, barycentric interpolation and the LG
//! differentiation matrix (Benson et al. 2006; Garg et al. 2010).
//!
//! On `[−1, 1]` the `N` LG points `τ_1..τ_N` are the roots of `P_N`; the
//! state is approximated by the Lagrange polynomial through the support
//! points `τ_0 = −1, τ_1..τ_N`, and its derivative at `τ_k` (k = 1..N) is
//! `Σ_j D_kj X_j` with the `N × (N+1)` matrix `D` returned here.

use std::f64::consts::PI;

/// `(P_n(x), P_n'(x))` by the three-term recurrence.
pub fn legendre(n: usize, x: f64) -> (f64, f64) {
    if n == 0 {
        return (1.0, 0.0);
    }
    let (mut p0, mut p1) = (1.0, x);
    for k in 2..=n {
        let kf = k as f64;
        let p2 = ((2.0 * kf - 1.0) * x * p1 - (kf - 1.0) * p0) / kf;
        p0 = p1;
        p1 = p2;
    }
    // P_n' = n (x P_n − P_{n−1}) / (x² − 1), valid inside (−1, 1).
    let dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
    (p1, dp)
}

/// The `n ≥ 1` Legendre–Gauss points (ascending) and weights on `[−1, 1]`.
///
/// Newton's method on `P_n` from Tricomi's asymptotic initial guesses,
/// iterated to a correction below 1e-16; the weights are
/// `2 / ((1 − τ²) P_n'(τ)²)`. Accurate to about 1e-15 for `n ≤ 300`.
pub fn legendre_gauss(n: usize) -> (Vec<f64>, Vec<f64>) {
    assert!(n >= 1, "at least one LG point");
    let nf = n as f64;
    let mut nodes = vec![0.0; n];
    let mut weights = vec![0.0; n];
    // Roots are symmetric: compute the positive half (and 0 for odd n).
    for i in 0..n.div_ceil(2) {
        let theta = PI * (i as f64 + 0.75) / (nf + 0.5);
        let mut x = (1.0 - (nf - 1.0) / (8.0 * nf * nf * nf)) * theta.cos();
        for _ in 0..100 {
            let (p, dp) = legendre(n, x);
            let dx = p / dp;
            x -= dx;
            if dx.abs() <= 1e-16 {
                break;
            }
        }
        let (_, dp) = legendre(n, x);
        let w = 2.0 / ((1.0 - x * x) * dp * dp);
        // i-th largest root.
        nodes[n - 1 - i] = x;
        nodes[i] = -x;
        weights[n - 1 - i] = w;
        weights[i] = w;
    }
    if n % 2 == 1 {
        nodes[n / 2] = 0.0;
    }
    (nodes, weights)
}

/// Barycentric weights `b_j = 1 / Π_{k≠j} (x_j − x_k)` of distinct points,
/// rescaled by a common factor (which cancels in every use) to avoid
/// overflow for large point counts.
pub fn barycentric_weights(points: &[f64]) -> Vec<f64> {
    let n = points.len();
    let mut w = vec![1.0; n];
    for j in 0..n {
        for k in 0..n {
            if k != j {
                // Interval length 2: multiply by 2 per factor keeps products O(1).
                w[j] *= 2.0 / (points[j] - points[k]);
            }
        }
    }
    w
}

/// Lagrange basis values `ℓ_j(x)` through `points` (barycentric weights
/// `bary`), written into `out`. Exact at the points themselves.
pub fn lagrange_basis(points: &[f64], bary: &[f64], x: f64, out: &mut [f64]) {
    if let Some(j) = points.iter().position(|&p| p == x) {
        out.iter_mut().for_each(|v| *v = 0.0);
        out[j] = 1.0;
        return;
    }
    let mut sum = 0.0;
    for j in 0..points.len() {
        out[j] = bary[j] / (x - points[j]);
        sum += out[j];
    }
    out.iter_mut().for_each(|v| *v /= sum);
}

/// One LG segment on `[−1, 1]`: points, weights, the support points
/// `[−1, τ_1..τ_N]` and the differentiation matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct LgSegment {
    /// LG points `τ_1..τ_N`.
    pub nodes: Vec<f64>,
    /// Quadrature weights `w_1..w_N` (sum 2).
    pub weights: Vec<f64>,
    /// Support points `τ_0 = −1, τ_1..τ_N` of the state polynomial.
    pub support: Vec<f64>,
    /// Barycentric weights of `support`.
    pub support_bary: Vec<f64>,
    /// Barycentric weights of `nodes` (the control interpolant).
    pub node_bary: Vec<f64>,
    /// `D`, row-major `N × (N+1)`: `D[k][j] = ℓ_j'(τ_{k+1})`.
    pub diff: Vec<f64>,
}

impl LgSegment {
    /// The segment with `n ≥ 1` LG points.
    pub fn new(n: usize) -> Self {
        let (nodes, weights) = legendre_gauss(n);
        let mut support = Vec::with_capacity(n + 1);
        support.push(-1.0);
        support.extend_from_slice(&nodes);
        let support_bary = barycentric_weights(&support);
        let node_bary = barycentric_weights(&nodes);
        let m = n + 1;
        let mut diff = vec![0.0; n * m];
        for k in 0..n {
            let i = k + 1; // row's support index
            let mut diag = 0.0;
            for j in 0..m {
                if j != i {
                    let v = support_bary[j] / support_bary[i] / (support[i] - support[j]);
                    diff[k * m + j] = v;
                    diag -= v;
                }
            }
            diff[k * m + i] = diag;
        }
        Self {
            nodes,
            weights,
            support,
            support_bary,
            node_bary,
            diff,
        }
    }

    /// Number of LG points.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the segment has no points (never, by construction).
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// `D[k][j]`, `k` in `0..N` (LG point `k+1`), `j` in `0..=N` (support).
    pub fn d(&self, k: usize, j: usize) -> f64 {
        self.diff[k * (self.len() + 1) + j]
    }
}
