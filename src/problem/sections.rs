//! Validation of the environment, objective, constraints and solver
//! sections, with their plausibility ranges ([`super::ranges`]).

use nalgebra::{Matrix3, Vector3};

use super::ranges::{
    DEFAULT_TIME_LIMIT_S, MAX_ITERATIONS_LIMIT, MAX_TORQUE_EPSILON, MAX_WEIGHT, MOMENTUM_SCALE,
    RATE_SCALE, Scales, TIME_LIMIT_RANGE_S, TOLERANCE_RANGE, TORQUE_SCALE,
};
use super::spec::{
    ConstraintsSpec, EnvironmentSpec, ObjectiveKind, ObjectiveSpec, RateLimitSpec, SolverSpec,
};
use super::validate::Validator;
use super::{
    DEFAULT_MOMENTUM_TORQUE_EPSILON, DEFAULT_PEAK_WEIGHT_PER_S, DEFAULT_TORQUE_EPSILON, MAX_STARTS,
    Maneuver,
};
use crate::error::InputError;
use crate::model::AeroTorque;

/// Limits per body axis.
pub(super) struct AxisLimits {
    /// `|ω_i| ≤` (rad/s).
    pub(super) rate_rad_s: Option<Vector3<f64>>,
    /// `|h_i| ≤` (N·m·s).
    pub(super) momentum_nms: Option<Vector3<f64>>,
}

/// The objective's weights.
pub(super) struct Weights {
    /// `w_u` (1/(N·m)) of `peak-momentum`.
    pub(super) torque: f64,
    /// `w_τ` (s²) of `momentum-energy` (0 for the other kinds).
    pub(super) momentum_torque: f64,
    /// `w_p` (1/s) of `peak-squared-energy`.
    pub(super) peak: f64,
    /// `w_e` of `peak-squared-energy`.
    pub(super) energy: f64,
}

impl Validator<'_> {
    /// Boundary momenta and rates within the station's scales.
    pub(super) fn maneuver_magnitudes(&self, m: &Maneuver, s: &Scales) -> Result<(), InputError> {
        let h_max = MOMENTUM_SCALE * s.momentum_nms;
        self.bounded(
            "maneuver.initial_momentum_Nms",
            &m.h_initial_nms,
            h_max,
            "N·m·s",
            "1e3 J n",
        )?;
        if let Some(h) = &m.h_final_nms {
            self.bounded("maneuver.final_momentum_Nms", h, h_max, "N·m·s", "1e3 J n")?;
        }
        let w_max = RATE_SCALE * s.rate_rad_s;
        for (key, w) in [
            ("maneuver.initial_rate_rad_s", &m.omega0_rad_s),
            ("maneuver.final_rate_rad_s", &m.omega_f_rad_s),
        ] {
            if let Some(w) = w {
                self.bounded(key, w, w_max, "rad/s", "1e3 n")?;
            }
        }
        Ok(())
    }

    /// The constant disturbance and the aerodynamic torque, finite and
    /// within [`TORQUE_SCALE`] `J n²`.
    pub(super) fn environment(
        &self,
        env: &EnvironmentSpec,
        s: &Scales,
    ) -> Result<(Vector3<f64>, Option<AeroTorque>), InputError> {
        let t_max = TORQUE_SCALE * s.torque_nm;
        let w = self.vector(
            "environment.disturbance_torque_Nm",
            env.disturbance_torque_nm,
            "a finite torque (N·m)",
        )?;
        self.bounded(
            "environment.disturbance_torque_Nm",
            &w,
            t_max,
            "N·m",
            "1e3 J n²",
        )?;
        let Some(a) = &env.aero_torque_nm else {
            return Ok((w, None));
        };
        let key = |k: &str| format!("environment.aero_torque_Nm.{k}");
        let torque = |k: &str, v: [f64; 3]| -> Result<Vector3<f64>, InputError> {
            let x = self.vector(&key(k), v, "a finite torque (N·m)")?;
            self.bounded(&key(k), &x, t_max, "N·m", "1e3 J n²")?;
            Ok(x)
        };
        let phase = |k: &str, v: [f64; 3]| self.vector(&key(k), v, "a finite phase (rad)");
        let aero = AeroTorque {
            a0: torque("a0", a.a0)?,
            a1: torque("a1", a.a1)?,
            phase1_rad: phase("phase1_rad", a.phase1_rad)?,
            a2: torque("a2", a.a2)?,
            phase2_rad: phase("phase2_rad", a.phase2_rad)?,
        };
        Ok((w, Some(aero)))
    }

    /// The objective's weights (the kind's own keys only).
    pub(super) fn objective(
        &self,
        o: &ObjectiveSpec,
        j: &Matrix3<f64>,
        n: f64,
        warnings: &mut Vec<String>,
    ) -> Result<Weights, InputError> {
        let j_ref = j.trace() / 3.0;
        let squared = o.kind == ObjectiveKind::PeakSquaredEnergy;
        if squared && o.torque_weight_per_nm.is_some() {
            return Err(self.err(
                "objective.torque_weight_per_Nm",
                "expected energy_weight for peak-squared-energy (not torque_weight_per_Nm)",
            ));
        }
        // Only the peak-momentum objective has a torque term in 1/(N·m);
        // momentum-energy's is in s².
        let momentum = o.kind == ObjectiveKind::MomentumEnergy;
        if momentum && o.torque_weight_per_nm.is_some() {
            return Err(self.err(
                "objective.torque_weight_per_Nm",
                "expected torque_weight_s2 for momentum-energy (not torque_weight_per_Nm)",
            ));
        }
        if o.kind == ObjectiveKind::TorqueEnergy && o.torque_weight_per_nm.is_some() {
            return Err(self.err(
                "objective.torque_weight_per_Nm",
                "expected this key only with kind peak-momentum (torque-energy has no torque term to weigh)",
            ));
        }
        if !momentum && o.torque_weight_s2.is_some() {
            return Err(self.err(
                "objective.torque_weight_s2",
                "expected this key only with kind momentum-energy",
            ));
        }
        let momentum_torque = match o.torque_weight_s2 {
            _ if !momentum => 0.0,
            Some(w) => {
                let w = self.nonneg("objective.torque_weight_s2", w, "a weight ≥ 0 (s²)")?;
                let epsilon = w * n * n;
                if !epsilon.is_finite() || epsilon > MAX_WEIGHT {
                    return Err(self.err(
                        "objective.torque_weight_s2",
                        format!("expected a weight with w_τ·n² at most {MAX_WEIGHT:e}, got {w}"),
                    ));
                }
                w
            }
            None => DEFAULT_MOMENTUM_TORQUE_EPSILON / (n * n),
        };
        if !squared {
            for (k, v) in [
                ("objective.peak_weight_per_s", o.peak_weight_per_s),
                ("objective.energy_weight", o.energy_weight),
            ] {
                if v.is_some() {
                    return Err(self.err(k, "expected this key only with kind peak-squared-energy"));
                }
            }
        }
        let torque = match o.torque_weight_per_nm {
            Some(w) => {
                let w = self.nonneg(
                    "objective.torque_weight_per_Nm",
                    w,
                    "a weight ≥ 0 (1/(N·m))",
                )?;
                let epsilon = w * j_ref * n * n;
                if !epsilon.is_finite() {
                    return Err(self.err(
                        "objective.torque_weight_per_Nm",
                        format!("expected a weight with w_u·J_ref·n² finite, got {w}"),
                    ));
                }
                if epsilon > MAX_TORQUE_EPSILON {
                    warnings.push(format!(
                        "objective.torque_weight_per_Nm = {w} makes the torque term ε = {epsilon:.3e} \
                         times the peak's scale (above {MAX_TORQUE_EPSILON:e}): the optimum is the \
                         least-torque path, not the least-momentum one"
                    ));
                }
                w
            }
            None => DEFAULT_TORQUE_EPSILON / (j_ref * n * n),
        };
        let weight = |key: &str, v: Option<f64>, default: f64, positive: bool| {
            let w = v.unwrap_or(default);
            let ok = w.is_finite() && w <= MAX_WEIGHT && if positive { w > 0.0 } else { w >= 0.0 };
            if ok {
                Ok(w)
            } else {
                let low = if positive { "(0" } else { "[0" };
                Err(self.err(
                    key,
                    format!("expected a weight in {low}, {MAX_WEIGHT:e}], got {w}"),
                ))
            }
        };
        Ok(Weights {
            torque,
            momentum_torque,
            peak: weight(
                "objective.peak_weight_per_s",
                o.peak_weight_per_s,
                DEFAULT_PEAK_WEIGHT_PER_S,
                false,
            )?,
            energy: weight("objective.energy_weight", o.energy_weight, 1.0, true)?,
        })
    }

    /// The path constraints: the rate and momentum limits per axis.
    pub(super) fn constraints(
        &self,
        c: &ConstraintsSpec,
        s: &Scales,
    ) -> Result<AxisLimits, InputError> {
        let limit = |key: &str, x: f64, max: f64, unit: &str, what: &str| {
            let x = self.positive(key, x, what)?;
            if x > max {
                return Err(self.err(key, format!("expected at most {max:.6e} {unit}, got {x}")));
            }
            Ok(x)
        };
        if let Some(x) = c.momentum_max_nms {
            let max = MOMENTUM_SCALE * s.momentum_nms;
            limit(
                "constraints.momentum_max_Nms",
                x,
                max,
                "N·m·s",
                "a momentum limit > 0 N·m·s",
            )?;
        }
        if let Some(x) = c.torque_max_nm {
            let max = TORQUE_SCALE * s.torque_nm;
            limit(
                "constraints.torque_max_Nm",
                x,
                max,
                "N·m",
                "a torque limit > 0 N·m",
            )?;
        }
        if let Some(x) = c.momentum_rate_max_nm {
            let max = TORQUE_SCALE * s.torque_nm;
            limit(
                "constraints.momentum_rate_max_Nm",
                x,
                max,
                "N·m",
                "a momentum-rate limit > 0 N·m",
            )?;
        }
        self.positive(
            "constraints.mrp_norm_max",
            c.mrp_norm_max,
            "an MRP norm limit > 0",
        )?;
        if let Some(b) = c.quaternion_vector_max {
            for (i, x) in b.iter().enumerate() {
                self.positive(
                    &format!("constraints.quaternion_vector_max[{i}]"),
                    *x,
                    "a bound > 0 on a quaternion component",
                )?;
            }
        }
        let per_axis = |name: &str, r: Option<RateLimitSpec>, max: f64, unit: &str, what: &str| {
            let Some(r) = r else {
                return Ok(None);
            };
            let v = match r {
                RateLimitSpec::All(x) => Vector3::repeat(x),
                RateLimitSpec::PerAxis(v) => Vector3::from(v),
            };
            for i in 0..3 {
                let key = match r {
                    RateLimitSpec::All(_) => format!("constraints.{name}"),
                    RateLimitSpec::PerAxis(_) => format!("constraints.{name}[{i}]"),
                };
                limit(&key, v[i], max, unit, what)?;
            }
            Ok(Some(v))
        };
        Ok(AxisLimits {
            rate_rad_s: per_axis(
                "rate_max_rad_s",
                c.rate_max_rad_s,
                RATE_SCALE * s.rate_rad_s,
                "rad/s",
                "a rate limit > 0 rad/s",
            )?,
            momentum_nms: per_axis(
                "momentum_component_max_Nms",
                c.momentum_component_max_nms,
                MOMENTUM_SCALE * s.momentum_nms,
                "N·m·s",
                "a momentum limit > 0 N·m·s",
            )?,
        })
    }

    /// The fixed end states within the path constraints that hold at every
    /// state point or node: the quaternion bounds at both end attitudes,
    /// the rate limits at both end rates (given, or the LVLH hold), the
    /// momentum component limits at `h(0)` and a fixed `h(Δt)`. Why: a path
    /// starts and ends at these states, so a bound one of them breaks
    /// leaves no path, and the search would only stall (as
    /// `constraints.mrp_norm_max` for the end attitudes).
    pub(super) fn end_states_within(
        &self,
        m: &Maneuver,
        c: &ConstraintsSpec,
        l: &AxisLimits,
        orbit_rate_rad_s: f64,
    ) -> Result<(), InputError> {
        // Rounding of a bound set to an end state's own value.
        const SLACK: f64 = 1e-12;
        let ends = |a: Vector3<f64>, b: Option<Vector3<f64>>| {
            [("initial", Some(a)), ("final", b)]
                .into_iter()
                .filter_map(|(w, x)| x.map(|x| (w, x)))
        };
        let key = |name: &str, per_axis: bool, i: usize| {
            if per_axis {
                format!("constraints.{name}[{i}]")
            } else {
                format!("constraints.{name}")
            }
        };
        if let Some(b) = c.quaternion_vector_max {
            let q = |s: &Vector3<f64>| s * (2.0 / (1.0 + s.norm_squared()));
            for (which, q) in ends(q(&m.sigma0), Some(q(&m.sigma_f))) {
                if let Some(i) = (0..3).find(|&i| q[i].abs() > b[i] * (1.0 + SLACK)) {
                    return Err(self.err(
                        &key("quaternion_vector_max", true, i),
                        format!(
                            "expected a bound ≥ |q{}| = {:.6} of the {which} attitude (every \
                             path passes through it), got {}",
                            i + 1,
                            q[i].abs(),
                            b[i]
                        ),
                    ));
                }
            }
        }
        if let Some(w) = l.rate_rad_s {
            let per_axis = matches!(c.rate_max_rad_s, Some(RateLimitSpec::PerAxis(_)));
            let hold = |s: &Vector3<f64>| crate::model::orbit_frame_rate(s, orbit_rate_rad_s);
            let w0 = m.omega0_rad_s.unwrap_or_else(|| hold(&m.sigma0));
            let wf = m.omega_f_rad_s.unwrap_or_else(|| hold(&m.sigma_f));
            for (which, r) in ends(w0, Some(wf)) {
                if let Some(i) = (0..3).find(|&i| r[i].abs() > w[i] * (1.0 + SLACK)) {
                    return Err(self.err(
                        &key("rate_max_rad_s", per_axis, i),
                        format!(
                            "expected a limit ≥ |ω{}| = {:.6e} rad/s of the {which} rate (every \
                             path starts or ends at it), got {}",
                            i + 1,
                            r[i].abs(),
                            w[i]
                        ),
                    ));
                }
            }
        }
        if let Some(h) = l.momentum_nms {
            let per_axis = matches!(
                c.momentum_component_max_nms,
                Some(RateLimitSpec::PerAxis(_))
            );
            for (which, x) in ends(m.h_initial_nms, m.h_final_nms) {
                if let Some(i) = (0..3).find(|&i| x[i].abs() > h[i] * (1.0 + SLACK)) {
                    return Err(self.err(
                        &key("momentum_component_max_Nms", per_axis, i),
                        format!(
                            "expected a limit ≥ |h{}| = {:.6} N·m·s of the {which} CMG momentum \
                             (every path starts or ends at it), got {}",
                            i + 1,
                            x[i].abs(),
                            h[i]
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The solver section: tolerance, iteration limit, starts (`None`: the
    /// problem's default), time budget.
    pub(super) fn solver(&self, s: &SolverSpec) -> Result<(Option<usize>, f64), InputError> {
        let (lo, hi) = TOLERANCE_RANGE;
        if !(s.tolerance.is_finite() && (lo..=hi).contains(&s.tolerance)) {
            return Err(self.err(
                "solver.tolerance",
                format!(
                    "expected a tolerance in [{lo:e}, {hi:e}], got {}",
                    s.tolerance
                ),
            ));
        }
        if !(1..=MAX_ITERATIONS_LIMIT).contains(&s.max_iterations) {
            return Err(self.err(
                "solver.max_iterations",
                format!(
                    "expected an iteration limit in [1, {MAX_ITERATIONS_LIMIT}], got {}",
                    s.max_iterations
                ),
            ));
        }
        let starts = s.starts;
        if let Some(starts) = starts
            && !(1..=MAX_STARTS).contains(&starts)
        {
            return Err(self.err(
                "solver.starts",
                format!("expected 1 to {MAX_STARTS} starts, got {starts}"),
            ));
        }
        let t = s.time_limit_s.unwrap_or(DEFAULT_TIME_LIMIT_S);
        let (lo, hi) = TIME_LIMIT_RANGE_S;
        if !(t.is_finite() && t > lo && t <= hi) {
            return Err(self.err(
                "solver.time_limit_s",
                format!("expected a time budget in ({lo}, {hi}] s, got {t}"),
            ));
        }
        Ok((starts, t))
    }
}
