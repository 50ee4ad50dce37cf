//! Error-controlled ph mesh refinement (Patterson, Hager & Rao, "A ph mesh
//! refinement method for optimal control", Optim. Control Appl. Meth. 36,
//! 2015), with a check of the cones and path inequalities between the
//! nodes.
//!
//! For each segment of a solved mesh:
//!
//! - the **collocation error** `e`: the state polynomial `X(τ)` and the
//!   control polynomial `U(τ)` are evaluated at `N + 1` new Legendre–Gauss
//!   points `s_l` of the segment (`N` its degree) and at its end, the
//!   dynamics `f(X, U)` there are integrated from the segment's start by
//!   the exact integral of their interpolant, `X̂(s_l) = X(−1) + (h/2)
//!   ∫_{−1}^{s_l} F`, and `e = max_{l,i} |X̂_i(s_l) − X_i(s_l)| / (1 +
//!   max_j |X_{i,j}|)` (the largest over the segment's state points);
//! - the **excess** `c` between the nodes: on a dense grid of the segment,
//!   the largest `(‖v‖ − t)/|t|` of the cones without control terms, on the
//!   state polynomial, and the largest `g > 0` of the path inequalities on
//!   the state and control polynomials (what the nodes' rows leave
//!   unchecked; `g` is taken as written, so an OCP states its inequalities
//!   relative to their bounds).
//!
//! [`next_mesh`] then raises the degree of a segment whose error exceeds
//! the tolerance by `P = ⌈log_N(e/ε)⌉`, or splits it into
//! `max(⌈(N + P)/N_min⌉, 2)` segments of `N_min` points when `N + P`
//! would exceed `N_max`; a segment whose cones or inequalities bulge past
//! their bounds by more than the excess tolerance is split in two where
//! the bulge is largest (at least [`SPLIT_MARGIN`] from either end). Why both: the degree
//! rise converges spectrally where the solution is smooth, the split
//! isolates the kinks and transients where it is not.

use crate::lg::{lagrange_basis, legendre_gauss};
use crate::mesh::Mesh;
use crate::problem::{Derivatives, Ocp};
use crate::solution::Solution;

/// The ph method's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhSettings {
    /// Largest collocation error `e` a segment may keep (relative to
    /// `1 + max |x|`).
    pub tolerance: f64,
    /// Largest excess between the nodes a segment may keep: relative for
    /// the cones, `g` itself for the path inequalities.
    pub excess_tolerance: f64,
    /// Points per segment after a split (`N_min`).
    pub min_degree: usize,
    /// Most points a segment may have (`N_max`).
    pub max_degree: usize,
    /// Most points the whole mesh may have.
    pub max_nodes: usize,
}

impl Default for PhSettings {
    /// GPOPS-II's defaults for the degrees (3 to 10 after splits, raised to
    /// at most 14 here: the KKT system is dense within a segment, so long
    /// segments cost little until then), 1e-6 for the error, 1e-3 for the
    /// excess between the nodes.
    fn default() -> Self {
        Self {
            tolerance: 1e-6,
            excess_tolerance: 1e-3,
            min_degree: 4,
            max_degree: 14,
            max_nodes: 400,
        }
    }
}

/// What the estimate found on one segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentError {
    /// The segment's LG points.
    pub degree: usize,
    /// The collocation error `e`.
    pub error: f64,
    /// The largest excess between the nodes of the cones (relative) and
    /// of the path inequalities (0 when every one holds).
    pub excess: f64,
    /// Where in the segment the largest excess is, as a fraction of its
    /// length (0.5 when there is none).
    pub excess_at: f64,
}

/// What [`next_mesh`] decided.
#[derive(Debug, Clone, PartialEq)]
pub enum MeshDecision {
    /// Every segment meets both tolerances.
    Converged,
    /// Solve on this mesh next.
    Refine(Mesh),
    /// The next mesh would hold more than [`PhSettings::max_nodes`]
    /// points: this one is the last.
    Budget(Mesh),
}

/// A segment that bulges is split at its largest excess, kept at least
/// this fraction of the segment from either end. Reason: the bulge sits
/// where the peak arc begins or ends, often near a segment's end; the
/// break there is a state point, where a split at the middle leaves the
/// bulge in the shorter half for the next mesh (docs/solver.md §10); the
/// margin keeps slivers out of the mesh.
const SPLIT_MARGIN: f64 = 0.2;

/// Dense points per segment degree for the check between the nodes.
const SAMPLES_PER_DEGREE: usize = 8;

/// The collocation error and the excess between the nodes of every
/// segment of `sol`.
pub fn estimate<D: Derivatives>(ocp: &Ocp<D>, sol: &Solution) -> Vec<SegmentError> {
    (0..sol.segments.len())
        .map(|s| {
            let (cone, path) = (cone_excess(ocp, sol, s), path_excess(ocp, sol, s));
            let (excess, excess_at) = if cone.0 >= path.0 { cone } else { path };
            SegmentError {
                degree: sol.segments[s].nodes.len(),
                error: collocation_error(ocp, sol, s),
                excess,
                excess_at,
            }
        })
        .collect()
}

/// The collocation error of segment `s` (see the module documentation).
fn collocation_error<D: Derivatives>(ocp: &Ocp<D>, sol: &Solution, s: usize) -> f64 {
    let d = ocp.dims();
    let seg = &sol.segments[s];
    let n = seg.nodes.len();
    let m = n + 1;
    let (points, _) = legendre_gauss(m);
    let t_of = |tau: f64| seg.t_start + (tau + 1.0) * 0.5 * seg.h;
    // f at the new points, from the state and control polynomials.
    let mut out = vec![0.0; d.node_outputs()];
    let mut f = Vec::with_capacity(m);
    for &tau in &points {
        let t = t_of(tau);
        let mut z = sol.state_in(s, t);
        z.extend(sol.control_in(s, t));
        z.extend_from_slice(&sol.params);
        ocp.functions.node(t, &z, &mut out);
        f.push(out[..d.nx].to_vec());
    }
    let bary = crate::lg::barycentric_weights(&points);
    let x0 = &sol.states[seg.sp_start];
    // Scale: 1 + the largest |x_i| over the segment's state points.
    let scale: Vec<f64> = (0..d.nx)
        .map(|i| {
            1.0 + (0..=n)
                .map(|j| sol.states[seg.sp_start + j][i].abs())
                .fold(0.0, f64::max)
        })
        .collect();
    let mut worst: f64 = 0.0;
    let targets = points.iter().copied().chain(std::iter::once(1.0));
    for upper in targets {
        let integral = integrate_interpolant(&points, &bary, &f, upper);
        let x = sol.state_in(s, t_of(upper));
        for i in 0..d.nx {
            let xh = x0[i] + 0.5 * seg.h * integral[i];
            worst = worst.max((xh - x[i]).abs() / scale[i]);
        }
    }
    worst
}

/// `∫_{−1}^{upper} F(s) ds` of the Lagrange interpolant `F` of the values
/// `f` at `points` (barycentric weights `bary`), exactly, by Gauss
/// quadrature with as many points mapped onto `[−1, upper]`.
fn integrate_interpolant(points: &[f64], bary: &[f64], f: &[Vec<f64>], upper: f64) -> Vec<f64> {
    let m = points.len();
    let (q, w) = legendre_gauss(m);
    let half = 0.5 * (upper + 1.0);
    let nx = f[0].len();
    let mut total = vec![0.0; nx];
    let mut basis = vec![0.0; m];
    for (&qk, &wk) in q.iter().zip(&w) {
        let x = -1.0 + half * (qk + 1.0);
        lagrange_basis(points, bary, x, &mut basis);
        for (l, b) in basis.iter().enumerate() {
            for i in 0..nx {
                total[i] += half * wk * b * f[l][i];
            }
        }
    }
    total
}

/// The largest relative excess `(‖v‖ − t)/|t|` over a dense grid of
/// segment `s` of the cones without control terms (0 when none bulges),
/// and where it is (a fraction of the segment).
fn cone_excess<D: Derivatives>(ocp: &Ocp<D>, sol: &Solution, s: usize) -> (f64, f64) {
    let d = ocp.dims();
    let state_only: Vec<_> = ocp
        .cones
        .iter()
        .filter(|c| {
            std::iter::once(&c.t)
                .chain(&c.v)
                .all(|a| a.terms.iter().all(|(i, _)| *i < d.nx || *i >= d.nx + d.nu))
        })
        .collect();
    if state_only.is_empty() {
        return (0.0, 0.5);
    }
    let seg = &sol.segments[s];
    let samples = SAMPLES_PER_DEGREE * seg.nodes.len() + 1;
    let mut worst = (0.0, 0.5);
    for k in 0..=samples {
        let t = seg.t_start + seg.h * k as f64 / samples as f64;
        let mut z = sol.state_in(s, t);
        z.extend(std::iter::repeat_n(0.0, d.nu));
        z.extend_from_slice(&sol.params);
        for cone in &state_only {
            let bound = cone.t.eval(&z);
            let norm = cone
                .v
                .iter()
                .map(|a| a.eval(&z).powi(2))
                .sum::<f64>()
                .sqrt();
            let excess = (norm - bound).max(0.0) / bound.abs().max(1e-12);
            if excess > worst.0 {
                worst = (excess, k as f64 / samples as f64);
            }
        }
    }
    worst
}

/// The largest path-inequality value `g > 0` over a dense grid of segment
/// `s`, on the state and control polynomials (0 when every one holds),
/// and where it is (a fraction of the segment).
fn path_excess<D: Derivatives>(ocp: &Ocp<D>, sol: &Solution, s: usize) -> (f64, f64) {
    let d = ocp.dims();
    if d.ng == 0 {
        return (0.0, 0.5);
    }
    let seg = &sol.segments[s];
    let samples = SAMPLES_PER_DEGREE * seg.nodes.len() + 1;
    let mut out = vec![0.0; d.node_outputs()];
    let mut worst = (0.0, 0.5);
    for k in 0..=samples {
        let t = seg.t_start + seg.h * k as f64 / samples as f64;
        let mut z = sol.state_in(s, t);
        z.extend(sol.control_in(s, t));
        z.extend_from_slice(&sol.params);
        ocp.functions.node(t, &z, &mut out);
        let g = out[d.nx + 1..].iter().fold(0.0_f64, |w, &g| w.max(g));
        if g > worst.0 {
            worst = (g, k as f64 / samples as f64);
        }
    }
    worst
}

/// The next mesh after `mesh` with the estimates `errors` (one per
/// segment), by the ph rule of the module documentation.
pub fn next_mesh(mesh: &Mesh, errors: &[SegmentError], s: &PhSettings) -> MeshDecision {
    let mut breaks = vec![mesh.breaks[0]];
    let mut nodes = Vec::new();
    let mut changed = false;
    for (q, e) in errors.iter().enumerate() {
        let (a, b) = (mesh.breaks[q], mesh.breaks[q + 1]);
        let n = mesh.nodes[q];
        let mut pieces = 1;
        let mut degree = n;
        if e.error > s.tolerance {
            let p = ((e.error / s.tolerance).ln() / (n.max(2) as f64).ln())
                .ceil()
                .max(1.0) as usize;
            if n + p <= s.max_degree {
                degree = n + p;
            } else {
                pieces = (n + p).div_ceil(s.min_degree).max(2);
                degree = s.min_degree;
            }
        }
        let mut cuts: Vec<f64> = (1..pieces).map(|k| k as f64 / pieces as f64).collect();
        if e.excess > s.excess_tolerance && cuts.is_empty() {
            degree = degree.max(s.min_degree);
            cuts = vec![e.excess_at.clamp(SPLIT_MARGIN, 1.0 - SPLIT_MARGIN)];
        }
        changed |= !cuts.is_empty() || degree != n;
        for &c in &cuts {
            breaks.push(a + (b - a) * c);
            nodes.push(degree);
        }
        breaks.push(b);
        nodes.push(degree);
    }
    if !changed {
        return MeshDecision::Converged;
    }
    let next = Mesh { breaks, nodes };
    if next.total_nodes() > s.max_nodes {
        MeshDecision::Budget(next)
    } else {
        MeshDecision::Refine(next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(degree: usize, error: f64, excess: f64) -> SegmentError {
        SegmentError {
            degree,
            error,
            excess,
            excess_at: 0.5,
        }
    }

    #[test]
    fn the_ph_rule_raises_degrees_or_splits() {
        let s = PhSettings::default();
        let mesh = Mesh::uniform(3, 5);
        // Within tolerance everywhere: converged.
        let ok = [err(5, 1e-7, 0.0); 3];
        assert_eq!(next_mesh(&mesh, &ok, &s), MeshDecision::Converged);
        // e/ε = 1e2 on a degree-5 segment: P = ⌈log_5 100⌉ = 3, 5 + 3 ≤ 14.
        let raise = [err(5, 1e-7, 0.0), err(5, 1e-4, 0.0), err(5, 1e-7, 0.0)];
        match next_mesh(&mesh, &raise, &s) {
            MeshDecision::Refine(m) => {
                assert_eq!(m.nodes, vec![5, 8, 5]);
                assert_eq!(m.breaks, mesh.breaks);
            }
            other => panic!("{other:?}"),
        }
        // e/ε = 1e8 on degree 5: P = ⌈log_5 1e8⌉ = 12 > 14 − 5: split into
        // ⌈17/4⌉ = 5 segments of 4 points.
        let split = [err(5, 1e-7, 0.0), err(5, 1e-7, 0.0), err(5, 1e2, 0.0)];
        match next_mesh(&mesh, &split, &s) {
            MeshDecision::Refine(m) => {
                assert_eq!(m.nodes, vec![5, 5, 4, 4, 4, 4, 4]);
                assert!((m.breaks[3] - (2.0 / 3.0 + 1.0 / 15.0)).abs() < 1e-15);
                assert_eq!(m.breaks.len(), 8);
            }
            other => panic!("{other:?}"),
        }
        // A bulging cone splits an otherwise converged segment in two.
        let bulge = [err(5, 1e-7, 0.0), err(5, 1e-7, 2e-3), err(5, 1e-7, 0.0)];
        match next_mesh(&mesh, &bulge, &s) {
            MeshDecision::Refine(m) => assert_eq!(m.nodes, vec![5, 5, 5, 5]),
            other => panic!("{other:?}"),
        }
        // It is split where it bulges most, at least SPLIT_MARGIN from an end.
        for (at, cut) in [(0.3, 0.3), (0.02, SPLIT_MARGIN), (0.97, 1.0 - SPLIT_MARGIN)] {
            let near = [
                err(5, 1e-7, 0.0),
                SegmentError {
                    excess_at: at,
                    ..err(5, 1e-7, 2e-3)
                },
                err(5, 1e-7, 0.0),
            ];
            match next_mesh(&mesh, &near, &s) {
                MeshDecision::Refine(m) => {
                    let want = (1.0 + cut) / 3.0;
                    assert!((m.breaks[2] - want).abs() < 1e-15, "{at}: {:?}", m.breaks);
                }
                other => panic!("{other:?}"),
            }
        }
        // Past the node budget: the mesh that would have been.
        let tight = PhSettings { max_nodes: 16, ..s };
        assert!(matches!(
            next_mesh(&mesh, &raise, &tight),
            MeshDecision::Budget(_)
        ));
    }

    #[test]
    fn the_interpolant_integral_is_exact_for_polynomials() {
        // F(s) = 3s² + 1 on 3 points: ∫_{−1}^{u} = u³ + u + 2.
        let (p, _) = legendre_gauss(3);
        let bary = crate::lg::barycentric_weights(&p);
        let f: Vec<Vec<f64>> = p.iter().map(|s| vec![3.0 * s * s + 1.0]).collect();
        for u in [-0.5, 0.2, 1.0] {
            let got = integrate_interpolant(&p, &bary, &f, u)[0];
            assert!((got - (u * u * u + u + 2.0)).abs() < 1e-14, "{u}: {got}");
        }
    }
}
