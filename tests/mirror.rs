//! Mirror-image starts (docs/solver.md §11): a reverse-sense start is
//! skipped only where its problem is the image of the direct one's, and
//! there solving it reaches what the direct start reached.

mod common;
use common::root;

use zpm::ocp::{self, GuessKind, Sense, Units};
use zpm::pipeline::{self, mirror};
use zpm::problem::Problem;
use zpm_solver::Mesh;

fn load(name: &str) -> Problem {
    Problem::load(&root().join(format!("problems/{name}.json"))).unwrap()
}

/// A coarse first mesh, to keep the solves short.
fn coarse() -> Mesh {
    Mesh::equal_segments(vec![5; 4])
}

/// The start of `kind` toward `sense`, solved on `mesh`.
fn solve(p: &Problem, mesh: &Mesh, kind: GuessKind, sense: Sense) -> pipeline::Solve {
    let settings = ocp::settings(p, false);
    let g = ocp::guess(p, &Units::of(p), kind, sense);
    pipeline::run_from(p, Some(mesh.clone()), sense, g, &settings).unwrap()
}

/// A 180° yaw of a diagonal-inertia station is its own mirror image: the
/// reverse start, solved anyway, reaches the direct start's objective and
/// peak (to 1e-9 relative: the runs are images of each other).
#[test]
fn a_mirror_image_reaches_what_the_start_it_mirrors_reaches() {
    let p = load("yaw180");
    let mesh = coarse();
    assert!(mirror::is_mirror(&p, &mesh, GuessKind::SmoothEigenAxis));
    let d = solve(&p, &mesh, GuessKind::SmoothEigenAxis, Sense::Direct);
    let r = solve(&p, &mesh, GuessKind::SmoothEigenAxis, Sense::Reverse);
    assert!(d.status.sqp_converged(), "{:?}", d.status);
    let (od, or) = (d.plan.objective_si(), r.plan.objective_si());
    assert!(
        (od - or).abs() <= 1e-9 * od.abs(),
        "objective {od} against {or}"
    );
    let (pd, pr) = (d.peak_dense_nms(), r.peak_dense_nms());
    assert!((pd - pr).abs() <= 1e-9 * pd, "peak {pd} against {pr}");
}

/// What breaks the symmetry is seen: a product of inertia, and a 180°
/// pitch, whose reverse sense turns against the orbit rate.
#[test]
fn a_problem_without_the_symmetry_has_no_mirror_image() {
    let mesh = coarse();
    let mut tilted = load("yaw180");
    tilted.inertia_kg_m2[(0, 1)] = 1.0e5;
    tilted.inertia_kg_m2[(1, 0)] = 1.0e5;
    assert!(!mirror::is_mirror(
        &tilted,
        &mesh,
        GuessKind::SmoothEigenAxis
    ));
    assert!(!mirror::is_mirror(
        &load("pitch180"),
        &mesh,
        GuessKind::SmoothEigenAxis
    ));
}

/// The solve reports the skipped start with the one it mirrors, and no
/// iterations; a 90° turn has no reverse sense, so nothing is skipped.
#[test]
fn the_solve_reports_mirror_images() {
    let mut p = load("roll180");
    p.starts = 3;
    let r = pipeline::run(p, Some(coarse()), false).unwrap();
    let third = &r.starts[2];
    assert_eq!(third.mirror_of, Some(0));
    assert_eq!(third.iterations, 0);
    assert_eq!(third.objective, r.starts[0].objective);
    assert!(!third.chosen);
    let mut q = load("roll90");
    q.starts = 2;
    let s = pipeline::run(q, Some(coarse()), false).unwrap();
    assert!(s.starts.iter().all(|st| st.mirror_of.is_none()));
}
