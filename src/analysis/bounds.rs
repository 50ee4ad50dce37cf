//! The paper's analytic existence bounds (its Table 1; docs/model.md, existence bounds).
//!
//! For the six maneuvers the paper treats (yaw, roll or pitch by 90° or 180°
//! from LVLH hold, principal body frame, zero initial CMG momentum) each
//! column is `h0_min = max{boundary term, process term}`:
//!
//! - boundary term, no torque: momentum conservation between the two LVLH
//!   holds, `n |J_ini − J_ter| / k_min` (eqs. 16–19);
//! - boundary term, gravity gradient: the same less the most the gravity
//!   gradient can accumulate, `(n |ΔJ_case| − B) / k` with
//!   `B = n² Δt (√3 |Jz − Jy| + 1.5 |Jz − Jx|)` (eqs. 27–32);
//! - process term: the momentum of the average maneuver rate,
//!   `P_a(Θ) = Θ J_a / (Δt k_min)` (eqs. 33–35).
//!
//! For any other maneuver the paper's conditions do not apply; what the
//! general inequalities (16), (28) and (33) still give is computed instead
//! and labelled as such: conservation between the actual end states in
//! inertial space, less the rigorous gravity-gradient accumulation bound
//! `Δt · 3n² (λ_max − λ_min)/2`, and the process term about the actual axis.
//!
//! The boundary term without torque is exact conservation and so a
//! necessary condition (for an envelope that is a sphere of radius
//! `k_min h0`); the process term is an estimate from the average rate (34),
//! not a proof.

use nalgebra::Vector3;
use serde::Serialize;

use crate::model;
use crate::problem::{AxisSpec, NamedAxis, Problem};

/// The two angles the paper treats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum PaperAngle {
    /// 90°.
    Deg90,
    /// 180°.
    Deg180,
}

/// One of the paper's six maneuvers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct PaperCase {
    /// Body axis of the rotation.
    pub axis: NamedAxis,
    /// 90° or 180°.
    pub angle: PaperAngle,
}

impl PaperCase {
    /// The six cases in the paper's row order.
    pub const ALL: [PaperCase; 6] = [
        PaperCase::new(NamedAxis::Yaw, PaperAngle::Deg90),
        PaperCase::new(NamedAxis::Roll, PaperAngle::Deg90),
        PaperCase::new(NamedAxis::Pitch, PaperAngle::Deg90),
        PaperCase::new(NamedAxis::Yaw, PaperAngle::Deg180),
        PaperCase::new(NamedAxis::Roll, PaperAngle::Deg180),
        PaperCase::new(NamedAxis::Pitch, PaperAngle::Deg180),
    ];

    /// A case.
    pub const fn new(axis: NamedAxis, angle: PaperAngle) -> Self {
        Self { axis, angle }
    }

    /// `yaw90`, `roll180`, … (the problem-file stems).
    pub fn label(self) -> String {
        let deg = match self.angle {
            PaperAngle::Deg90 => 90,
            PaperAngle::Deg180 => 180,
        };
        format!("{}{}", self.axis.as_str(), deg)
    }

    /// Θ (rad).
    pub fn angle_rad(self) -> f64 {
        match self.angle {
            PaperAngle::Deg90 => std::f64::consts::FRAC_PI_2,
            PaperAngle::Deg180 => std::f64::consts::PI,
        }
    }
}

/// Which term sets `h0_min`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Term {
    /// The boundary (conservation) term.
    Boundary,
    /// The process (average-rate) term.
    Process,
}

/// One column of Table 1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BoundColumn {
    /// `max{boundary, process}` (N·m·s per gyro).
    #[serde(rename = "h0_min_Nms")]
    pub h0_min_nms: f64,
    /// Boundary term (N·m·s per gyro); negative when the gravity gradient
    /// could in principle supply all of the momentum change.
    #[serde(rename = "boundary_term_Nms")]
    pub boundary_term_nms: f64,
    /// Process term (N·m·s per gyro).
    #[serde(rename = "process_term_Nms")]
    pub process_term_nms: f64,
    /// Which term governs.
    pub governs: Term,
}

impl BoundColumn {
    fn new(boundary_term_nms: f64, process_term_nms: f64) -> Self {
        let governs = if boundary_term_nms >= process_term_nms {
            Term::Boundary
        } else {
            Term::Process
        };
        Self {
            h0_min_nms: boundary_term_nms.max(process_term_nms),
            boundary_term_nms,
            process_term_nms,
            governs,
        }
    }
}

/// Verdict for given hardware `h0` in one column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// `h0 ≥ h0_min`: the condition is met (a path may exist; a solve decides).
    MeetsCondition,
    /// `h0 < boundary term`: below the conservation bound.
    BelowBoundaryTerm,
    /// boundary term ≤ `h0 <` process term: below the average-rate estimate.
    BelowProcessTerm,
}

impl BoundColumn {
    /// The verdict for one gyro's momentum `h0_nms` (N·m·s).
    pub fn verdict(&self, h0_nms: f64) -> Verdict {
        if h0_nms >= self.h0_min_nms {
            Verdict::MeetsCondition
        } else if h0_nms < self.boundary_term_nms {
            Verdict::BelowBoundaryTerm
        } else {
            Verdict::BelowProcessTerm
        }
    }
}

/// Whether the paper's conditions cover a problem.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Coverage {
    /// One of the paper's six cases.
    Paper {
        /// The case label (`yaw90`, …).
        case: String,
    },
    /// Outside them; only the general inequalities apply.
    General {
        /// Why the paper's conditions do not cover it.
        reason: String,
    },
}

/// Both columns of the bounds for one problem.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bounds {
    /// Paper case or general.
    pub coverage: Coverage,
    /// No environment torque.
    pub no_torque: BoundColumn,
    /// With gravity gradient.
    pub gravity_gradient: BoundColumn,
    /// `k_min` used by the no-torque and process terms.
    pub k_min: f64,
    /// `k` used by the gravity-gradient boundary term.
    pub k_gravity_gradient: f64,
    /// Momentum change the boundary term must cover (N·m·s, array total).
    #[serde(rename = "boundary_momentum_Nms")]
    pub boundary_momentum_nms: f64,
    /// The most the gravity gradient can accumulate, `B` (N·m·s).
    #[serde(rename = "gravity_gradient_accumulation_Nms")]
    pub gravity_gradient_accumulation_nms: f64,
    /// How `B` was computed.
    pub gravity_gradient_accumulation_formula: String,
    /// `ΔJ` of eq. (27) (kg·m²), for principal inertia.
    #[serde(rename = "delta_j_kg_m2")]
    pub delta_j_kg_m2: Option<f64>,
}

/// `ΔJ = √3 |Jz − Jy| + 1.5 |Jz − Jx|` (kg·m²; the paper writes 1.732).
pub fn paper_delta_j(j: &Vector3<f64>) -> f64 {
    3f64.sqrt() * (j[2] - j[1]).abs() + 1.5 * (j[2] - j[0]).abs()
}

/// The paper case a problem is, or why it is none.
pub fn classify(p: &Problem) -> Coverage {
    let m = &p.maneuver;
    let reason = if !p.principal {
        Some("the inertia is a full tensor (the paper assumes the body frame is principal)".into())
    } else if m.sigma0.norm() != 0.0 {
        Some("the maneuver does not start from LVLH alignment (maneuver.initial_mrp ≠ 0)".into())
    } else if m.h_initial_nms.norm() != 0.0 {
        Some("the initial CMG momentum is not zero".into())
    } else if m.h_final_nms.is_some() {
        Some("the final CMG momentum is fixed".into())
    } else if p.disturbance_torque_nm.norm() != 0.0 {
        Some("a disturbance torque acts".into())
    } else if p.aero.is_some() {
        Some("an aerodynamic torque acts".into())
    } else if m.omega0_rad_s.is_some() || m.omega_f_rad_s.is_some() {
        Some("the boundary rates are given (the paper assumes LVLH hold at both ends)".into())
    } else {
        None
    };
    if let Some(reason) = reason {
        return Coverage::General { reason };
    }
    let axis = match &m.axis_spec {
        AxisSpec::Named(a) => Some(*a),
        AxisSpec::Vector(_) => {
            let e = m.axis;
            [NamedAxis::Roll, NamedAxis::Pitch, NamedAxis::Yaw]
                .into_iter()
                .find(|a| (e[a.index()].abs() - 1.0).abs() < 1e-12)
        }
    };
    let deg = m.angle_rad.to_degrees();
    let angle = if (deg - 90.0).abs() < 1e-9 {
        Some(PaperAngle::Deg90)
    } else if (deg - 180.0).abs() < 1e-9 {
        Some(PaperAngle::Deg180)
    } else {
        None
    };
    match (axis, angle) {
        (Some(axis), Some(angle)) => Coverage::Paper {
            case: PaperCase::new(axis, angle).label(),
        },
        (None, _) => Coverage::General {
            reason: "the Euler axis is not a principal body axis".into(),
        },
        (_, None) => Coverage::General {
            reason: format!("the angle is {deg}° (the paper treats 90° and 180°)"),
        },
    }
}

/// Table 1 for a problem: the paper's formulas when it is one of the six
/// cases, the general inequalities otherwise.
pub fn compute(p: &Problem) -> Bounds {
    let coverage = classify(p);
    let n = p.orbit_rate_rad_s;
    let dt = p.maneuver.duration_s;
    let k_min = p.cmg.k_min;
    let k_gg = p.cmg.k_gravity_gradient;
    let process = process_term(p);

    match &coverage {
        Coverage::Paper { case } => {
            let j = p.inertia_kg_m2.diagonal();
            let (jx, jy, jz) = (j[0], j[1], j[2]);
            let case = PaperCase::ALL
                .into_iter()
                .find(|c| c.label() == *case)
                .unwrap_or(PaperCase::ALL[0]);
            let dj_case = match (case.axis, case.angle) {
                (NamedAxis::Yaw, PaperAngle::Deg90) => (jy - jx).abs(),
                (NamedAxis::Roll, PaperAngle::Deg90) => (jz - jy).abs(),
                (NamedAxis::Pitch, _) => 0.0,
                (_, PaperAngle::Deg180) => (jz - jy).abs().min((jy - jx).abs()),
            };
            let delta_j = paper_delta_j(&j);
            let b = n * n * dt * delta_j;
            let boundary = n * dj_case;
            let (nt, gg) = if case.axis == NamedAxis::Pitch {
                // Eq. (16) constrains nothing for pitch: J_ini = J_ter = Jy.
                (
                    BoundColumn::new(0.0, process),
                    BoundColumn::new(0.0, process),
                )
            } else {
                (
                    BoundColumn::new(boundary / k_min, process),
                    BoundColumn::new((boundary - b) / k_gg, process),
                )
            };
            Bounds {
                coverage,
                no_torque: nt,
                gravity_gradient: gg,
                k_min,
                k_gravity_gradient: k_gg,
                boundary_momentum_nms: boundary,
                gravity_gradient_accumulation_nms: b,
                gravity_gradient_accumulation_formula:
                    "B = n² Δt (√3|Jz−Jy| + 1.5|Jz−Jx|), eq. (27)".into(),
                delta_j_kg_m2: Some(delta_j),
            }
        }
        Coverage::General { .. } => {
            let boundary = end_state_momentum_change(p);
            let b = dt * gravity_gradient_torque_max_nm(p);
            Bounds {
                coverage,
                no_torque: BoundColumn::new(boundary / k_min, process),
                gravity_gradient: BoundColumn::new((boundary - b) / k_gg, process),
                k_min,
                k_gravity_gradient: k_gg,
                boundary_momentum_nms: boundary,
                gravity_gradient_accumulation_nms: b,
                gravity_gradient_accumulation_formula:
                    "B = Δt · 3n² (λmax − λmin)/2, the largest |τ_gg| over all attitudes".into(),
                delta_j_kg_m2: p
                    .principal
                    .then(|| paper_delta_j(&p.inertia_kg_m2.diagonal())),
            }
        }
    }
}

/// A lower bound on the peak CMG momentum `max_t |h(t)|` that every path of
/// the model obeys, whatever its control (docs/model.md §6, the momentum
/// floor). Why: the station's inertial angular momentum `H = Jω + h`
/// changes only by the environment torques' impulse, and the end states fix
/// `Jω` at both ends, so they fix `|h(Δt)|` up to that impulse.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MomentumFloor {
    /// `|H(0) − (J ω_f)|` in inertial components (N·m·s, array total): the
    /// final CMG momentum that conservation fixes without environment
    /// torque, from the actual end attitudes and rates.
    #[serde(rename = "conservation_Nms")]
    pub conservation_nms: f64,
    /// The largest impulse the environment torques can apply over `Δt`
    /// (N·m·s): `Δt (max|τ_gg| + max|w + τ_aero|)`, with
    /// `max|τ_gg| = 3n² (λmax − λmin)/2` over all attitudes.
    #[serde(rename = "impulse_Nms")]
    pub impulse_nms: f64,
    /// `max{|h(0)|, the fixed |h(Δt)|, conservation − impulse}` (N·m·s):
    /// no path has a smaller peak.
    #[serde(rename = "floor_Nms")]
    pub floor_nms: f64,
    /// Which of the three sets the floor.
    pub binding: FloorTerm,
}

/// The term of [`MomentumFloor`] that sets it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FloorTerm {
    /// Conservation between the end states, less the impulse.
    Conservation,
    /// The initial CMG momentum `|h(0)|`.
    InitialMomentum,
    /// The fixed final CMG momentum `|h(Δt)|`.
    FinalMomentum,
}

impl FloorTerm {
    /// What proves the floor, as a summary states it.
    pub fn reason(self) -> &'static str {
        match self {
            FloorTerm::Conservation => "conservation of angular momentum between the end states",
            FloorTerm::InitialMomentum => "the initial CMG momentum |h(0)|",
            FloorTerm::FinalMomentum => "the fixed final CMG momentum |h(Δt)|",
        }
    }
}

/// Inertial components of the body vector `v_body` at attitude `sigma` and
/// time `t_s` (s from the maneuver's start): to orbit components by
/// `C(σ)ᵀ`, then through the orbit frame's turn at `−n ŷ`.
fn to_inertial(p: &Problem, t_s: f64, sigma: &Vector3<f64>, v_body: Vector3<f64>) -> Vector3<f64> {
    let n = p.orbit_rate_rad_s;
    model::dcm_from_axis_angle(&Vector3::y(), n * t_s) * (model::dcm(sigma).transpose() * v_body)
}

/// The largest gravity-gradient torque over all attitudes,
/// `3n² (λmax − λmin)/2` (N·m; `λ` the eigenvalues of `J`).
fn gravity_gradient_torque_max_nm(p: &Problem) -> f64 {
    let n = p.orbit_rate_rad_s;
    let eig = p.inertia_kg_m2.symmetric_eigen().eigenvalues;
    1.5 * n * n * (eig.max() - eig.min())
}

/// The body rates at both ends (rad/s): the given rates, or the LVLH hold.
fn end_rates(p: &Problem) -> (Vector3<f64>, Vector3<f64>) {
    let n = p.orbit_rate_rad_s;
    let m = &p.maneuver;
    let omega0 = m
        .omega0_rad_s
        .unwrap_or_else(|| model::orbit_frame_rate(&m.sigma0, n));
    let omega_f = m
        .omega_f_rad_s
        .unwrap_or_else(|| model::orbit_frame_rate(&m.sigma_f, n));
    (omega0, omega_f)
}

/// The largest impulse the environment torques can apply over `Δt`
/// (N·m·s): `Δt (max|τ_gg| + max|w + τ_aero|)`; exactly 0 without them.
fn environment_impulse_nms(p: &Problem) -> f64 {
    let gravity_gradient_nm = if p.gravity_gradient {
        gravity_gradient_torque_max_nm(p)
    } else {
        0.0
    };
    // Per body axis, the constant torque plus the aerodynamic series'
    // amplitudes bound that axis' component at every instant.
    let other_nm = Vector3::from_fn(|i, _| {
        let w = p.disturbance_torque_nm[i];
        p.aero.map_or(w.abs(), |a| {
            (w + a.a0[i]).abs() + a.a1[i].abs() + a.a2[i].abs()
        })
    })
    .norm();
    p.maneuver.duration_s * (gravity_gradient_nm + other_nm)
}

/// The [`MomentumFloor`] of `p`.
pub fn momentum_floor(p: &Problem) -> MomentumFloor {
    let m = &p.maneuver;
    let j = &p.inertia_kg_m2;
    let (omega0, omega_f) = end_rates(p);
    let start = to_inertial(p, 0.0, &m.sigma0, j * omega0 + m.h_initial_nms);
    let end = to_inertial(p, m.duration_s, &m.sigma_f, j * omega_f);
    let conservation_nms = (start - end).norm();
    let impulse_nms = environment_impulse_nms(p);
    let terms = [
        (conservation_nms - impulse_nms, FloorTerm::Conservation),
        (m.h_initial_nms.norm(), FloorTerm::InitialMomentum),
        (
            m.h_final_nms.map_or(0.0, |h| h.norm()),
            FloorTerm::FinalMomentum,
        ),
    ];
    let (floor_nms, binding) = terms
        .into_iter()
        .fold(terms[0], |best, t| if t.0 > best.0 { t } else { best });
    MomentumFloor {
        conservation_nms,
        impulse_nms,
        floor_nms,
        binding,
    }
}

/// A fixed final CMG momentum `h(Δt)` set against conservation of angular
/// momentum (docs/model.md §6). Why: with both end states fixed, the
/// station's inertial angular momentum `H = Jω + h` is fixed at both ends,
/// and only the environment torques' impulse can change it, so a fixed
/// `h(Δt)` that conservation contradicts by more than that impulse has no
/// path, whatever the control and however long the search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EndMomentumCheck {
    /// The fixed final CMG momentum (N·m·s, body components).
    #[serde(rename = "fixed_Nms")]
    pub fixed_nms: [f64; 3],
    /// The final CMG momentum that conservation demands without environment
    /// torque (N·m·s, body components at the final attitude).
    #[serde(rename = "conserved_Nms")]
    pub conserved_nms: [f64; 3],
    /// `|fixed − conserved|` (N·m·s): how far the fixed momentum is from
    /// conservation (a rotation keeps the norm, so it is also the gap of
    /// `H` in inertial components).
    #[serde(rename = "gap_Nms")]
    pub gap_nms: f64,
    /// The largest impulse the environment torques can apply over `Δt`
    /// (N·m·s), as in [`MomentumFloor`].
    #[serde(rename = "impulse_Nms")]
    pub impulse_nms: f64,
    /// The scale of the relative test (N·m·s): the larger of
    /// `|J ω(0)| + |h(0)|` and `|J ω_f| + |h(Δt)|`, the sizes of the parts
    /// the end momenta are made of (which can cancel in `H`).
    #[serde(rename = "station_momentum_Nms")]
    pub station_momentum_nms: f64,
}

/// Relative margin (of [`EndMomentumCheck::station_momentum_nms`]) by
/// which a gap must exceed the impulse to prove that no path exists: end
/// states given to a few digits less than double precision are not
/// refused for rounding.
pub const CONSERVATION_MARGIN: f64 = 1e-6;

impl EndMomentumCheck {
    /// Whether conservation proves that no path reaches the fixed `h(Δt)`.
    pub fn contradicts(&self) -> bool {
        self.gap_nms > self.impulse_nms + CONSERVATION_MARGIN * self.station_momentum_nms
    }

    /// The check as JSON: its fields and `contradicts`.
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).unwrap_or_default();
        v["contradicts"] = serde_json::Value::Bool(self.contradicts());
        v
    }

    /// Whether conservation alone already fixes `h(Δt)` at the fixed value
    /// (to the margin): no environment torque acts and it agrees, so the
    /// transcription leaves the final momentum free (`ocp`).
    pub fn implied_by_conservation(&self) -> bool {
        self.impulse_nms == 0.0 && !self.contradicts()
    }
}

/// The [`EndMomentumCheck`] of `p` when it fixes the final CMG momentum.
pub fn end_momentum_check(p: &Problem) -> Option<EndMomentumCheck> {
    let m = &p.maneuver;
    let h_final = m.h_final_nms?;
    let n = p.orbit_rate_rad_s;
    let j = &p.inertia_kg_m2;
    let (omega0, omega_f) = end_rates(p);
    let start = to_inertial(p, 0.0, &m.sigma0, j * omega0 + m.h_initial_nms);
    // The start's momentum in body components at the final attitude and
    // time: the inverse of `to_inertial`.
    let start_at_end = model::dcm(&m.sigma_f)
        * (model::dcm_from_axis_angle(&Vector3::y(), n * m.duration_s).transpose() * start);
    let conserved = start_at_end - j * omega_f;
    let scale =
        ((j * omega0).norm() + m.h_initial_nms.norm()).max((j * omega_f).norm() + h_final.norm());
    Some(EndMomentumCheck {
        fixed_nms: h_final.into(),
        conserved_nms: conserved.into(),
        gap_nms: (h_final - conserved).norm(),
        impulse_nms: environment_impulse_nms(p),
        station_momentum_nms: scale,
    })
}

/// Eq. (33)–(35) about the maneuver's own axis: `Θ eᵀJe / (Δt k_min)`
/// (N·m·s per gyro).
pub fn process_term(p: &Problem) -> f64 {
    let e = p.maneuver.axis;
    let j_axis = e.dot(&(p.inertia_kg_m2 * e));
    p.maneuver.angle_rad * j_axis / (p.maneuver.duration_s * p.cmg.k_min)
}

/// The CMG momentum change that conservation demands between the two LVLH
/// holds, in inertial space (N·m·s): `|H_ss(0) + h(0) − H_ss(Δt)|`, and at
/// least `|h(0)|` and the fixed `|h(Δt)|` (eq. 16, generalised).
pub fn end_state_momentum_change(p: &Problem) -> f64 {
    let n = p.orbit_rate_rad_s;
    let m = &p.maneuver;
    let j = &p.inertia_kg_m2;
    // Station momentum at LVLH hold, in inertial components.
    let hold = |t: f64, sigma: &Vector3<f64>, h: Vector3<f64>| {
        to_inertial(p, t, sigma, j * model::orbit_frame_rate(sigma, n) + h)
    };
    let start = hold(0.0, &m.sigma0, m.h_initial_nms);
    let end = hold(m.duration_s, &m.sigma_f, Vector3::zeros());
    let mut change = (start - end).norm();
    change = change.max(m.h_initial_nms.norm());
    if let Some(hf) = m.h_final_nms {
        change = change.max(hf.norm());
    }
    change
}
