//! Mirror-image starts: a reverse-sense start whose whole problem is the
//! image of a direct-sense start's under a reflection in, or a half-turn
//! about, the station's body axes that its inertia, the orbit frame and
//! every torque and limit respect (a 180° roll or yaw of a station with a
//! diagonal inertia). Its run is the image of the direct start's, so it
//! reaches an optimum with the same objective and peak, and it is reported
//! as such instead of being solved again.
//!
//! The candidates are the eight sign patterns `S` of the body axes,
//! applied alike to `σ`, `ω`, `h` and `u` (all axial vectors). The test is
//! numerical, so that it follows every term the problem has without a list
//! of them: under `S` the two guesses must be images of each other, the
//! bounds must map, and the two NLPs on the first mesh must agree (the
//! objective, each constraint's magnitude, the objective gradient and
//! `Jᵀc` sign by sign, the cones' values) at the direct guess and at fixed
//! pseudo-random points about it. A problem that is not symmetric fails it
//! where a term breaks the symmetry; the start is then solved as usual.

use zpm_solver::{Guess, Mesh, Nlp, Transcription, unit_random};

use crate::ocp::{self, GuessKind, Sense};
use crate::problem::Problem;

/// Points about the direct guess at which the two NLPs are compared
/// (besides the guess itself).
const PROBES: usize = 3;
/// Relative size of the probes' perturbation.
const PROBE_SIZE: f64 = 0.05;
/// Two values agree when they differ by at most this, relative to
/// `max(1, |value|)`: the mirror of a floating-point evaluation is exact
/// up to the order of sums, far below this.
const AGREE: f64 = 1e-9;

/// Whether the reverse-sense start of `kind` on `mesh` is the mirror image
/// of its direct-sense start (see the module documentation).
pub fn is_mirror(p: &Problem, mesh: &Mesh, kind: GuessKind) -> bool {
    if kind == GuessKind::TorqueFree {
        // Built from a solve, not from the analytic guess compared here.
        return false;
    }
    let direct = ocp::build_toward(p, Some(mesh.clone()), Sense::Direct);
    let reverse = ocp::build_toward(p, Some(mesh.clone()), Sense::Reverse);
    let g_direct = ocp::guess(p, &direct.units, kind, Sense::Direct);
    let g_reverse = ocp::guess(p, &reverse.units, kind, Sense::Reverse);
    let mut tr_d = Transcription::new(&direct.ocp, &direct.mesh, false);
    let mut tr_r = Transcription::new(&reverse.ocp, &reverse.mesh, false);
    let y_d = tr_d.pack(&g_direct);
    let y_r = tr_r.pack(&g_reverse);
    if y_d.len() != y_r.len() {
        return false;
    }
    let np = g_direct.params.len();
    (0..8_u8).any(|bits| {
        let axes: Vec<f64> = (0..3)
            .map(|k| if bits >> k & 1 == 1 { -1.0 } else { 1.0 })
            .collect();
        let s = variable_signs(&tr_d, &axes, np);
        let mirrored = |y: &[f64]| -> Vec<f64> { y.iter().zip(&s).map(|(a, b)| a * b).collect() };
        if !all_agree(&mirrored(&y_d), &y_r) || !bounds_agree(&tr_d, &tr_r, &s) {
            return false;
        }
        let mut rng = 0x5eed_1234_abcd_ef01_u64;
        (0..=PROBES).all(|k| {
            let y: Vec<f64> = y_d
                .iter()
                .map(|v| {
                    if k == 0 {
                        *v
                    } else {
                        let symmetric = 2.0 * unit_random(&mut rng) - 1.0;
                        v + PROBE_SIZE * symmetric * v.abs().max(1.0)
                    }
                })
                .collect();
            nlps_agree(&mut tr_d, &mut tr_r, (&y, &mirrored(&y)), &s)
        })
    })
}

/// The sign of every NLP variable under the body-axis signs `axes`: each
/// of `σ`, `ω`, `h` and `u` (all axial vectors, which a reflection or a
/// half-turn of the body axes maps alike) takes `axes`, the parameters
/// (the peak, a norm) keep theirs.
fn variable_signs<D: zpm_solver::Derivatives>(
    tr: &Transcription<'_, D>,
    axes: &[f64],
    np: usize,
) -> Vec<f64> {
    let state: Vec<f64> = axes.iter().cycle().take(9).copied().collect();
    let control = axes.to_vec();
    let g = Guess {
        state: Box::new(move |_| state.clone()),
        control: Box::new(move |_| control.clone()),
        params: vec![1.0; np],
    };
    tr.pack_unclamped(&g)
        .iter()
        .map(|v| if *v < 0.0 { -1.0 } else { 1.0 })
        .collect()
}

/// Whether the reverse NLP's bounds are the direct one's under `s` (a
/// flipped variable's bounds swap and change sign).
fn bounds_agree<P: Nlp>(d: &P, r: &P, s: &[f64]) -> bool {
    let (ld, ud, lr, ur) = (d.lower(), d.upper(), r.lower(), r.upper());
    (0..s.len()).all(|i| {
        let (l, u) = if s[i] < 0.0 {
            (-ud[i], -ld[i])
        } else {
            (ld[i], ud[i])
        };
        same_bound(l, lr[i]) && same_bound(u, ur[i])
    })
}

/// Equal bounds, infinite ones included.
fn same_bound(a: f64, b: f64) -> bool {
    a == b || agree(a, b)
}

/// Whether the two NLPs agree at `y` (direct) and `y_m = S y` (reverse):
/// the objective, the magnitudes of the constraints row by row (a mirror
/// may change a row's sign), the objective gradient and the gradient
/// `Jᵀc` of `½|c|²` under `S` (sign by sign: these see a wrong sign of a
/// variable that the magnitudes cannot), and the cones' `t` and `‖v‖`.
fn nlps_agree<P: Nlp>(d: &mut P, r: &mut P, (y, y_m): (&[f64], &[f64]), s: &[f64]) -> bool {
    let (ed, er) = (d.evaluate(y, true), r.evaluate(y_m, true));
    if !(ed.is_finite() && er.is_finite()) {
        return false;
    }
    let magnitudes = |a: &[f64], b: &[f64]| {
        a.len() == b.len() && a.iter().zip(b).all(|(x, z)| agree(x.abs(), z.abs()))
    };
    let under_s = |a: &[f64], b: &[f64]| {
        a.len() == s.len() && b.len() == s.len() && (0..s.len()).all(|c| agree(s[c] * a[c], b[c]))
    };
    let cones = |p: &P, y: &[f64]| -> Vec<(f64, f64)> {
        p.cones()
            .iter()
            .map(|c| {
                let (vals, norm) = c.values(y);
                (vals[0], norm)
            })
            .collect()
    };
    let (cd, cr) = (cones(d, y), cones(r, y_m));
    agree(ed.objective, er.objective)
        && magnitudes(&ed.constraints, &er.constraints)
        && under_s(&ed.gradient, &er.gradient)
        && under_s(&jt_c(d, &ed, y.len()), &jt_c(r, &er, y.len()))
        && cd.len() == cr.len()
        && cd
            .iter()
            .zip(&cr)
            .all(|(a, b)| agree(a.0, b.0) && agree(a.1, b.1))
}

/// `Jᵀc` at an evaluation of `p` (`n` variables).
fn jt_c<P: Nlp>(p: &P, ev: &zpm_solver::Evaluation, n: usize) -> Vec<f64> {
    let (rows, cols) = p.jacobian_pattern();
    let mut out = vec![0.0; n];
    for ((&r, &c), v) in rows.iter().zip(cols).zip(&ev.jacobian) {
        out[c] += v * ev.constraints[r];
    }
    out
}

/// Whether `a` and `b` agree to [`AGREE`].
fn all_agree(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, z)| agree(*x, *z))
}

/// Whether `a` and `b` agree to [`AGREE`] relative to `max(1, |a|, |b|)`.
fn agree(a: f64, b: f64) -> bool {
    (a - b).abs() <= AGREE * a.abs().max(b.abs()).max(1.0)
}
