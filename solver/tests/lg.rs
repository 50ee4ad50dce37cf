//! Legendre–Gauss points, weights and differentiation matrix.

use zpm_solver::lg::{LgSegment, legendre, legendre_gauss};

/// ∫_{-1}^{1} x^k dx.
fn moment(k: usize) -> f64 {
    if k % 2 == 1 {
        0.0
    } else {
        2.0 / (k as f64 + 1.0)
    }
}

#[test]
fn nodes_are_roots_and_weights_integrate_exactly() {
    for n in [1usize, 2, 3, 5, 10, 40, 80, 160, 300] {
        let (x, w) = legendre_gauss(n);
        assert!(x.windows(2).all(|p| p[0] < p[1]), "n={n}: not ascending");
        for i in 0..n {
            // Symmetric, and roots of P_n: |P_n(x)| / |P_n'(x)| is the Newton
            // correction, i.e. the node error; it must be below 1e-14.
            assert!((x[i] + x[n - 1 - i]).abs() <= 1e-15, "n={n}: asymmetric");
            let (p, dp) = legendre(n, x[i]);
            assert!((p / dp).abs() < 1e-14, "n={n}: node {i} off by {}", p / dp);
        }
        let sum: f64 = w.iter().sum();
        assert!((sum - 2.0).abs() < 1e-14, "n={n}: Σw = {sum}");
        // Exact for polynomials of degree ≤ 2n − 1 (checked up to degree 60,
        // where the moments are still O(1e-2) and rounding is 1e-15).
        for k in 0..(2 * n).min(60) {
            let q: f64 = x
                .iter()
                .zip(&w)
                .map(|(xi, wi)| wi * xi.powi(k as i32))
                .sum();
            assert!(
                (q - moment(k)).abs() < 1e-14,
                "n={n}, k={k}: {q} vs {}",
                moment(k)
            );
        }
    }
}

#[test]
fn differentiation_matrix_is_exact_for_degree_n() {
    for n in [1usize, 3, 7, 15, 30] {
        let seg = LgSegment::new(n);
        // d/dτ τ^k at the LG points for k ≤ n (the degree of the state polynomial).
        for k in 0..=n {
            for row in 0..n {
                let approx: f64 = (0..=n)
                    .map(|j| seg.d(row, j) * seg.support[j].powi(k as i32))
                    .sum();
                let tau = seg.nodes[row];
                let exact = if k == 0 {
                    0.0
                } else {
                    k as f64 * tau.powi(k as i32 - 1)
                };
                assert!(
                    (approx - exact).abs() < 1e-11 * (n as f64).powi(2),
                    "n={n} k={k}: {approx} vs {exact}"
                );
            }
        }
    }
}
