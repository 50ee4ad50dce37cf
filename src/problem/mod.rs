//! Problem files: reading, validation, and the resolved [`Problem`].
//!
//! Reading goes through `serde_path_to_error`, so every parse error names the
//! key path; validation then checks every range of docs/problem-file.md and names the
//! key it rejects. Both produce one-line [`InputError`]s.

mod maneuver;
mod ranges;
mod sections;
pub mod spec;
mod validate;

use std::path::Path;

use nalgebra::{Matrix3, Vector3};

pub use ranges::*;
pub use spec::{
    AeroSpec, AttitudeSpec, AxisSpec, CmgSpec, ConstraintsSpec, EnvironmentSpec, HessianSpec,
    InertiaSpec, ManeuverSpec, NamedAxis, ObjectiveKind, ObjectiveSpec, OrbitSpec, ProblemSpec,
    RateLimitSpec, SolverSpec, StationSpec, TranscriptionSpec,
};

use crate::error::InputError;
use crate::model::cmg::{ArrayGeometry, ArrayKind};
use crate::model::{self, AeroTorque, StationModel};
use ranges::Scales;
use validate::Validator;

/// Smallest and largest total node counts accepted.
pub const NODES_RANGE: (usize, usize) = (3, 500);
/// Default total node count.
pub const DEFAULT_NODES: usize = 40;
/// Default nodes per segment, used to choose the default segment count.
pub const DEFAULT_NODES_PER_SEGMENT: usize = 5;
/// Most orbit angle `n Δt` (rad) one segment of the default first mesh
/// spans: the paper's 6000 s at 0.0011 rad/s on its 8 segments (0.83 rad);
/// longer maneuvers get more segments, since a degree-5 polynomial cannot
/// follow an orbit's worth of attitude motion.
pub const MAX_SEGMENT_ORBIT_RAD: f64 = 0.85;
/// Default `transcription.error_tolerance`: GPOPS-II's default, tight
/// enough that the optimum's peak moves by well under 0.1 % beyond it.
pub const DEFAULT_ERROR_TOLERANCE: f64 = 1e-6;
/// Range of `transcription.error_tolerance`.
pub const ERROR_TOLERANCE_RANGE: (f64, f64) = (1e-10, 1e-2);
/// Default `transcription.max_nodes`, at least. Why this many: momentum-
/// energy turns held by a momentum-rate limit at their ends needed 500–900
/// nodes to meet 1e-6, and a warm-started mesh of 1000 nodes still solves
/// in seconds.
pub const DEFAULT_MAX_NODES: usize = 1000;
/// Default `transcription.max_nodes` over the first mesh's nodes, when
/// more than [`DEFAULT_MAX_NODES`] (capped at [`MAX_NODES_LIMIT`]).
pub const MAX_NODES_PER_FIRST_MESH: usize = 10;
/// Largest `transcription.max_nodes`: beyond it a solve takes minutes.
pub const MAX_NODES_LIMIT: usize = 2000;
/// Default `solver.starts` without the gravity gradient (with it the via
/// starts join: [`crate::ocp::default_start_count`]).
pub const DEFAULT_STARTS: usize = 6;
/// Largest `solver.starts`: the number of distinct starts.
pub const MAX_STARTS: usize = 17;
/// Largest deviation of a quaternion's norm from 1 that is normalised
/// rather than refused.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;
/// Default `objective.peak_weight_per_s` of `peak-squared-energy` (1/s):
/// PSOPT's ZPM example's.
pub const DEFAULT_PEAK_WEIGHT_PER_S: f64 = 0.1;
/// Regularisation ε of the default torque weight, in nondimensional units.
pub const DEFAULT_TORQUE_EPSILON: f64 = 1e-3;
/// Regularisation ε of `momentum-energy`'s default torque term, in
/// nondimensional units. Why this small: without it the control enters
/// neither the cost nor the dynamics' curvature, so on the arcs where no
/// limit holds it is singular and rings from node to node; at 1e-5 the
/// torque term is a few 1e-4 of the objective and leaves `∫|h|² dt`
/// within 1e-4 of the unregularised optimum (docs/model.md §5).
pub const DEFAULT_MOMENTUM_TORQUE_EPSILON: f64 = 1e-5;

/// Where `k_min`/`k_max` came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KSource {
    /// Given in the problem file.
    File,
    /// Computed from the array geometry.
    Geometry,
}

/// The resolved CMG array.
#[derive(Debug, Clone, PartialEq)]
pub struct Cmg {
    /// Array type.
    pub kind: ArrayKind,
    /// Geometry (gyro count, skew angle).
    pub geometry: ArrayGeometry,
    /// Envelope coefficient used for bounds and `|h| ≤ k_min h0`.
    pub k_min: f64,
    /// Largest envelope coefficient.
    pub k_max: f64,
    /// Where `k_min` came from.
    pub k_min_source: KSource,
    /// Where `k_max` came from.
    pub k_max_source: KSource,
    /// `k_CMG` of the gravity-gradient bounds.
    pub k_gravity_gradient: f64,
    /// One gyro's momentum (N·m·s), when the problem asks an existence question.
    pub h0_nms: Option<f64>,
}

/// The maneuver, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Maneuver {
    /// The axis as written (kept for labels and for the paper's case table).
    pub axis_spec: AxisSpec,
    /// Unit Euler axis (body components).
    pub axis: Vector3<f64>,
    /// Euler angle Φ (rad).
    pub angle_rad: f64,
    /// Duration Δt (s).
    pub duration_s: f64,
    /// Initial MRP σ₀.
    pub sigma0: Vector3<f64>,
    /// Final MRP σ_f (principal set): the given final attitude, or the
    /// rotation by Φ about the body axis from σ₀ (`e tan(Φ/4)` for σ₀ = 0).
    pub sigma_f: Vector3<f64>,
    /// Initial body rate (rad/s) when given, else the LVLH hold.
    pub omega0_rad_s: Option<Vector3<f64>>,
    /// Final body rate (rad/s) when given, else the LVLH hold.
    pub omega_f_rad_s: Option<Vector3<f64>>,
    /// Initial CMG momentum (N·m·s, body).
    pub h_initial_nms: Vector3<f64>,
    /// Final CMG momentum (N·m·s, body), if fixed.
    pub h_final_nms: Option<Vector3<f64>>,
}

/// A validated problem with every default resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// Name (the file's `name`, else its stem).
    pub name: String,
    /// The file as parsed (defaults filled in), for echoing into outputs.
    pub spec: ProblemSpec,
    /// Orbit rate `n` (rad/s).
    pub orbit_rate_rad_s: f64,
    /// Inertia tensor (kg·m², body components).
    pub inertia_kg_m2: Matrix3<f64>,
    /// Whether the file gave principal values (the body frame is principal).
    pub principal: bool,
    /// The maneuver.
    pub maneuver: Maneuver,
    /// Gravity gradient on.
    pub gravity_gradient: bool,
    /// Constant disturbance torque (N·m, body).
    pub disturbance_torque_nm: Vector3<f64>,
    /// Aerodynamic torque (SI), if any.
    pub aero: Option<AeroTorque>,
    /// The CMG array.
    pub cmg: Cmg,
    /// Objective kind.
    pub objective: ObjectiveKind,
    /// `w_u` of `peak-momentum` (1/(N·m)).
    pub torque_weight_per_nm: f64,
    /// `w_τ` of `momentum-energy` (s²); 0 for the other kinds.
    pub torque_weight_s2: f64,
    /// `w_p` of `peak-squared-energy` (1/s).
    pub peak_weight_per_s: f64,
    /// `w_e` of `peak-squared-energy`.
    pub energy_weight: f64,
    /// Path constraints as given.
    pub constraints: ConstraintsSpec,
    /// `|ω_i| ≤ ω_max,i` (rad/s), resolved per axis.
    pub rate_limit_rad_s: Option<Vector3<f64>>,
    /// `|h_i| ≤ h_max,i` (N·m·s), resolved per axis.
    pub momentum_limit_nms: Option<Vector3<f64>>,
    /// LG nodes in each mesh segment (equal-length segments).
    pub nodes_per_segment: Vec<usize>,
    /// Refine the mesh (`transcription.refine`).
    pub refine: bool,
    /// Largest collocation error a segment may keep
    /// (`transcription.error_tolerance`).
    pub error_tolerance: f64,
    /// Most LG nodes the refinement may use (`transcription.max_nodes`).
    pub max_nodes: usize,
    /// Starts of the multi-start solve (`solver.starts`).
    pub starts: usize,
    /// Wall-time budget of the solve (s).
    pub time_limit_s: f64,
    /// Values that are legal but unusual, one line each (printed on stderr).
    pub warnings: Vec<String>,
    /// SQP tolerance and iteration limit.
    pub solver: SolverSpec,
}

impl Problem {
    /// Read and validate a problem file.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        Self::from_json_str(path, &read_file(path)?)
    }

    /// Parse and validate problem JSON `text`; `path` names it in errors.
    pub fn from_json_str(path: &Path, text: &str) -> Result<Self, InputError> {
        let spec: ProblemSpec = parse_document(path, text, "problem")?;
        Self::from_spec(path, spec)
    }

    /// Validate a parsed spec; `path` names it in errors.
    pub fn from_spec(path: &Path, spec: ProblemSpec) -> Result<Self, InputError> {
        let v = Validator { path };
        let mut warnings = Vec::new();
        let name = match &spec.name {
            Some(n) if n.trim().is_empty() => {
                return Err(v.err("name", "expected a non-empty name"));
            }
            Some(n) => n.clone(),
            None => path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "problem".into()),
        };
        let orbit_rate_rad_s = match (spec.orbit.rate_rad_s, spec.orbit.altitude_km) {
            (Some(n), None) => v.orbit_rate("orbit.rate_rad_s", n, &mut warnings)?,
            (None, Some(h)) => {
                model::circular_orbit_rate_rad_s(v.altitude("orbit.altitude_km", h)?)
            }
            _ => {
                return Err(v.err(
                    "orbit",
                    "expected exactly one of rate_rad_s (rad/s) or altitude_km (km)",
                ));
            }
        };
        let (inertia_kg_m2, principal) = v.inertia(&spec.station.inertia_kg_m2)?;
        v.inertia_magnitudes(&inertia_kg_m2)?;
        let scales = Scales::of(&inertia_kg_m2, orbit_rate_rad_s);
        let maneuver = v.maneuver(&spec.maneuver, spec.constraints.mrp_norm_max)?;
        v.duration(maneuver.duration_s, orbit_rate_rad_s, &mut warnings)?;
        v.maneuver_magnitudes(&maneuver, &scales)?;
        let (disturbance_torque_nm, aero) = v.environment(&spec.environment, &scales)?;
        let cmg = v.cmg(&spec.cmg)?;
        if let Some(h0) = cmg.h0_nms {
            let limit = MOMENTUM_SCALE * scales.momentum_nms;
            v.bounded(
                "cmg.h0_Nms",
                &Vector3::new(h0, 0.0, 0.0),
                limit,
                "N·m·s",
                "1e3 J n",
            )?;
        }
        let weights = v.objective(
            &spec.objective,
            &inertia_kg_m2,
            orbit_rate_rad_s,
            &mut warnings,
        )?;
        let limits = v.constraints(&spec.constraints, &scales)?;
        v.end_states_within(&maneuver, &spec.constraints, &limits, orbit_rate_rad_s)?;
        // A bound on |u| or on |dh/dt| keeps h (and so ω) continuous.
        if spec.objective.kind == ObjectiveKind::MomentumEnergy
            && spec.constraints.torque_max_nm.is_none()
            && spec.constraints.momentum_rate_max_nm.is_none()
        {
            warnings.push(
                "objective.kind momentum-energy without constraints.torque_max_Nm or \
                 constraints.momentum_rate_max_Nm: only the torque term \
                 (objective.torque_weight_s2) bounds the torque, so the optimum trades momentum \
                 into the station's rates almost impulsively at the ends, in spikes that grow \
                 as the term shrinks; set one of them"
                    .to_string(),
            );
        }
        let nodes_per_segment =
            v.mesh(&spec.transcription, orbit_rate_rad_s * maneuver.duration_s)?;
        let (error_tolerance, max_nodes) =
            v.refinement(&spec.transcription, nodes_per_segment.iter().sum())?;
        let (starts, time_limit_s) = v.solver(&spec.solver)?;
        let mut problem = Problem {
            name,
            orbit_rate_rad_s,
            inertia_kg_m2,
            principal,
            maneuver,
            gravity_gradient: spec.environment.gravity_gradient,
            disturbance_torque_nm,
            aero,
            cmg,
            objective: spec.objective.kind,
            torque_weight_per_nm: weights.torque,
            torque_weight_s2: weights.momentum_torque,
            peak_weight_per_s: weights.peak,
            energy_weight: weights.energy,
            constraints: spec.constraints.clone(),
            rate_limit_rad_s: limits.rate_rad_s,
            momentum_limit_nms: limits.momentum_nms,
            nodes_per_segment,
            refine: spec.transcription.refine.unwrap_or(true),
            error_tolerance,
            max_nodes,
            starts: starts.unwrap_or(DEFAULT_STARTS),
            time_limit_s,
            solver: spec.solver.clone(),
            warnings,
            spec,
        };
        if starts.is_none() {
            problem.starts = crate::ocp::default_start_count(&problem);
        }
        Ok(problem)
    }

    /// The station model (SI units) of this problem.
    pub fn station_model(&self) -> StationModel {
        // Invariant: validation proved J positive definite, hence invertible.
        StationModel::new(
            self.inertia_kg_m2,
            self.orbit_rate_rad_s,
            self.gravity_gradient,
            self.disturbance_torque_nm,
        )
        .expect("validated inertia is positive definite")
        .with_aero(self.aero)
    }

    /// Total number of LG collocation nodes.
    pub fn total_nodes(&self) -> usize {
        self.nodes_per_segment.iter().sum()
    }
}

/// The text of the file at `path`, or the error naming it.
pub(crate) fn read_file(path: &Path) -> Result<String, InputError> {
    std::fs::read_to_string(path)
        .map_err(|e| InputError::new(path, "(file)", format!("cannot read: {e}")))
}

/// One JSON document `text` (a `what` object) read into `T`: the key path
/// of the first error, and nothing allowed after the object.
pub(crate) fn parse_document<T: serde::de::DeserializeOwned>(
    path: &Path,
    text: &str,
    what: &str,
) -> Result<T, InputError> {
    let mut de = serde_json::Deserializer::from_str(text);
    let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| parse_error(path, e))?;
    de.end().map_err(|e| {
        InputError::new(
            path,
            "(document)",
            format!(
                "invalid JSON: trailing characters after the {what} object (line {}, column {})",
                e.line(),
                e.column()
            ),
        )
    })?;
    Ok(value)
}

pub(crate) fn parse_error(
    path: &Path,
    e: serde_path_to_error::Error<serde_json::Error>,
) -> InputError {
    let mut key = e.path().to_string();
    // An unknown place (a syntax error inside a map) shows as `?`.
    while let Some(k) = key.strip_suffix(".?") {
        key = k.to_string();
    }
    if key == "?" {
        key = ".".into();
    }
    let inner = e.inner();
    let full = inner.to_string();
    // serde_json appends " at line L column C"; keep the message, restate the place.
    let msg = match full.rfind(" at line ") {
        Some(i) => full[..i].to_string(),
        None => full.clone(),
    };
    if let Some(field) = msg
        .strip_prefix("missing field `")
        .and_then(|r| r.strip_suffix('`'))
    {
        key = if key == "." {
            field.to_string()
        } else {
            format!("{key}.{field}")
        };
        return InputError::new(path, key, "required key is missing");
    }
    let place = if inner.line() > 0 {
        format!(" (line {}, column {})", inner.line(), inner.column())
    } else {
        String::new()
    };
    let what = match inner.classify() {
        serde_json::error::Category::Syntax | serde_json::error::Category::Eof => {
            format!("invalid JSON: {msg}{place}")
        }
        _ => format!("{msg}{place}"),
    };
    let key = if key == "." { "(document)".into() } else { key };
    InputError::new(path, key, what)
}

/// `n` nodes split over `k` segments as evenly as possible, the larger
/// segments first.
pub fn split_nodes(n: usize, k: usize) -> Vec<usize> {
    (0..k).map(|i| n / k + usize::from(i < n % k)).collect()
}
