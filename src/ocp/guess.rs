//! Initial guesses for the ZPM problem (nondimensional), and the starts of
//! a multi-start solve.
//!
//! A 180° turn ends on the boundary `|σ_f| = 1` of the principal MRP set,
//! where `σ_f` and its shadow `−σ_f` are the same attitude: the turn can go
//! either way round, and the two senses are different local optima. Every
//! guess is therefore built toward a [`Sense`].

use nalgebra::Vector3;
use serde::Serialize;
use zpm_solver::Guess;

use crate::model;
use crate::ocp::Units;
use crate::problem::{ObjectiveKind, Problem};

/// The initial guesses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GuessKind {
    /// Eigen-axis rotation with a smoothstep profile (the default).
    SmoothEigenAxis,
    /// Eigen-axis rotation at constant rate.
    LinearEigenAxis,
    /// Eigen-axis attitude profile, but LVLH-hold rates (no maneuver rate).
    HoldRates,
    /// The smooth eigen-axis rotation done in the first half of the time,
    /// then the target attitude held (a gravity-gradient start). Why: the
    /// gravity gradient makes the problem's local optima differ in when
    /// the station turns (some reach the target region early and use the
    /// torque there, overshooting and coming back), and a start spread
    /// over the whole time finds only the basins of the middle.
    EarlyEigenAxis,
    /// The initial attitude held for the first half of the time, then the
    /// smooth eigen-axis rotation (the time mirror of
    /// [`GuessKind::EarlyEigenAxis`], for the same reason).
    LateEigenAxis,
    /// MRPs linear in time from `σ₀` to the target, with the rates that
    /// make the MRP kinematics hold.
    LinearMrp,
    /// The optimum of the same maneuver without environment torques (for a
    /// gravity-gradient problem): the torque-free path as a start.
    TorqueFree,
    /// A half turn about the body roll axis in the first half of the time,
    /// then the eigen-axis turn from there to the target (a
    /// gravity-gradient start). Why: a half turn about a principal axis
    /// is again an equilibrium of the gravity gradient, and the lowest
    /// optima of some skew-axis turns pass near one (a 180° turn about
    /// (−1, 0.3, −0.2) whose optimum turns through the yaw half turn needs
    /// 2.9 times less peak momentum than the best eigen-axis basin).
    #[serde(rename = "via-roll-half-turn")]
    ViaRoll,
    /// As [`GuessKind::ViaRoll`], through the pitch half turn.
    #[serde(rename = "via-pitch-half-turn")]
    ViaPitch,
    /// As [`GuessKind::ViaRoll`], through the yaw half turn.
    #[serde(rename = "via-yaw-half-turn")]
    ViaYaw,
}

impl GuessKind {
    /// The kinds of the guess study (`zpm reproduce`): the eigen-axis
    /// turns spread over the whole time ([`GuessKind::EarlyEigenAxis`],
    /// [`GuessKind::LateEigenAxis`], [`GuessKind::LinearMrp`] and
    /// [`GuessKind::TorqueFree`] join them in [`crate::ocp::starts`]).
    pub const ALL: [GuessKind; 3] = [
        GuessKind::SmoothEigenAxis,
        GuessKind::LinearEigenAxis,
        GuessKind::HoldRates,
    ];
}

/// Which way round a turn goes: toward the problem's final MRP, or, for a
/// 180° turn (`|σ_f| = 1`), toward its shadow `−σ_f` the other way round.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sense {
    /// Toward `σ_f` (the rotation by `Φ` about `e`).
    Direct,
    /// Toward `−σ_f` (the rotation by `Φ − 360°` about `e`).
    Reverse,
}

/// The fraction of the duration at which [`GuessKind::EarlyEigenAxis`]
/// ends its turn and [`GuessKind::LateEigenAxis`] begins its own: half, so
/// that the hold lasts as long as the turn.
pub const HALF_TIME: f64 = 0.5;

/// `|σ_f|` within this of 1 makes a turn of 180°, with two senses.
pub const HALF_TURN_TOLERANCE: f64 = 1e-9;

/// Whether the problem's turn ends on `|σ_f| = 1`, so that both senses
/// reach its final attitude.
pub fn has_two_senses(p: &Problem) -> bool {
    (p.maneuver.sigma_f.norm() - 1.0).abs() <= HALF_TURN_TOLERANCE
}

/// The final MRP of a sense.
pub fn target_mrp(p: &Problem, sense: Sense) -> Vector3<f64> {
    match sense {
        Sense::Direct => p.maneuver.sigma_f,
        Sense::Reverse => -p.maneuver.sigma_f,
    }
}

/// The default initial guess: the smooth eigen-axis rotation, direct sense.
pub fn default_guess(p: &Problem, units: &Units) -> Guess {
    guess(p, units, GuessKind::SmoothEigenAxis, Sense::Direct)
}

/// An analytic initial guess of the given kind toward `sense`
/// (nondimensional); [`GuessKind::TorqueFree`] is built by the pipeline
/// from a solve, here it falls back to the smooth eigen-axis rotation.
///
/// The eigen-axis guesses are `σ(s) = MRP(R(e, Φ' f(s)) C(σ₀))` with
/// `Φ' = Φ` (direct) or `Φ − 2π` (reverse) and `f` a smoothstep or linear
/// profile of `s = t/T` (over `s ≤` [`HALF_TIME`] for
/// [`GuessKind::EarlyEigenAxis`], over `s ≥` it for
/// [`GuessKind::LateEigenAxis`]), the rate the LVLH hold plus the
/// eigen-axis rate (or the hold alone for [`GuessKind::HoldRates`]); zero control, the
/// initial momentum held, `p̄` its norm (the least drive scale: 1).
pub fn guess(p: &Problem, units: &Units, kind: GuessKind, sense: Sense) -> Guess {
    let t_end = p.maneuver.duration_s / units.time_s();
    let h0 = p.maneuver.h_initial_nms / units.momentum_nms();
    let state: Box<dyn Fn(f64) -> Vec<f64> + Send + Sync> = match kind {
        GuessKind::LinearMrp => linear_mrp(p, sense, t_end, h0),
        GuessKind::ViaRoll => via_half_turn(p, 0, sense, t_end, h0),
        GuessKind::ViaPitch => via_half_turn(p, 1, sense, t_end, h0),
        GuessKind::ViaYaw => via_half_turn(p, 2, sense, t_end, h0),
        _ => eigen_axis(p, kind, sense, t_end, h0),
    };
    // The least-drive scale starts at the limits themselves (s = 1).
    let param = if p.objective == ObjectiveKind::LeastDriveScale {
        1.0
    } else {
        h0.norm()
    };
    Guess {
        state,
        control: Box::new(|_| vec![0.0; 3]),
        params: vec![param],
    }
}

/// The eigen-axis rotation guesses (see [`guess`]).
fn eigen_axis(
    p: &Problem,
    kind: GuessKind,
    sense: Sense,
    t_end: f64,
    h0: Vector3<f64>,
) -> Box<dyn Fn(f64) -> Vec<f64> + Send + Sync> {
    let m = p.maneuver.clone();
    let target = target_mrp(p, sense);
    let angle = match sense {
        Sense::Direct => m.angle_rad,
        Sense::Reverse => m.angle_rad - std::f64::consts::TAU,
    };
    let c0 = model::dcm(&m.sigma0);
    // The turn's window [a, b] of s = t/T: the smoothstep over it.
    let (a, b) = match kind {
        GuessKind::EarlyEigenAxis => (0.0, HALF_TIME),
        GuessKind::LateEigenAxis => (HALF_TIME, 1.0),
        _ => (0.0, 1.0),
    };
    let profile = move |s: f64| match kind {
        GuessKind::LinearEigenAxis => (s, 1.0),
        _ => {
            let u = ((s - a) / (b - a)).clamp(0.0, 1.0);
            (smoothstep(u), 6.0 * u * (1.0 - u) / (b - a))
        }
    };
    let axis = m.axis;
    Box::new(move |t: f64| {
        let s = (t / t_end).clamp(0.0, 1.0);
        let (f, df) = profile(s);
        let mut sigma = model::mrp_from_dcm(&(model::dcm_from_axis_angle(&axis, angle * f) * c0));
        // On |σ| = 1 the principal set is ambiguous: take the
        // representative of the target's sense.
        let shadow = -sigma;
        if (shadow - target).norm() < (sigma - target).norm() && sigma.norm() > 1.0 - 1e-9 {
            sigma = shadow;
        }
        let rate = if kind == GuessKind::HoldRates {
            0.0
        } else {
            angle * df / t_end
        };
        let w = model::orbit_frame_rate(&sigma, 1.0) + axis * rate;
        vec![
            sigma[0], sigma[1], sigma[2], w[0], w[1], w[2], h0[0], h0[1], h0[2],
        ]
    })
}

/// The body rate (nondimensional) that makes `σ̇ = G(σ)(ω − ω_o(σ))`
/// hold: `ω = ω_o + 16 G(σ)ᵀ σ̇ / (1 + σᵀσ)²` (`G Gᵀ = ((1 + σᵀσ)/4)² I`).
fn kinematic_rate(sigma: &Vector3<f64>, sigma_dot: &Vector3<f64>) -> Vector3<f64> {
    let g = model::mrp_rate_matrix(sigma);
    let k = 16.0 / (1.0 + sigma.norm_squared()).powi(2);
    model::orbit_frame_rate(sigma, 1.0) + g.transpose() * sigma_dot * k
}

/// MRPs linear in time toward the sense's target, with the rates of
/// [`kinematic_rate`].
fn linear_mrp(
    p: &Problem,
    sense: Sense,
    t_end: f64,
    h0: Vector3<f64>,
) -> Box<dyn Fn(f64) -> Vec<f64> + Send + Sync> {
    let sigma0 = p.maneuver.sigma0;
    let target = target_mrp(p, sense);
    Box::new(move |t: f64| {
        let s = (t / t_end).clamp(0.0, 1.0);
        let sigma = sigma0 + (target - sigma0) * s;
        let sigma_dot = (target - sigma0) / t_end;
        let w = kinematic_rate(&sigma, &sigma_dot);
        vec![
            sigma[0], sigma[1], sigma[2], w[0], w[1], w[2], h0[0], h0[1], h0[2],
        ]
    })
}

/// Samples of a via path's MRP table over `s = t/T`.
const VIA_SAMPLES: usize = 2000;

/// The smoothstep `3u² − 2u³` of `u` clamped to [0, 1].
fn smoothstep(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// The MRP path of a via start (see [`GuessKind::ViaRoll`]) for one sense
/// of its first half turn (`sign` ±1): `VIA_SAMPLES + 1` MRPs over
/// `s = t/T`, each the representative (the principal MRP or, on
/// `|σ| = 1`, its shadow) nearest the previous one, so that the path is
/// continuous where it runs along the half turns.
fn via_table(
    c0: &nalgebra::Matrix3<f64>,
    axis: &Vector3<f64>,
    sign: f64,
    target: &Vector3<f64>,
) -> Vec<Vector3<f64>> {
    let pi = std::f64::consts::PI;
    let c_via = model::dcm_from_axis_angle(axis, pi) * c0;
    let rel = model::mrp_from_dcm(&(model::dcm(target) * c_via.transpose()));
    let (e2, phi2) = if rel.norm() > 0.0 {
        (rel / rel.norm(), 4.0 * rel.norm().atan())
    } else {
        (Vector3::x(), 0.0)
    };
    let mut table: Vec<Vector3<f64>> = Vec::with_capacity(VIA_SAMPLES + 1);
    for i in 0..=VIA_SAMPLES {
        let s = i as f64 / VIA_SAMPLES as f64;
        let c = if s <= HALF_TIME {
            model::dcm_from_axis_angle(axis, sign * pi * smoothstep(s / HALF_TIME)) * c0
        } else {
            let f = smoothstep((s - HALF_TIME) / (1.0 - HALF_TIME));
            model::dcm_from_axis_angle(&e2, phi2 * f) * c_via
        };
        let mut sigma = model::mrp_from_dcm(&c);
        // On |σ| = 1 the shadow −σ is the same attitude.
        if let Some(prev) = table.last()
            && sigma.norm() > 1.0 - 1e-6
            && (-sigma - prev).norm() < (sigma - prev).norm()
        {
            sigma = -sigma;
        }
        table.push(sigma);
    }
    table
}

/// The via guesses (see [`GuessKind::ViaRoll`]): a smoothstep half turn
/// about body axis `k` over the first half of the time, then the
/// smoothstep eigen-axis turn from there to the sense's target; of the
/// two senses of the half turn, the one whose MRP path is continuous and
/// ends on the target (from an initial attitude other than the LVLH
/// frame neither may be: a path that crosses `|σ| = 1` jumps to the
/// shadow set there, as the eigen-axis guesses do). The rates are those
/// of [`kinematic_rate`].
fn via_half_turn(
    p: &Problem,
    k: usize,
    sense: Sense,
    t_end: f64,
    h0: Vector3<f64>,
) -> Box<dyn Fn(f64) -> Vec<f64> + Send + Sync> {
    let c0 = model::dcm(&p.maneuver.sigma0);
    let target = target_mrp(p, sense);
    let mut axis = Vector3::zeros();
    axis[k] = 1.0;
    let score = |t: &[Vector3<f64>]| {
        let jump = t
            .windows(2)
            .map(|w| (w[1] - w[0]).norm())
            .fold(0.0, f64::max);
        jump + t.last().map_or(f64::INFINITY, |l| (l - target).norm())
    };
    let plus = via_table(&c0, &axis, 1.0, &target);
    let minus = via_table(&c0, &axis, -1.0, &target);
    let table = if score(&minus) < score(&plus) {
        minus
    } else {
        plus
    };
    Box::new(move |t: f64| {
        let x = (t / t_end).clamp(0.0, 1.0) * VIA_SAMPLES as f64;
        let i = (x.floor() as usize).min(VIA_SAMPLES - 1);
        let (a, b) = (table[i], table[i + 1]);
        let sigma = a + (b - a) * (x - i as f64);
        let sigma_dot = (b - a) * VIA_SAMPLES as f64 / t_end;
        let w = kinematic_rate(&sigma, &sigma_dot);
        vec![
            sigma[0], sigma[1], sigma[2], w[0], w[1], w[2], h0[0], h0[1], h0[2],
        ]
    })
}

/// One start of a multi-start solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct Start {
    /// Its initial guess.
    pub guess: GuessKind,
    /// Which way round.
    pub sense: Sense,
}

/// How many starts of [`starts`] come before the via starts: the first
/// six of the analytic list.
pub const HEAD_STARTS: usize = 6;

/// The deterministic list of starts for `p`, most promising first: the
/// smooth eigen-axis rotation, the early turn of a gravity-gradient
/// problem, linear MRPs, the other sense of a 180° turn, a
/// gravity-gradient problem's torque-free optimum and late turn, the
/// other sense of linear MRPs and of the early and late turns, then the
/// other analytic guesses; with the gravity gradient the via starts
/// ([`GuessKind::ViaRoll`] and its kin, each sense) follow the first
/// [`HEAD_STARTS`]. A solve uses the first `solver.starts`
/// ([`default_start_count`] by default).
pub fn starts(p: &Problem) -> Vec<Start> {
    use GuessKind::*;
    use Sense::{Direct, Reverse};
    let two = has_two_senses(p);
    let gg = p.gravity_gradient;
    // (guess, sense, whether the problem has it), in the order above.
    let base: Vec<Start> = [
        (SmoothEigenAxis, Direct, true),
        (EarlyEigenAxis, Direct, gg),
        (LinearMrp, Direct, true),
        (SmoothEigenAxis, Reverse, two),
        (TorqueFree, Direct, gg),
        (LateEigenAxis, Direct, gg),
        (LinearMrp, Reverse, two),
        (EarlyEigenAxis, Reverse, two && gg),
        (LateEigenAxis, Reverse, two && gg),
        (LinearEigenAxis, Direct, true),
        (HoldRates, Direct, true),
    ]
    .into_iter()
    .filter(|&(_, _, has)| has)
    .map(|(guess, sense, _)| Start { guess, sense })
    .collect();
    let (head, tail) = base.split_at(HEAD_STARTS.min(base.len()));
    let mut list = head.to_vec();
    list.extend(via_starts(p));
    list.extend_from_slice(tail);
    list
}

/// The via starts of `p` (none without the gravity gradient): through
/// the roll, pitch and yaw half turns, each sense of a 180° turn, but not
/// through a half turn that is the target itself (that start is the
/// early turn).
fn via_starts(p: &Problem) -> Vec<Start> {
    use GuessKind::{ViaPitch, ViaRoll, ViaYaw};
    if !p.gravity_gradient {
        return Vec::new();
    }
    let senses: &[Sense] = if has_two_senses(p) {
        &[Sense::Direct, Sense::Reverse]
    } else {
        &[Sense::Direct]
    };
    let c0 = model::dcm(&p.maneuver.sigma0);
    let target = model::dcm(&p.maneuver.sigma_f);
    let mut list = Vec::new();
    for &sense in senses {
        for (k, guess) in [ViaRoll, ViaPitch, ViaYaw].into_iter().enumerate() {
            let mut axis = Vector3::zeros();
            axis[k] = 1.0;
            let via = model::dcm_from_axis_angle(&axis, std::f64::consts::PI) * c0;
            // The angle between the half turn and the target (rad), from
            // the trace of their relative rotation.
            let cos = (((target * via.transpose()).trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
            if cos.acos() > VIA_DISTINCT_RAD {
                list.push(Start { guess, sense });
            }
        }
    }
    list
}

/// A half turn within this angle of the target (rad) is the target.
const VIA_DISTINCT_RAD: f64 = 1e-3;

/// The default `solver.starts` of `p`: the first [`HEAD_STARTS`] and
/// every via start. Why the via starts: with the gravity gradient the
/// lowest basin is often reached only through a half turn (see
/// [`GuessKind::ViaRoll`]), and a start far above the best stops at the
/// screening tolerance, so the extra starts cost a few iterations each.
pub fn default_start_count(p: &Problem) -> usize {
    starts(p).len().min(HEAD_STARTS + via_starts(p).len())
}
