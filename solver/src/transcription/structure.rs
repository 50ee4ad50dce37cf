//! Structural sparsity of the node and endpoint functions, found by
//! probing at pseudo-random points.

use crate::problem::{Derivatives, Dims, Ocp};

/// The next number in [0, 1) of a deterministic linear congruential
/// sequence (Knuth's MMIX constants; structure probes, the Newton step's
/// null-direction search, callers' fixed probes): the same numbers on
/// every run.
pub fn unit_random(state: &mut u64) -> f64 {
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
pub(super) fn probe<D: Derivatives>(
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
