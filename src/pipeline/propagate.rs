//! Adaptive Runge–Kutta propagation (Dormand–Prince 5(4), FSAL) for
//! verification of planned paths and for model tests.

use nalgebra::SVector;

/// Tolerances and limits of [`integrate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance per component.
    pub rtol: f64,
    /// Absolute tolerance per component (in the state's units).
    pub atol: f64,
    /// Largest number of accepted plus rejected steps.
    pub max_steps: usize,
}

impl Default for Tolerances {
    fn default() -> Self {
        Self {
            rtol: 1e-10,
            atol: 1e-12,
            max_steps: 2_000_000,
        }
    }
}

/// Why a propagation stopped before its final time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PropagationFailure {
    /// The step budget ([`Tolerances::max_steps`]) ran out.
    StepBudget,
    /// The step size fell below the smallest step (1e-14 of the span).
    StepUnderflow,
    /// The state became non-finite.
    NonFinite,
    /// The caller's stop condition held (an interrupt, or the time budget's
    /// deadline well past: docs/solver.md §14).
    Stopped,
}

impl std::fmt::Display for PropagationFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PropagationFailure::StepBudget => "step budget exhausted",
            PropagationFailure::StepUnderflow => "step size below the smallest step",
            PropagationFailure::NonFinite => "non-finite state",
            PropagationFailure::Stopped => "stopped by an interrupt or the time budget",
        })
    }
}

/// Outcome of a propagation.
#[derive(Debug, Clone, PartialEq)]
pub enum Propagation<const D: usize> {
    /// Reached the final time; the samples at the requested output times.
    Done {
        /// States at the requested times, in order.
        samples: Vec<SVector<f64, D>>,
        /// Accepted steps.
        steps: usize,
    },
    /// Stopped early (step-size underflow, step limit, or a non-finite state).
    Failed {
        /// The time reached (s, or the caller's unit).
        t_reached: f64,
        /// Why.
        reason: PropagationFailure,
    },
}

// Dormand–Prince 5(4) tableau.
const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
const B5: [f64; 7] = [
    35.0 / 384.0,
    0.0,
    500.0 / 1113.0,
    125.0 / 192.0,
    -2187.0 / 6784.0,
    11.0 / 84.0,
    0.0,
];
const B4: [f64; 7] = [
    5179.0 / 57600.0,
    0.0,
    7571.0 / 16695.0,
    393.0 / 640.0,
    -92097.0 / 339200.0,
    187.0 / 2100.0,
    1.0 / 40.0,
];

/// Attempted steps between two checks of the caller's stop condition.
pub const STOP_CHECK_STEPS: usize = 256;

/// Integrate `ẋ = f(t, x, piece)` from `(t0, x0)` and return the state at
/// each of `t_out` (increasing, each ≥ `t0`). `breaks` (increasing) cut
/// time into pieces where `f` may jump: `piece` is the number of breaks at
/// or before the start of the step, and every stage of a step, its end on
/// a break included, is evaluated on the step's own piece. Steps land
/// exactly on every output time and break, and the first stage after a
/// break is evaluated afresh on the next piece. Why: a last stage reused
/// across a jump (first same as last) enters the next step with weight
/// 35/384 but its error estimate with only 71/57600, so the error it makes
/// passes nearly unseen. The loop is bounded: by the step budget, the
/// smallest step, and `halt`, checked every [`STOP_CHECK_STEPS`] steps.
pub fn integrate<const D: usize, F>(
    f: F,
    t0: f64,
    x0: SVector<f64, D>,
    t_out: &[f64],
    breaks: &[f64],
    tol: Tolerances,
    halt: &dyn Fn() -> bool,
) -> Propagation<D>
where
    F: Fn(f64, &SVector<f64, D>, usize) -> SVector<f64, D>,
{
    let mut piece = breaks.iter().filter(|b| **b <= t0).count();
    let mut next_break = piece;
    let mut stops: Vec<f64> = t_out
        .iter()
        .chain(breaks)
        .copied()
        .filter(|t| *t > t0)
        .collect();
    stops.sort_by(f64::total_cmp);
    stops.dedup();
    let mut t = t0;
    let mut x = x0;
    let mut k1 = f(t, &x, piece);
    let span = stops.last().map_or(0.0, |e| e - t0);
    let mut h = (span * 1e-4).max(1e-12);
    let mut samples = Vec::with_capacity(t_out.len());
    let mut out_idx = 0;
    while out_idx < t_out.len() && t_out[out_idx] <= t0 {
        samples.push(x);
        out_idx += 1;
    }
    let mut steps = 0;
    let mut tried = 0;
    for &stop in &stops {
        while t < stop {
            tried += 1;
            if tried > tol.max_steps {
                return Propagation::Failed {
                    t_reached: t,
                    reason: PropagationFailure::StepBudget,
                };
            }
            if tried % STOP_CHECK_STEPS == 0 && halt() {
                return Propagation::Failed {
                    t_reached: t,
                    reason: PropagationFailure::Stopped,
                };
            }
            let last = t + h >= stop - 1e-14 * stop.abs().max(1.0);
            let hh = if last { stop - t } else { h };
            let mut k = [SVector::<f64, D>::zeros(); 7];
            k[0] = k1;
            for s in 1..7 {
                let mut xs = x;
                for (j, kj) in k.iter().enumerate().take(s) {
                    if A[s][j] != 0.0 {
                        xs += kj * (hh * A[s][j]);
                    }
                }
                k[s] = f(t + C[s] * hh, &xs, piece);
            }
            let mut x5 = x;
            let mut x4 = x;
            for s in 0..7 {
                x5 += k[s] * (hh * B5[s]);
                x4 += k[s] * (hh * B4[s]);
            }
            let mut err: f64 = 0.0;
            for i in 0..D {
                let sc = tol.atol + tol.rtol * x[i].abs().max(x5[i].abs());
                err = err.max(((x5[i] - x4[i]) / sc).abs());
            }
            if !err.is_finite() {
                if hh < 1e-14 * span.max(1.0) {
                    return Propagation::Failed {
                        t_reached: t,
                        reason: PropagationFailure::NonFinite,
                    };
                }
                h = hh * 0.1;
                continue;
            }
            if err <= 1.0 {
                t = if last { stop } else { t + hh };
                x = x5;
                k1 = k[6];
                steps += 1;
                if last && breaks.get(next_break) == Some(&stop) {
                    piece += 1;
                    next_break += 1;
                    k1 = f(t, &x, piece);
                }
            }
            let factor = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            if err <= 1.0 && last {
                // Keep the step size that the error allowed before clipping to the stop.
                h = h.max(hh * factor);
            } else {
                h = hh * factor;
            }
            if h < 1e-14 * span.max(1.0) {
                return Propagation::Failed {
                    t_reached: t,
                    reason: PropagationFailure::StepUnderflow,
                };
            }
        }
        while out_idx < t_out.len() && t_out[out_idx] <= t + 1e-14 * t.abs().max(1.0) {
            samples.push(x);
            out_idx += 1;
        }
    }
    Propagation::Done { samples, steps }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `ẋ = +1` before the break at 1 and `−1` after it, from 0: `x(2) = 0`
    /// exactly (every stage is linear in time on its piece), in a handful
    /// of steps at a tolerance far tighter than the jump.
    #[test]
    fn a_jump_at_a_break_is_integrated_exactly() {
        let f = |_t: f64, _x: &SVector<f64, 1>, piece: usize| {
            SVector::<f64, 1>::new(if piece == 0 { 1.0 } else { -1.0 })
        };
        let tol = Tolerances {
            rtol: 1e-13,
            atol: 1e-15,
            max_steps: 10_000,
        };
        let res = integrate(
            f,
            0.0,
            SVector::<f64, 1>::zeros(),
            &[1.0, 2.0],
            &[1.0],
            tol,
            &|| false,
        );
        let Propagation::Done { samples, steps } = res else {
            panic!("propagation failed: {res:?}")
        };
        assert!(
            (samples[0][0] - 1.0).abs() < 1e-14,
            "x(1) = {}",
            samples[0][0]
        );
        assert!(samples[1][0].abs() < 1e-14, "x(2) = {}", samples[1][0]);
        assert!(steps < 100, "{steps} steps");
    }
}
