//! The problem file as written (docs/problem-file.md): serde types, unknown keys
//! rejected, omitted sections filled with the documented defaults.
//!
//! These types hold exactly what the file says; [`super::Problem`] is the
//! validated, resolved form the rest of the program uses.

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::model::cmg::ArrayKind;

/// A whole problem file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProblemSpec {
    /// Short name; default: the file's stem.
    #[serde(default)]
    pub name: Option<String>,
    /// Free text; default empty.
    #[serde(default)]
    pub description: String,
    /// The circular orbit (required).
    pub orbit: OrbitSpec,
    /// The station's mass properties (required).
    pub station: StationSpec,
    /// The maneuver (required).
    pub maneuver: ManeuverSpec,
    /// Environment torques; default: none.
    #[serde(default)]
    pub environment: EnvironmentSpec,
    /// The CMG array; default: a five-gyro pyramid with geometric `k`.
    #[serde(default)]
    pub cmg: CmgSpec,
    /// The objective; default: peak momentum.
    #[serde(default)]
    pub objective: ObjectiveSpec,
    /// Path constraints; default: only `|σ| ≤ 1`.
    #[serde(default)]
    pub constraints: ConstraintsSpec,
    /// The LG mesh; default 40 nodes.
    #[serde(default)]
    pub transcription: TranscriptionSpec,
    /// SQP settings.
    #[serde(default)]
    pub solver: SolverSpec,
}

/// `orbit`: exactly one of `rate_rad_s` or `altitude_km`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrbitSpec {
    /// Orbit rate `n` (rad/s), > 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_rad_s: Option<f64>,
    /// Circular-orbit altitude (km), > 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub altitude_km: Option<f64>,
}

/// `station`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StationSpec {
    /// Principal moments `[Jx, Jy, Jz]` or a full 3×3 tensor of rows (kg·m²).
    pub inertia_kg_m2: InertiaSpec,
}

/// Inertia as written: three principal values, or a 3×3 array of rows (kg·m²).
#[derive(Debug, Clone, PartialEq)]
pub enum InertiaSpec {
    /// `[Jx, Jy, Jz]`: the body frame is the principal frame.
    Principal([f64; 3]),
    /// Rows of the full symmetric tensor.
    Full([[f64; 3]; 3]),
}

/// The maneuver's Euler axis as written.
#[derive(Debug, Clone, PartialEq)]
pub enum AxisSpec {
    /// `yaw` (body z), `roll` (body x) or `pitch` (body y).
    Named(NamedAxis),
    /// Any non-zero vector in body components (normalised on use).
    Vector([f64; 3]),
}

/// The body axes a maneuver may be named by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NamedAxis {
    /// Body x.
    Roll,
    /// Body y.
    Pitch,
    /// Body z.
    Yaw,
}

impl NamedAxis {
    /// The word used in files.
    pub fn as_str(self) -> &'static str {
        match self {
            NamedAxis::Roll => "roll",
            NamedAxis::Pitch => "pitch",
            NamedAxis::Yaw => "yaw",
        }
    }

    /// Body-axis index (x = 0, y = 1, z = 2).
    pub fn index(self) -> usize {
        match self {
            NamedAxis::Roll => 0,
            NamedAxis::Pitch => 1,
            NamedAxis::Yaw => 2,
        }
    }
}

/// `maneuver`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManeuverSpec {
    /// Euler axis of a turn from the initial attitude: `yaw` | `roll` |
    /// `pitch` | `[x, y, z]`; with `angle_deg`, instead of `final_attitude`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<AxisSpec>,
    /// Euler angle Φ (deg) of that turn, in (0, 360].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_deg: Option<f64>,
    /// Duration Δt (s), > 0.
    pub duration_s: f64,
    /// Initial MRP σ₀ (orbit to body), `|σ₀| ≤ 1`; default 0 (LVLH-aligned).
    /// The same as `initial_attitude: {"mrp": …}`; give at most one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_mrp: Option<[f64; 3]>,
    /// Initial attitude (LVLH to body); default LVLH-aligned.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_attitude: Option<AttitudeSpec>,
    /// Final attitude (LVLH to body), instead of `axis` and `angle_deg`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_attitude: Option<AttitudeSpec>,
    /// Initial body rate (rad/s, inertial rate in body axes); default the
    /// LVLH hold at the initial attitude.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_rate_rad_s: Option<[f64; 3]>,
    /// Final body rate (rad/s); default the LVLH hold at the final attitude.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_rate_rad_s: Option<[f64; 3]>,
    /// Initial CMG momentum (N·m·s, body); default 0 (the paper's assumption).
    #[serde(default, rename = "initial_momentum_Nms")]
    pub initial_momentum_nms: [f64; 3],
    /// Final CMG momentum (N·m·s, body); default free.
    #[serde(
        default,
        rename = "final_momentum_Nms",
        skip_serializing_if = "Option::is_none"
    )]
    pub final_momentum_nms: Option<[f64; 3]>,
}

/// An attitude of the body frame relative to LVLH.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum AttitudeSpec {
    /// `[q0, q1, q2, q3]`, scalar first, the passive rotation from LVLH to
    /// body (normalised; its norm must be within 1e-3 of 1).
    Quaternion([f64; 4]),
    /// Modified Rodrigues parameters `σ = e tan(Φ/4)`.
    Mrp([f64; 3]),
}

/// `environment`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSpec {
    /// Whether the gravity-gradient torque acts; default false.
    #[serde(default)]
    pub gravity_gradient: bool,
    /// Constant disturbance torque `w` (N·m, body); default 0.
    #[serde(default, rename = "disturbance_torque_Nm")]
    pub disturbance_torque_nm: [f64; 3],
    /// Aerodynamic torque (N·m, body), per axis a Fourier series in the
    /// orbit angle `n t`; default none.
    #[serde(
        default,
        rename = "aero_torque_Nm",
        skip_serializing_if = "Option::is_none"
    )]
    pub aero_torque_nm: Option<AeroSpec>,
}

/// `environment.aero_torque_Nm`: per body axis
/// `a0 + a1 sin(n t + phase1) + a2 sin(2 n t + phase2)` (N·m), `t` from the
/// maneuver's start (the ISS model of A. Chun Lee, 2003).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AeroSpec {
    /// Bias `a0` per axis (N·m).
    #[serde(default)]
    pub a0: [f64; 3],
    /// Once-per-orbit amplitude `a1` per axis (N·m).
    #[serde(default)]
    pub a1: [f64; 3],
    /// Its phase `phase1` per axis (rad).
    #[serde(default)]
    pub phase1_rad: [f64; 3],
    /// Twice-per-orbit amplitude `a2` per axis (N·m).
    #[serde(default)]
    pub a2: [f64; 3],
    /// Its phase `phase2` per axis (rad).
    #[serde(default)]
    pub phase2_rad: [f64; 3],
}

/// `cmg`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CmgSpec {
    /// Array type; default `pyramid5-sgcmg`.
    #[serde(default = "default_array")]
    pub array: ArrayKind,
    /// Number of gyros (only `dgcmg` may choose; default 4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub count: Option<usize>,
    /// Pyramid skew angle β (deg), in (0, 90); default 53.13.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skew_deg: Option<f64>,
    /// Override of the geometric `k_min`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_min: Option<f64>,
    /// Override of the geometric `k_max`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_max: Option<f64>,
    /// `k_CMG` of the gravity-gradient bounds (paper eqs. 30–32); default `k_min`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_gravity_gradient: Option<f64>,
    /// One gyro's momentum `h0` (N·m·s); when given, `|h| ≤ k_min h0` is
    /// enforced and the solve becomes an existence check for that hardware.
    #[serde(default, rename = "h0_Nms")]
    pub h0_nms: Option<f64>,
}

fn default_array() -> ArrayKind {
    ArrayKind::Pyramid5Sgcmg
}

impl Default for CmgSpec {
    fn default() -> Self {
        Self {
            array: default_array(),
            count: None,
            skew_deg: None,
            k_min: None,
            k_max: None,
            k_gravity_gradient: None,
            h0_nms: None,
        }
    }
}

/// The objectives (docs/model.md, objectives).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObjectiveKind {
    /// `p + w_u ∫|u|² dt` with `|h(t)| ≤ p`.
    PeakMomentum,
    /// `w_p p² + w_e ∫|u|² dt` with `|h(t)| ≤ p` (PSOPT's ZPM cost).
    PeakSquaredEnergy,
    /// `∫|h|² dt`.
    MomentumEnergy,
    /// `∫|u|² dt`.
    TorqueEnergy,
    /// `s + w_u ∫|u|² dt` with the drive limits scaled by `s`
    /// (`|u| ≤ s u_max`, `|ḣ| ≤ s ḣ_max`): the least scale of the torque
    /// and momentum-rate limits at which the turn has a path. Never read
    /// from a file: the pipeline's drive check poses it
    /// (`crate::pipeline::drive`).
    #[serde(skip)]
    LeastDriveScale,
}

/// `objective`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectiveSpec {
    /// Default `peak-momentum`.
    #[serde(default = "default_objective")]
    pub kind: ObjectiveKind,
    /// `w_u` (1/(N·m)), ≥ 0; default `1e-3 / (J_ref n²)` with
    /// `J_ref = trace(J)/3` (ε = 1e-3 in nondimensional units).
    #[serde(
        default,
        rename = "torque_weight_per_Nm",
        skip_serializing_if = "Option::is_none"
    )]
    pub torque_weight_per_nm: Option<f64>,
    /// `w_τ` of `momentum-energy` (s²), ≥ 0; default `1e-5 / n²`
    /// (ε = 1e-5 in nondimensional units).
    #[serde(
        default,
        rename = "torque_weight_s2",
        skip_serializing_if = "Option::is_none"
    )]
    pub torque_weight_s2: Option<f64>,
    /// `w_p` of `peak-squared-energy` (1/s); default 0.1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peak_weight_per_s: Option<f64>,
    /// `w_e` of `peak-squared-energy` (dimensionless); default 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub energy_weight: Option<f64>,
}

impl ObjectiveKind {
    /// Whether the objective holds a peak parameter `p` with `|h| ≤ p`.
    pub fn has_peak(self) -> bool {
        matches!(
            self,
            ObjectiveKind::PeakMomentum | ObjectiveKind::PeakSquaredEnergy
        )
    }
}

fn default_objective() -> ObjectiveKind {
    ObjectiveKind::PeakMomentum
}

impl Default for ObjectiveSpec {
    fn default() -> Self {
        Self {
            kind: default_objective(),
            torque_weight_per_nm: None,
            torque_weight_s2: None,
            peak_weight_per_s: None,
            energy_weight: None,
        }
    }
}

/// `constraints`: each optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintsSpec {
    /// `|h| ≤ h_max` (N·m·s).
    #[serde(default, rename = "momentum_max_Nms")]
    pub momentum_max_nms: Option<f64>,
    /// `|u| ≤ u_max` (N·m).
    #[serde(default, rename = "torque_max_Nm")]
    pub torque_max_nm: Option<f64>,
    /// `|σ| ≤ σ_max`; default 1 (the principal MRP set).
    #[serde(default = "default_mrp_norm_max")]
    pub mrp_norm_max: f64,
    /// `|ω_i| ≤ ω_max,i` (rad/s) on each body component: one limit for all
    /// three, or `[x, y, z]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_max_rad_s: Option<RateLimitSpec>,
    /// `|ḣ| ≤ ḣ_max` (N·m) on the body-frame rate of the CMG momentum,
    /// `ḣ = −u − ω × h`: what a CMG array's gimbal rates limit.
    #[serde(
        default,
        rename = "momentum_rate_max_Nm",
        skip_serializing_if = "Option::is_none"
    )]
    pub momentum_rate_max_nm: Option<f64>,
    /// `|h_i| ≤ h_max,i` (N·m·s) on each body component of the CMG
    /// momentum: one limit for all three, or `[x, y, z]`.
    #[serde(
        default,
        rename = "momentum_component_max_Nms",
        skip_serializing_if = "Option::is_none"
    )]
    pub momentum_component_max_nms: Option<RateLimitSpec>,
    /// `|q_i| ≤ b_i` on the vector part `[q1, q2, q3]` of the attitude
    /// quaternion (scalar first, LVLH to body), a bound per component
    /// (1 or more: no bound); PSOPT's ZPM example bounds `q2`, `q3` by 0.2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quaternion_vector_max: Option<[f64; 3]>,
}

/// A limit per body axis: the same for every axis, or per axis (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RateLimitSpec {
    /// One limit for all axes.
    All(f64),
    /// `[x, y, z]`.
    PerAxis([f64; 3]),
}

fn default_mrp_norm_max() -> f64 {
    1.0
}

impl Default for ConstraintsSpec {
    fn default() -> Self {
        Self {
            momentum_max_nms: None,
            torque_max_nm: None,
            mrp_norm_max: default_mrp_norm_max(),
            rate_max_rad_s: None,
            momentum_rate_max_nm: None,
            momentum_component_max_nms: None,
            quaternion_vector_max: None,
        }
    }
}

/// `transcription`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TranscriptionSpec {
    /// Total LG nodes over all segments, in [3, 500]; default 40 (or the sum
    /// of `nodes_per_segment`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nodes: Option<usize>,
    /// Number of equal-length segments; default `ceil(nodes / 5)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segments: Option<usize>,
    /// Per-segment node counts (overrides the equal split).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nodes_per_segment: Option<Vec<usize>>,
    /// Refine the mesh (default true): ph refinement from this mesh until
    /// every segment's collocation error is below `error_tolerance`, the
    /// peak holds between the nodes and propagation verifies the path (see
    /// `zpm::pipeline::refine`). `false`: solve on this mesh only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refine: Option<bool>,
    /// Largest relative collocation error a segment may keep, in
    /// [1e-10, 1e-2]; default 1e-6.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_tolerance: Option<f64>,
    /// Most LG nodes the refinement may use, in [the first mesh's nodes,
    /// 2000]; default 400.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_nodes: Option<usize>,
}

/// `solver`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSpec {
    /// Scaled KKT tolerance, in [1e-12, 1e-2]; default 1e-8.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// SQP iteration limit, ≥ 1; default 200.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: usize,
    /// Wall-time budget of the whole solve (s), in (0, 86400]; default 300.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_limit_s: Option<f64>,
    /// How many of the multi-start guesses to solve on the first mesh
    /// (`zpm::ocp::starts`), in [1, 17]; default 6, and with the gravity
    /// gradient the via starts too (`zpm::ocp::default_start_count`). The
    /// best converged one is refined.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub starts: Option<usize>,
    /// Curvature of the SQP subproblem Hessian; default `objective`.
    #[serde(default)]
    pub hessian: HessianSpec,
    /// Grid sequencing: solve first on a quarter of the segments with six
    /// points each (KKT tolerance 1e-6) and start the mesh from that
    /// solution (`zpm_solver::solve_sequenced`). Absent: on for meshes of
    /// at least [`crate::ocp::AUTO_PRESOLVE_SEGMENTS`] segments, off on
    /// coarser ones.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub presolve: Option<bool>,
    /// Clarabel's iterative refinement of its KKT solves
    /// (`zpm_solver::Settings::kkt_refinement`); default false: each
    /// subproblem costs about a quarter less, to the same answers.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub kkt_refinement: bool,
    /// Active-set Newton steps near the solution, from KKT residual
    /// [`crate::ocp::NEWTON_KKT`]; default true (fewer iterations to the
    /// same optimum). `false` turns them off.
    #[serde(default = "default_true")]
    pub newton: bool,
    /// Leave the constant-bound cones (`|σ| ≤ σ_max`, `|u| ≤ u_max`,
    /// `|h| ≤ h_max`) out of the subproblems while they are well inside
    /// their bounds (`zpm_solver::Settings::cone_screening`); default true:
    /// the same iterates with smaller factorisations. `false` keeps every
    /// cone in every subproblem.
    #[serde(default = "default_true")]
    pub cone_screening: bool,
    /// Hand an SQP run that converges linearly near a solution, stalls or
    /// reaches its iteration limit to the interior-point finish
    /// (`zpm_solver::Settings::interior_finish`);
    /// default true: it converges most runs whose SQP the missing
    /// constraint curvature leaves linear. `false` ends them stalled.
    #[serde(default = "default_true")]
    pub interior_finish: bool,
    /// After the multi-start, solve the starts again within a momentum
    /// limit below the best start's peak and keep a lower basin found so
    /// (`zpm::pipeline::steer`); default true for the objectives with a
    /// peak. `false` keeps the multi-start's best.
    #[serde(default = "default_true")]
    pub steer: bool,
}

/// `solver.hessian`: which curvature the SQP subproblems carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HessianSpec {
    /// The objective's curvature only (Gauss–Newton-like), with adaptive
    /// proximal damping: on the ZPM problems it converges in tens of
    /// iterations where the clipped exact Lagrangian Hessian takes hundreds.
    #[default]
    Objective,
    /// The exact Lagrangian Hessian, node blocks eigenvalue-clipped.
    Lagrangian,
    /// The exact Lagrangian Hessian with the held cones' curvature
    /// (`zpm_solver::HessianModel::Exact`), the objective's curvature in
    /// iterations where it is not convex on the dynamics' null space.
    Exact,
}

fn default_tolerance() -> f64 {
    1e-8
}

fn default_max_iterations() -> usize {
    200
}

fn default_true() -> bool {
    true
}

impl Default for SolverSpec {
    fn default() -> Self {
        Self {
            tolerance: default_tolerance(),
            max_iterations: default_max_iterations(),
            starts: None,
            time_limit_s: None,
            hessian: HessianSpec::default(),
            presolve: None,
            kkt_refinement: false,
            newton: default_true(),
            cone_screening: default_true(),
            interior_finish: default_true(),
            steer: default_true(),
        }
    }
}

// --- hand-written (de)serialisation of the two "either/or" values ---------

fn number_list(v: &serde_json::Value) -> Option<Vec<f64>> {
    v.as_array()?
        .iter()
        .map(serde_json::Value::as_f64)
        .collect()
}

impl<'de> Deserialize<'de> for InertiaSpec {
    fn deserialize<D: Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        const EXPECT: &str =
            "expected three principal moments [Jx, Jy, Jz] or a 3x3 array of rows (kg·m²)";
        let v = serde_json::Value::deserialize(de)?;
        let rows = v
            .as_array()
            .filter(|r| r.len() == 3)
            .ok_or_else(|| D::Error::custom(EXPECT))?;
        if let Some(p) = number_list(&v) {
            return Ok(InertiaSpec::Principal([p[0], p[1], p[2]]));
        }
        let mut m = [[0.0; 3]; 3];
        for (i, row) in rows.iter().enumerate() {
            let r = number_list(row)
                .filter(|r| r.len() == 3)
                .ok_or_else(|| D::Error::custom(EXPECT))?;
            m[i] = [r[0], r[1], r[2]];
        }
        Ok(InertiaSpec::Full(m))
    }
}

impl Serialize for InertiaSpec {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            InertiaSpec::Principal(p) => p.serialize(s),
            InertiaSpec::Full(m) => m.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for AxisSpec {
    fn deserialize<D: Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        const EXPECT: &str = "expected \"yaw\", \"roll\", \"pitch\" or a 3-vector [x, y, z]";
        let v = serde_json::Value::deserialize(de)?;
        if let Some(word) = v.as_str() {
            return match word {
                "yaw" => Ok(AxisSpec::Named(NamedAxis::Yaw)),
                "roll" => Ok(AxisSpec::Named(NamedAxis::Roll)),
                "pitch" => Ok(AxisSpec::Named(NamedAxis::Pitch)),
                other => Err(D::Error::custom(format!("{EXPECT}, got \"{other}\""))),
            };
        }
        match number_list(&v) {
            Some(a) if a.len() == 3 => Ok(AxisSpec::Vector([a[0], a[1], a[2]])),
            _ => Err(D::Error::custom(format!("{EXPECT}, got {v}"))),
        }
    }
}

impl Serialize for AxisSpec {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            AxisSpec::Named(a) => a.serialize(s),
            AxisSpec::Vector(v) => v.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for RateLimitSpec {
    fn deserialize<D: Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        const EXPECT: &str = "expected a limit or three of them [x, y, z]";
        let v = serde_json::Value::deserialize(de)?;
        if let Some(x) = v.as_f64() {
            return Ok(RateLimitSpec::All(x));
        }
        match number_list(&v) {
            Some(a) if a.len() == 3 => Ok(RateLimitSpec::PerAxis([a[0], a[1], a[2]])),
            _ => Err(D::Error::custom(format!("{EXPECT}, got {v}"))),
        }
    }
}

impl Serialize for RateLimitSpec {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            RateLimitSpec::All(x) => x.serialize(s),
            RateLimitSpec::PerAxis(v) => v.serialize(s),
        }
    }
}
