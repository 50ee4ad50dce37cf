//! The ZPM optimal control problem built from a problem file, in the
//! solver's nondimensional units ([`units`]): the functions, the boundary
//! conditions, the cones (`|σ| ≤ σ_max`, `|h| ≤ p`, hardware limits), the
//! initial guesses and the SQP settings.

pub mod functions;
pub mod guess;
pub mod settings;
pub mod units;

use zpm_solver::{Affine, AutoDiff, Bounds, Mesh, Ocp, SecondOrderCone};

pub use functions::ZpmFunctions;
pub use guess::{
    GuessKind, Sense, Start, default_guess, default_start_count, guess, starts, target_mrp,
};
pub use settings::{AUTO_PRESOLVE_SEGMENTS, NEWTON_KKT, settings};
pub use units::Units;

use crate::model;
use crate::problem::{ObjectiveKind, Problem};

/// Node variable size: 9 states, 3 controls, 1 parameter (the peak `p̄`).
pub const NZ: usize = 13;
/// Endpoint variable size: `2·9 + 1`.
pub const NE: usize = 19;

/// The ZPM problem with its exact derivatives.
pub type ZpmProblem = Ocp<AutoDiff<ZpmFunctions, NZ, NE>>;

/// The transcription-ready problem and what is needed to read its solution.
#[derive(Clone)]
pub struct ZpmOcp {
    /// The optimal control problem (nondimensional).
    pub ocp: ZpmProblem,
    /// Units.
    pub units: Units,
    /// Mesh.
    pub mesh: Mesh,
    /// Momentum bound `|h| ≤ h_max` enforced (N·m·s), from the constraints
    /// and from `k_min h0` (the smaller), if any.
    pub momentum_limit_nms: Option<f64>,
    /// The fixed final CMG momentum (N·m·s, body), which the propagation
    /// checks also where the transcription leaves it free (conservation
    /// implies it; `boundary_conditions`).
    pub final_momentum_nms: Option<nalgebra::Vector3<f64>>,
}

/// The hardware momentum limit of a problem: the smaller of
/// `constraints.momentum_max_Nms` and `k_min · cmg.h0_Nms` (N·m·s).
pub fn momentum_limit_nms(p: &Problem) -> Option<f64> {
    let hw = p.cmg.h0_nms.map(|h0| p.cmg.k_min * h0);
    match (p.constraints.momentum_max_nms, hw) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// The optimised peak `p` is bounded below by `1 − PEAK_FLOOR_MARGIN` times
/// the momentum floor (docs/model.md §6). Why: no path of the continuous
/// problem has a lower peak, but a coarse mesh's collocation error can
/// break the conservation the floor rests on, and its optimum then sits
/// far below it (family seed 2, case 80: 2488.5 N·m·s at the nodes of the
/// first mesh against a floor of 4157.7), a path of the discretisation
/// alone that the refinement starts from. Why not 0: the bound must stay
/// inactive on a mesh-converged path, whose peak can sit at the floor;
/// 0.1 % is the margin within which a peak counts as at the floor, and
/// as held ([`crate::pipeline::refine::PEAK_TOLERANCE`]).
pub const PEAK_FLOOR_MARGIN: f64 = 1e-3;

/// The least nondimensional objective of any path of `p` whose optimised
/// peak holds its lower bound ([`PEAK_FLOOR_MARGIN`]): that bound for the
/// peak-momentum objective (`p̄ + ε∫|ū|²`, whose second term is not
/// negative), 0 for the others. Why: a start whose objective is near it
/// is as good in its peak as any start can be
/// ([`crate::pipeline::starts::settles`], [`crate::pipeline::screen`]).
pub fn objective_floor(p: &Problem) -> f64 {
    if p.objective != ObjectiveKind::PeakMomentum {
        return 0.0;
    }
    let floor_nms = crate::analysis::bounds::momentum_floor(p).floor_nms;
    ((1.0 - PEAK_FLOOR_MARGIN) * floor_nms / Units::of(p).momentum_nms()).max(0.0)
}

/// Build the ZPM optimal control problem of a validated problem, on the
/// problem's mesh or on `mesh` when given, toward the problem's final
/// attitude.
pub fn build(p: &Problem, mesh: Option<Mesh>) -> ZpmOcp {
    build_toward(p, mesh, Sense::Direct)
}

/// [`build`] with the final MRP of `sense` (the same attitude either way).
pub fn build_toward(p: &Problem, mesh: Option<Mesh>, sense: Sense) -> ZpmOcp {
    let units = Units::of(p);
    let nd = p.station_model().nondimensional(units.j_ref_kg_m2);
    let least_drive = p.objective == ObjectiveKind::LeastDriveScale;
    let funcs = ZpmFunctions {
        model: nd,
        objective: p.objective,
        epsilon: match p.objective {
            ObjectiveKind::LeastDriveScale => least_drive_weight(p, &units),
            ObjectiveKind::MomentumEnergy => p.torque_weight_s2 * units.n_rad_s * units.n_rad_s,
            _ => p.torque_weight_per_nm * units.torque_nm(),
        },
        peak_weight: p.peak_weight_per_s / units.n_rad_s,
        energy_weight: p.energy_weight,
        momentum_rate_max: p
            .constraints
            .momentum_rate_max_nm
            .map(|m| m / units.torque_nm()),
        quaternion_vector_max: p.constraints.quaternion_vector_max,
    };
    let t_end = p.maneuver.duration_s / units.time_s();
    let mut ocp = Ocp::new(AutoDiff::<_, NZ, NE>::new(funcs), 0.0, t_end);
    boundary_conditions(&mut ocp, p, &units, sense);
    if let Some(w) = p.rate_limit_rad_s {
        for i in 0..3 {
            let wb = w[i] / units.n_rad_s;
            ocp.state_bounds.lower[3 + i] = -wb;
            ocp.state_bounds.upper[3 + i] = wb;
        }
    }
    if let Some(h) = p.momentum_limit_nms {
        for i in 0..3 {
            let hb = h[i] / units.momentum_nms();
            ocp.state_bounds.lower[6 + i] = -hb;
            ocp.state_bounds.upper[6 + i] = hb;
        }
    }
    let limit = momentum_limit_nms(p);
    ocp.cones = cones(p, &units, limit);
    ocp.param_bounds = if p.objective.has_peak() {
        // p̄ bounds |h̄| at every state point, and is itself bounded below
        // by the momentum floor less its margin (0 when the floor is 0).
        let floor_nms = crate::analysis::bounds::momentum_floor(p).floor_nms;
        let lower = (1.0 - PEAK_FLOOR_MARGIN) * floor_nms / units.momentum_nms();
        Bounds {
            lower: vec![lower.max(0.0)],
            upper: vec![f64::INFINITY],
        }
    } else if least_drive {
        // s scales the drive limits; 0 would be a turn without torque.
        Bounds {
            lower: vec![0.0],
            upper: vec![f64::INFINITY],
        }
    } else {
        Bounds {
            lower: vec![0.0],
            upper: vec![0.0],
        }
    };
    ZpmOcp {
        ocp,
        units,
        mesh: mesh.unwrap_or_else(|| Mesh::equal_segments(p.nodes_per_segment.clone())),
        momentum_limit_nms: limit,
        final_momentum_nms: p.maneuver.h_final_nms,
    }
}

/// The least-drive objective's torque weight in units of the drive:
/// `ε ū_lim² T̄ = LEAST_DRIVE_WEIGHT` (`ū_lim` the torque limit, else the
/// momentum-rate limit), so that where the torque is saturated at `s ū_lim`
/// throughout the term `ε ∫|ū|²` is `1e-5 s²`, a share `1e-5 s` of `s`.
/// Why: the term makes the minimiser unique (without it the control is
/// free wherever the scale is not active), and near `s = 1` its share is a
/// hundredth of the margin by which `s` must exceed 1 to count
/// ([`crate::pipeline::drive::ABOVE_LIMIT`]).
pub const LEAST_DRIVE_WEIGHT: f64 = 1e-5;

/// The torque weight `ε` of the least-drive objective of `p`
/// ([`LEAST_DRIVE_WEIGHT`]); nondimensional.
fn least_drive_weight(p: &Problem, units: &Units) -> f64 {
    let c = &p.constraints;
    let limit_nm = c.torque_max_nm.or(c.momentum_rate_max_nm).unwrap_or(0.0);
    let u_lim = limit_nm / units.torque_nm();
    let t_end = p.maneuver.duration_s / units.time_s();
    if u_lim > 0.0 {
        LEAST_DRIVE_WEIGHT / (u_lim * u_lim * t_end)
    } else {
        LEAST_DRIVE_WEIGHT
    }
}

/// The initial state `(σ, ω̄, h̄)` of `p` (nondimensional): the given
/// rates or the LVLH hold, the initial momentum.
pub fn initial_state(p: &Problem, units: &Units) -> nalgebra::SVector<f64, 9> {
    let m = &p.maneuver;
    let w0 = m.omega0_rad_s.map_or_else(
        || model::orbit_frame_rate(&m.sigma0, 1.0),
        |w| w / units.n_rad_s,
    );
    let h0 = m.h_initial_nms / units.momentum_nms();
    nalgebra::SVector::<f64, 9>::from_iterator(
        m.sigma0.iter().chain(w0.iter()).chain(h0.iter()).copied(),
    )
}

/// Both ends fixed: attitude, the LVLH-hold rate there, the initial
/// momentum, and the final momentum when the problem fixes it.
fn boundary_conditions(ocp: &mut ZpmProblem, p: &Problem, units: &Units, sense: Sense) {
    let m = &p.maneuver;
    let hbar = units.momentum_nms();
    let sigma_f = target_mrp(p, sense);
    // The given rates, or the LVLH hold (nondimensional: ω̄ = ω/n).
    let wf = m.omega_f_rad_s.map_or_else(
        || model::orbit_frame_rate(&sigma_f, 1.0),
        |w| w / units.n_rad_s,
    );
    // Without environment torque conservation fixes h(Δt) from the other
    // end states (docs/model.md §6), so a fixed h(Δt) it agrees with is
    // redundant: imposed, the end constraints are rank-deficient (their
    // multipliers not unique) and the SQP's stationarity stalls. The
    // propagation still checks it.
    let implied =
        crate::analysis::bounds::end_momentum_check(p).is_some_and(|c| c.implied_by_conservation());
    let h_final = m.h_final_nms.filter(|_| !implied);
    ocp.initial_state = initial_state(p, units).iter().map(|&x| Some(x)).collect();
    ocp.final_state = (0..3)
        .map(|i| Some(sigma_f[i]))
        .chain((0..3).map(|i| Some(wf[i])))
        .chain((0..3).map(|i| h_final.map(|h| h[i] / hbar)))
        .collect();
}

/// The cones: `|σ| ≤ σ_max`, `|h̄| ≤ p̄` for the peak objective, the
/// hardware momentum limit and the torque limit when set (scaled by the
/// parameter `s` with the least-drive objective).
fn cones(p: &Problem, units: &Units, limit: Option<f64>) -> Vec<SecondOrderCone> {
    let c = &p.constraints;
    let hbar = units.momentum_nms();
    let h_idx = || vec![Affine::var(6), Affine::var(7), Affine::var(8)];
    let mut cones = vec![SecondOrderCone {
        t: Affine::constant(c.mrp_norm_max),
        v: vec![Affine::var(0), Affine::var(1), Affine::var(2)],
    }];
    if p.objective.has_peak() {
        cones.push(SecondOrderCone {
            t: Affine::var(12),
            v: h_idx(),
        });
    }
    if let Some(hmax) = limit {
        cones.push(SecondOrderCone {
            t: Affine::constant(hmax / hbar),
            v: h_idx(),
        });
    }
    if let Some(umax) = c.torque_max_nm {
        let u_lim = umax / units.torque_nm();
        cones.push(SecondOrderCone {
            // With the least-drive objective the limit is `s ū_max`.
            t: if p.objective == ObjectiveKind::LeastDriveScale {
                Affine::new(vec![(12, u_lim)], 0.0)
            } else {
                Affine::constant(u_lim)
            },
            v: vec![Affine::var(9), Affine::var(10), Affine::var(11)],
        });
    }
    cones
}
