//! SQP settings of a problem, from its `solver` section.

use zpm_solver::{HessianModel, INTERIOR_ITERATIONS, Settings};

use crate::problem::{HessianSpec, Problem};

/// Segments from which a problem without a `solver.presolve` key is
/// presolved on a coarse mesh: on fine meshes grid sequencing saves most
/// of the iterations far from the solution, while on the shipped 40-node
/// meshes a coarse start can lead to another local optimum.
pub const AUTO_PRESOLVE_SEGMENTS: usize = 32;

/// KKT residual below which `solver.newton` tries the active-set Newton
/// steps (`zpm_solver::Settings::newton_kkt`): lower thresholds start them
/// later for no gain.
pub const NEWTON_KKT: f64 = 1e-2;

/// SQP settings from the problem file's `solver` section.
pub fn settings(p: &Problem, verbose: bool) -> Settings {
    Settings {
        tolerance: p.solver.tolerance,
        max_iterations: p.solver.max_iterations,
        verbose,
        kkt_refinement: p.solver.kkt_refinement,
        newton_kkt: p.solver.newton.then_some(NEWTON_KKT),
        interior_finish: p.solver.interior_finish.then_some(INTERIOR_ITERATIONS),
        cone_screening: p.solver.cone_screening,
        hessian: match p.solver.hessian {
            HessianSpec::Objective => HessianModel::Objective,
            HessianSpec::Lagrangian => HessianModel::Lagrangian,
            HessianSpec::Exact => HessianModel::Exact,
        },
        ..Settings::default()
    }
}
