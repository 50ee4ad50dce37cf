//! Shared helpers: the crate root and the `zpm` binary.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// The crate root (where `problems/` and `results/` live).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Run the `zpm` binary in the crate root.
pub fn zpm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_zpm"))
        .current_dir(root())
        .args(args)
        .output()
        .unwrap()
}

/// Assert that a run ended with exit `code`, showing its stderr if not.
pub fn assert_exit(o: &Output, code: i32) {
    assert_eq!(
        o.status.code(),
        Some(code),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A problem's default solve and its re-solve with twice the node budget
/// and half the error tolerance (`solve` runs one), or the default's status
/// where it did not converge (nothing to compare).
pub fn default_and_tighter(
    p: zpm::problem::Problem,
    solve: impl Fn(zpm::problem::Problem) -> zpm::pipeline::Solve,
) -> Result<(zpm::pipeline::Solve, zpm::pipeline::Solve), zpm::pipeline::SolveStatus> {
    let default = solve(p.clone());
    if default.status != zpm::pipeline::SolveStatus::Converged {
        return Err(default.status);
    }
    let mut tight = p;
    tight.max_nodes *= 2;
    tight.error_tolerance *= 0.5;
    Ok((default, solve(tight)))
}

/// Assert that `default` is mesh-converged against `tighter` (from
/// [`default_and_tighter`]): the tighter one converged or used its node
/// budget, their verified (dense) peaks agree to 0.2 %, and each one's
/// peak holds between the nodes. The peaks' relative change.
pub fn assert_mesh_converged(
    label: &str,
    default: &zpm::pipeline::Solve,
    tighter: &zpm::pipeline::Solve,
) -> f64 {
    use zpm::pipeline::SolveStatus;
    assert!(
        matches!(
            tighter.status,
            SolveStatus::Converged | SolveStatus::MeshBudget
        ),
        "{label}: tighter solve {:?}",
        tighter.status
    );
    let (a, b) = (default.peak_dense_nms(), tighter.peak_dense_nms());
    assert!((a - b).abs() <= 2e-3 * b, "{label}: peak {a} against {b}");
    for r in [default, tighter] {
        assert!(
            zpm::pipeline::refine::peak_held(r),
            "{label}: the peak bulges"
        );
    }
    (a - b).abs() / b
}
