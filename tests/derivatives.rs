//! The transcription's exact Lagrangian Hessian (what the interior-point
//! finish and the active-set Newton steps use, docs/solver.md §5, §6a)
//! against central differences of its Lagrangian gradient, at a perturbed
//! start with random multipliers: a wrong curvature term would still let
//! those methods converge, but linearly, so only a direct check shows it.

mod common;
use common::root;

use zpm::ocp::{self, GuessKind, Sense};
use zpm::problem::Problem;
use zpm_solver::{Mesh, Nlp, Transcription, unit_random};

/// `∇f + Jᵀλ` at `y` (scaled, as the NLP evaluates it).
fn lagrangian_gradient(nlp: &mut impl Nlp, y: &[f64], lambda: &[f64]) -> Vec<f64> {
    let ev = nlp.evaluate(y, true);
    let (rows, cols) = nlp.jacobian_pattern();
    let mut g = ev.gradient.clone();
    for k in 0..rows.len() {
        g[cols[k]] += lambda[rows[k]] * ev.jacobian[k];
    }
    g
}

/// The largest difference between `H d` and the central difference of the
/// Lagrangian gradient along `d`, relative to `1 + max|H d|`, over three
/// random directions, for `name`'s problem on a 4 × 5 mesh.
fn hessian_error(name: &str) -> f64 {
    let p = Problem::load(&root().join(format!("problems/{name}.json"))).unwrap();
    let z = ocp::build_toward(&p, Some(Mesh::equal_segments(vec![5; 4])), Sense::Direct);
    let guess = ocp::guess(&p, &z.units, GuessKind::SmoothEigenAxis, Sense::Direct);
    let mut tr = Transcription::new(&z.ocp, &z.mesh, false);
    let dims = tr.dims();
    let mut rng = 0x0dd5_eed5_1234_5678_u64;
    let mut symmetric = || 2.0 * unit_random(&mut rng) - 1.0;
    let y: Vec<f64> = tr
        .pack(&guess)
        .iter()
        .map(|v| v + 0.05 * symmetric() * v.abs().max(0.1))
        .collect();
    let lambda: Vec<f64> = (0..dims.rows()).map(|_| symmetric()).collect();
    let h = tr.exact_hessian(&y, &lambda);
    let (hr, hc) = {
        let (r, c) = tr.exact_hessian_pattern();
        (r.to_vec(), c.to_vec())
    };
    let step = 1e-6;
    let mut worst = 0.0_f64;
    for _ in 0..3 {
        let d: Vec<f64> = (0..dims.n).map(|_| symmetric()).collect();
        let mut hd = vec![0.0; dims.n];
        for k in 0..h.len() {
            let (i, j) = (hr[k], hc[k]);
            hd[i] += h[k] * d[j];
            if i != j {
                hd[j] += h[k] * d[i];
            }
        }
        let at = |s: f64| -> Vec<f64> { y.iter().zip(&d).map(|(a, b)| a + s * b).collect() };
        let plus = lagrangian_gradient(&mut tr, &at(step), &lambda);
        let minus = lagrangian_gradient(&mut tr, &at(-step), &lambda);
        let scale = 1.0 + hd.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        for i in 0..dims.n {
            let fd = (plus[i] - minus[i]) / (2.0 * step);
            worst = worst.max((hd[i] - fd).abs() / scale);
        }
    }
    worst
}

#[test]
fn the_exact_hessian_matches_differences_of_the_gradient() {
    for name in [
        "yaw90_gg",
        "pitch180",
        "euler_axis120_gg",
        "full_tensor_yaw90",
    ] {
        let e = hessian_error(name);
        println!("{name}: {e:.2e}");
        assert!(
            e < 1e-6,
            "{name}: Hessian-vector product off by {e:.2e} (relative)"
        );
    }
}
