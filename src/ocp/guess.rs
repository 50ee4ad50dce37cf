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
use crate::problem::Problem;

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
/// initial momentum held, `p̄` its norm.
pub fn guess(p: &Problem, units: &Units, kind: GuessKind, sense: Sense) -> Guess {
    let t_end = p.maneuver.duration_s / units.time_s();
    let h0 = p.maneuver.h_initial_nms / units.momentum_nms();
    let state: Box<dyn Fn(f64) -> Vec<f64> + Send + Sync> = match kind {
        GuessKind::LinearMrp => linear_mrp(p, sense, t_end, h0),
        _ => eigen_axis(p, kind, sense, t_end, h0),
    };
    Guess {
        state,
        control: Box::new(|_| vec![0.0; 3]),
        params: vec![h0.norm()],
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
            (u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u) / (b - a))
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

/// MRPs linear in time toward the sense's target, with the body rate that
/// makes `σ̇ = G(σ)(ω − ω_o(σ))` hold: `ω = ω_o + 16 G(σ)ᵀ σ̇ / (1 + σᵀσ)²`
/// (`G Gᵀ = ((1 + σᵀσ)/4)² I`).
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
        let g = model::mrp_rate_matrix(&sigma);
        let k = 16.0 / (1.0 + sigma.norm_squared()).powi(2);
        let w = model::orbit_frame_rate(&sigma, 1.0) + g.transpose() * sigma_dot * k;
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

/// The deterministic list of starts for `p`, most promising first: the
/// smooth eigen-axis rotation, the early turn of a gravity-gradient
/// problem, linear MRPs, the other sense of a 180° turn, a
/// gravity-gradient problem's torque-free optimum and late turn, the
/// other sense of linear MRPs and of the early and late turns, then the
/// other analytic guesses. A solve uses the first `solver.starts`.
pub fn starts(p: &Problem) -> Vec<Start> {
    use GuessKind::*;
    use Sense::{Direct, Reverse};
    let two = has_two_senses(p);
    let gg = p.gravity_gradient;
    // (guess, sense, whether the problem has it), in the order above.
    [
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
    .collect()
}
