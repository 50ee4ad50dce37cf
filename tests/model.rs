//! The station model (docs/model.md) against independent constructions.

use approx::assert_relative_eq;
use nalgebra::{Matrix3, SVector, Vector3};
use num_dual::{DualSVec64, jacobian};
use proptest::prelude::*;
use zpm::model::{self, StationModel};
use zpm::pipeline::propagate::{Propagation, Tolerances, integrate};

const N: f64 = 0.0011;

fn paper_model(gg: bool) -> StationModel {
    StationModel::new(
        Matrix3::from_diagonal(&Vector3::new(3e6, 5e6, 8e6)),
        N,
        gg,
        Vector3::zeros(),
    )
    .unwrap()
}

fn unit(v: [f64; 3]) -> Vector3<f64> {
    Vector3::from(v).normalize()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn dcm_is_the_axis_angle_rotation(
        a in prop::array::uniform3(-1.0f64..1.0),
        phi in 0.01f64..6.2,
    ) {
        prop_assume!(Vector3::from(a).norm() > 0.1);
        let e = unit(a);
        let sigma = model::mrp_from_axis_angle(&e, phi);
        let c = model::dcm(&sigma);
        // Orthonormal with determinant +1 (to rounding).
        let err = (c.transpose() * c - Matrix3::identity()).abs().max();
        prop_assert!(err < 1e-13, "orthonormality error {err}");
        prop_assert!((c.determinant() - 1.0).abs() < 1e-13);
        let r = model::dcm_from_axis_angle(&e, phi);
        prop_assert!((c - r).abs().max() < 1e-12);
        // And back: the DCM's MRP is σ or its shadow −σ/|σ|².
        let s = model::mrp_from_dcm(&c);
        let shadow = -sigma / sigma.norm_squared();
        let back = if sigma.norm() <= 1.0 { sigma } else { shadow };
        prop_assert!((s - back).norm() < 1e-10 * back.norm().max(1.0));
    }

    #[test]
    fn mrp_kinematics_match_dcm_finite_difference(
        s in prop::array::uniform3(-0.8f64..0.8),
        w in prop::array::uniform3(-0.01f64..0.01),
    ) {
        // σ̇ = G(σ) ω_rel must move C(σ) as Ċ = −[ω_rel×] C.
        let sigma = Vector3::from(s);
        let w_rel = Vector3::from(w);
        let sdot = model::mrp_rate_matrix(&sigma) * w_rel;
        let h = 1e-3;
        let cdot_fd = (model::dcm(&(sigma + sdot * h)) - model::dcm(&(sigma - sdot * h))) / (2.0 * h);
        let cdot = -model::skew(&w_rel) * model::dcm(&sigma);
        // Central difference of a smooth function: error O(h²·|σ̇|²…) ≪ 1e-9 here.
        prop_assert!((cdot_fd - cdot).abs().max() < 1e-9, "{}", (cdot_fd - cdot).abs().max());
    }

    #[test]
    fn orbit_frame_rate_is_minus_n_y_in_body(s in prop::array::uniform3(-0.9f64..0.9)) {
        let sigma = Vector3::from(s);
        let wo = model::orbit_frame_rate(&sigma, N);
        let expect = model::dcm(&sigma) * Vector3::new(0.0, -N, 0.0);
        prop_assert!((wo - expect).norm() < 1e-18);
        // LVLH hold: the attitude relative to the orbit frame does not move.
        let x = state(&sigma, &wo, &Vector3::zeros());
        let xdot = model::state_derivative(&paper_model(true), 0.0, &x, &Vector3::zeros());
        prop_assert!(xdot.fixed_rows::<3>(0).norm() < 1e-18);
    }

    #[test]
    fn gravity_gradient_matches_paper_eq_23(
        yaw in -3.1f64..3.1, pitch in -1.5f64..1.5, roll in -3.1f64..3.1,
    ) {
        // Paper eq. (23), in 3-2-1 Euler angles. Its third line prints
        // (Jy − Jz); c₃ × Jc₃ with c₃ = (−sθ, sφcθ, cφcθ) gives (Jy − Jx),
        // which is what is checked here (an OCR/typesetting slip in the paper).
        let (jx, jy, jz) = (3e6, 5e6, 8e6);
        let c = model::dcm_from_euler321(yaw, pitch, roll);
        let sigma = model::mrp_from_dcm(&c);
        let t = model::gravity_gradient_torque(&sigma, &paper_model(true).inertia_kg_m2, N);
        let k = 3.0 * N * N;
        let (sf, cf) = roll.sin_cos();
        let (st, ct) = pitch.sin_cos();
        let expect = Vector3::new(
            k * (jz - jy) * sf * cf * ct * ct,
            -k * (jx - jz) * cf * st * ct,
            -k * (jy - jx) * sf * st * ct,
        );
        prop_assert!((t - expect).norm() < 1e-9 * (k * jz), "{t} vs {expect}");
    }
}

fn state(sigma: &Vector3<f64>, omega: &Vector3<f64>, h: &Vector3<f64>) -> SVector<f64, 9> {
    let mut x = SVector::<f64, 9>::zeros();
    x.fixed_rows_mut::<3>(0).copy_from(sigma);
    x.fixed_rows_mut::<3>(3).copy_from(omega);
    x.fixed_rows_mut::<3>(6).copy_from(h);
    x
}

#[test]
fn euler_angles_round_trip() {
    for &(y, p, r) in &[(0.3, -0.4, 1.2), (-2.0, 0.1, -0.5), (1.5, 1.4, 3.0)] {
        let c = model::dcm_from_euler321(y, p, r);
        let (y2, p2, r2) = model::euler321_from_dcm(&c);
        assert_relative_eq!(y, y2, epsilon = 1e-12);
        assert_relative_eq!(p, p2, epsilon = 1e-12);
        assert_relative_eq!(r, r2, epsilon = 1e-12);
    }
    // A pure yaw MRP reads as yaw only.
    let c = model::dcm(&model::mrp_from_axis_angle(
        &Vector3::z(),
        90f64.to_radians(),
    ));
    let (y, p, r) = model::euler321_from_dcm(&c);
    assert_relative_eq!(y, std::f64::consts::FRAC_PI_2, epsilon = 1e-14);
    assert!(p.abs() < 1e-14 && r.abs() < 1e-14);
}

#[test]
fn final_mrp_of_a_maneuver() {
    let s = model::mrp_from_axis_angle(&Vector3::z(), std::f64::consts::PI);
    assert_relative_eq!(s.norm(), 1.0, epsilon = 1e-15);
    let s = model::mrp_from_axis_angle(&Vector3::x(), std::f64::consts::FRAC_PI_2);
    assert_relative_eq!(s[0], (std::f64::consts::PI / 8.0).tan(), epsilon = 1e-15);
}

#[test]
fn gravity_gradient_vanishes_at_principal_alignment() {
    let j = paper_model(true).inertia_kg_m2;
    // Identity and the 90°/180° turns about each axis keep principal axes on
    // orbit axes: no gravity-gradient torque.
    for axis in [Vector3::x(), Vector3::y(), Vector3::z()] {
        for deg in [0.0f64, 90.0, 180.0] {
            let s = model::mrp_from_axis_angle(&axis, deg.to_radians());
            let t = model::gravity_gradient_torque(&s, &j, N);
            assert!(
                t.norm() < 1e-12 * 3.0 * N * N * 8e6,
                "{deg}° about {axis}: {t}"
            );
        }
    }
    // And a generic attitude does feel one.
    let s = model::mrp_from_axis_angle(&unit([1.0, 2.0, 3.0]), 0.7);
    assert!(model::gravity_gradient_torque(&s, &j, N).norm() > 1.0);
}

#[test]
fn lvlh_hold_is_an_equilibrium_with_gravity_gradient() {
    let m = paper_model(true);
    let sigma = model::mrp_from_axis_angle(&Vector3::z(), std::f64::consts::FRAC_PI_2);
    let omega = model::orbit_frame_rate(&sigma, N);
    let xdot = model::state_derivative(
        &m,
        0.0,
        &state(&sigma, &omega, &Vector3::zeros()),
        &Vector3::zeros(),
    );
    assert!(xdot.norm() < 1e-18, "{xdot}");
}

#[test]
fn total_momentum_is_conserved_without_external_torque() {
    let m = paper_model(false);
    let u = |t: f64| {
        Vector3::new(
            0.4 * (1e-3 * t).sin(),
            -0.3 * (2.3e-3 * t + 0.5).cos(),
            0.2 * (0.7e-3 * t).sin() + 0.1,
        )
    };
    let sigma0 = Vector3::new(0.1, -0.2, 0.05);
    let x0 = state(
        &sigma0,
        &model::orbit_frame_rate(&sigma0, N),
        &Vector3::new(100.0, -50.0, 20.0),
    );
    let times: Vec<f64> = (0..=60).map(|i| 100.0 * i as f64).collect();
    let res = integrate(
        |t, x, _| model::state_derivative(&m, t, x, &u(t)),
        0.0,
        x0,
        &times,
        &[],
        Tolerances::default(),
        &|| false,
    );
    let Propagation::Done { samples, .. } = res else {
        panic!("propagation failed: {res:?}")
    };
    let total = |x: &SVector<f64, 9>| {
        let w = x.fixed_rows::<3>(3).into_owned();
        let h = x.fixed_rows::<3>(6).into_owned();
        (m.inertia_kg_m2 * w + h).norm()
    };
    let h0 = total(&x0);
    let worst = samples
        .iter()
        .map(|x| (total(x) - h0).abs() / h0)
        .fold(0.0, f64::max);
    // rtol 1e-10 per step over ~hundreds of steps: drift far below 1e-8.
    assert!(worst < 1e-8, "relative drift {worst}");
    // The control did move momentum between station and CMGs.
    let last = samples.last().unwrap();
    assert!((last.fixed_rows::<3>(6) - x0.fixed_rows::<3>(6)).norm() > 100.0);
}

#[test]
fn exact_jacobian_matches_finite_differences() {
    let m = paper_model(true);
    let x0 = [0.1, -0.3, 0.2, 1e-3, -2e-3, 5e-4, 300.0, -200.0, 100.0];
    let u0 = [0.5, -0.2, 0.3];
    let mut z = SVector::<f64, 12>::zeros();
    for i in 0..9 {
        z[i] = x0[i];
    }
    for i in 0..3 {
        z[9 + i] = u0[i];
    }
    let f = |z: SVector<DualSVec64<12>, 12>| {
        let x = SVector::<DualSVec64<12>, 9>::from_fn(|i, _| z[i]);
        let u = Vector3::new(z[9], z[10], z[11]);
        model::state_derivative(&m, 0.0, &x, &u)
    };
    let (val, jac) = jacobian(f, &z);
    let f64f = |z: &SVector<f64, 12>| {
        let x = SVector::<f64, 9>::from_fn(|i, _| z[i]);
        model::state_derivative(&m, 0.0, &x, &Vector3::new(z[9], z[10], z[11]))
    };
    assert!((val - f64f(&z)).norm() < 1e-15 * val.norm().max(1.0));
    for j in 0..12 {
        let h = 1e-6 * z[j].abs().max(1e-3);
        let mut zp = z;
        let mut zm = z;
        zp[j] += h;
        zm[j] -= h;
        let fd = (f64f(&zp) - f64f(&zm)) / (2.0 * h);
        for i in 0..9 {
            let scale = jac[(i, j)].abs().max(fd.abs().max() * 1e-3).max(1e-12);
            assert!(
                (jac[(i, j)] - fd[i]).abs() <= 1e-6 * scale,
                "d f{i}/d z{j}: AD {} vs FD {}",
                jac[(i, j)],
                fd[i]
            );
        }
    }
}

#[test]
fn orbit_rate_from_altitude() {
    // 400 km: the textbook period is 92.56 min (a = 6778.137 km).
    let period_min = 2.0 * std::f64::consts::PI / model::circular_orbit_rate_rad_s(400.0) / 60.0;
    assert!((period_min - 92.56).abs() < 0.01, "{period_min}");
    // 380 km (the paper's example): n ≈ 0.0011 rad/s as the paper rounds it.
    let n = model::circular_orbit_rate_rad_s(380.0);
    assert!((n - 0.0011).abs() / 0.0011 < 0.04, "{n}");
    // Kepler: period² ∝ a³.
    let n1 = model::circular_orbit_rate_rad_s(400.0);
    let n2 = model::circular_orbit_rate_rad_s(800.0);
    let a1 = model::EARTH_RADIUS_KM + 400.0;
    let a2 = model::EARTH_RADIUS_KM + 800.0;
    assert_relative_eq!((n1 / n2).powi(2), (a2 / a1).powi(3), max_relative = 1e-14);
}

#[test]
fn nondimensional_model_has_the_same_shape() {
    let m = paper_model(true);
    let j_ref = 1e6;
    let nd = m.nondimensional(j_ref);
    let sigma = Vector3::new(0.2, -0.1, 0.3);
    let omega = Vector3::new(1e-3, -2e-3, 5e-4);
    let h = Vector3::new(300.0, -200.0, 100.0);
    let u = Vector3::new(0.5, -0.2, 0.3);
    let xd = model::state_derivative(&m, 0.0, &state(&sigma, &omega, &h), &u);
    let xnd = model::state_derivative(
        &nd,
        0.0,
        &state(&sigma, &(omega / N), &(h / (j_ref * N))),
        &(u / (j_ref * N * N)),
    );
    // dσ/dt̄ = σ̇/n, dω̄/dt̄ = ω̇/n², dh̄/dt̄ = ḣ/(J_ref n²).
    for i in 0..3 {
        assert_relative_eq!(xnd[i], xd[i] / N, max_relative = 1e-12);
        assert_relative_eq!(xnd[3 + i], xd[3 + i] / (N * N), max_relative = 1e-10);
        assert_relative_eq!(
            xnd[6 + i],
            xd[6 + i] / (j_ref * N * N),
            max_relative = 1e-10
        );
    }
}
