//! The phi-angle error model against the nonlinear mechanization and against the
//! mathematics of its discretisations.
//!
//! - Analytic Φ vs central differences of `propagate` (which perturbs with ⊞), block
//!   by block, for the low-cost and the full model, first/second order and Van Loan,
//!   at random states and inputs: general motion, a fast rotation about body y (a
//!   rotating IMU platform, 36–180 °/s) and swing-like rates (up to 600 °/s) — for
//!   both input forms, rate samples (`ImuInterval`) and the Δθ, Δv increments of an
//!   integrating IMU (`ImuIncrements`, made of the same intervals). Every non-zero
//!   block of F is also flipped in turn to show that the tolerance catches a sign
//!   error.
//! - The Earth-rate, transport, Coriolis, gravity-gradient and curvilinear-position
//!   terms of the full model against finite differences with per-block steps (those
//!   terms are 10⁻⁷–10⁻¹³ per step, below the plain test's floor), both input forms.
//! - Closed forms through Φ products (Earth terms off): a constant accelerometer bias
//!   gives −½ Ĉb t² of position error, a z-gyro bias −b t of heading error.
//! - Discretisations: Van Loan vs the series for small Δt, with the expected orders of
//!   their differences; Q_d vs a Monte-Carlo simulation of the continuous SDE.
//! - The structured covariance step vs the dense one.
//!
//! The strategies, the per-block tolerance and its Magnus allowance are shared with
//! `tests/augmented.rs` (`tests/common/mod.rs`).

mod common;

use common::{
    check_blocks, core_allowance, imu, increments, ins_state, noise, Motion, DEG, FD_STEP, G, NAMES,
};
use estim_core::jacobian::{numerical_transition, transition};
use estim_core::lie::exp_so3;
use estim_core::{Discrete, Manifold, ProcessModel};
use estim_models::error_model::{
    block_covariance_step, covariance_step_cost, dense_covariance_step, discretise, low_cost_covariance_step,
    partitioned_covariance_step, structured_covariance_step, BiasModel, Discretisation, ErrorModelTerms,
    ImuNoise, PhiAngleModel,
};
use estim_models::{
    GeodeticPosition, GravityModel, ImuIncrements, ImuInterval, ImuRates, InsState, StrapdownConfig,
    StrapdownInput,
};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use proptest::prelude::*;
use proptest::strategy::ValueTree;

type M15 = SMatrix<f64, 15, 15>;
type Increments = ImuIncrements<f64>;

fn low_cost(d: Discretisation) -> PhiAngleModel<f64> {
    PhiAngleModel::low_cost(noise()).unwrap().with_discretisation(d)
}

fn full(d: Discretisation) -> PhiAngleModel<f64> {
    PhiAngleModel::full(GravityModel::Wgs84, noise())
        .unwrap()
        .with_discretisation(d)
}

fn state(speed: f64) -> impl Strategy<Value = InsState<f64>> {
    ins_state(speed)
}

// ---------------------------------------------------------------- block checks

/// Block (i, j) of a 15×15 matrix as a 3×3.
fn blk(m: &M15, i: usize, j: usize) -> Matrix3<f64> {
    m.fixed_view::<3, 3>(3 * i, 3 * j).into_owned()
}

fn fd<U: StrapdownInput<f64>>(model: &PhiAngleModel<f64, U>, x: &InsState<f64>, u: &U, dt: f64) -> M15 {
    numerical_transition(model, x, u, dt, FD_STEP).unwrap()
}

/// The Magnus allowance of the rate-sample model over `u` (`tests/common`); the
/// increment form over `increments(u)` uses it too.
fn allowance(model: &PhiAngleModel<f64>, x: &InsState<f64>, u: &ImuInterval<f64>, dt: f64) -> M15 {
    core_allowance::<15>(model, x, u, dt)
}

/// Check every discretisation of `terms`, for rate samples `u` and for the increments
/// made of them, against finite differences; the worst ratio.
fn check_all_discretisations(
    terms: ErrorModelTerms,
    x: &InsState<f64>,
    u: &ImuInterval<f64>,
    dt: f64,
) -> Result<f64, String> {
    let make = |d| match terms {
        ErrorModelTerms::LowCost => low_cost(d),
        ErrorModelTerms::Full => full(d),
    };
    let inc = increments(u, dt);
    let numerical = fd(&make(Discretisation::SecondOrder), x, u, dt);
    let numerical_inc = fd(
        &make(Discretisation::SecondOrder).with_input::<Increments>(),
        x,
        &inc,
        dt,
    );
    let mut worst: f64 = 0.0;
    for d in [
        Discretisation::FirstOrder,
        Discretisation::SecondOrder,
        Discretisation::VanLoan,
    ] {
        let m = make(d);
        let extra = allowance(&m, x, u, dt);
        let phi = transition(&m, x, u, dt).unwrap();
        worst = worst.max(check_blocks(&phi, &numerical, &extra).map_err(|e| format!("rates {d:?}: {e}"))?);
        let phi_inc = transition(&m.with_input::<Increments>(), x, &inc, dt).unwrap();
        worst = worst.max(
            check_blocks(&phi_inc, &numerical_inc, &extra).map_err(|e| format!("increments {d:?}: {e}"))?,
        );
    }
    Ok(worst)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn phi_matches_finite_differences_low_cost(
        x in state(5.0),
        (u, dt) in prop_oneof![imu(Motion::General), imu(Motion::RotatingY), imu(Motion::Swing)],
    ) {
        let r = check_all_discretisations(ErrorModelTerms::LowCost, &x, &u, dt);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }

    #[test]
    fn phi_matches_finite_differences_full(
        x in state(50.0),
        (u, dt) in prop_oneof![imu(Motion::General), imu(Motion::RotatingY), imu(Motion::Swing)],
    ) {
        let r = check_all_discretisations(ErrorModelTerms::Full, &x, &u, dt);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }
}

/// Central differences of `propagate` with a step per 3-block (δp m, δv m/s, φ rad,
/// δb_a m/s², δb_g rad/s), perturbing with ⊞ like `numerical_transition`.
fn fd_scaled<U: StrapdownInput<f64>>(
    model: &PhiAngleModel<f64, U>,
    x: &InsState<f64>,
    u: &U,
    dt: f64,
    steps: [f64; 5],
) -> M15 {
    let f0 = model.propagate(x, u, dt).unwrap();
    let mut phi = M15::zeros();
    for j in 0..15 {
        let mut e = SVector::<f64, 15>::zeros();
        e[j] = steps[j / 3];
        let fp = model.propagate(&x.boxplus(&e), u, dt).unwrap();
        let fm = model.propagate(&x.boxplus(&(-e)), u, dt).unwrap();
        phi.set_column(j, &((fp.boxminus(&f0) - fm.boxminus(&f0)) / (2.0 * steps[j / 3])));
    }
    phi
}

/// The Earth-related blocks of the full model: (δp, δp), (δv, δp), (δv, δv), (φ, δp),
/// (φ, δv), (φ, φ).
const EARTH_BLOCKS: [(usize, usize); 6] = [(0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2)];

/// Rounding floor of the FD in each row block (propagated-quantity ulp × 10, divided by
/// twice the column step): latitude/longitude 1.4 nm, velocity ≤ 300 m/s, angles.
fn fd_floor(row: usize, col_step: f64) -> f64 {
    [1.5e-8, 1e-12, 1e-14, 1e-14, 1e-14][row] / (2.0 * col_step)
}

/// Relative tolerance on the Earth-related blocks: measured worst 1.7e-3 (the
/// mechanization rotates ω_in with the body within the step and samples gravity at the
/// start); a sign error in a term is detected if that term is more than 0.5 % of its
/// block, which is why the test also runs with constant gravity (no gravity gradient
/// to hide the Coriolis position terms under) and with the Earth rate off (transport
/// terms alone).
const RTOL_EARTH: f64 = 1e-2;
const EARTH_STEPS: [f64; 5] = [100.0, 0.1, 1e-4, 1e-4, 1e-4];

/// The Earth-related blocks of the full model (δp–δp, δv–δp, δv–δv, φ–δp, φ–δv, φ–φ)
/// against per-block-step central differences of `m` over its input `u`, with the
/// Magnus allowance `extra`; the worst ratio.
fn check_earth_blocks<U: StrapdownInput<f64>>(
    m: &PhiAngleModel<f64, U>,
    an: &M15,
    x: &InsState<f64>,
    u: &U,
    dt: f64,
    extra: &M15,
) -> Result<f64, String> {
    let num = fd_scaled(m, x, u, dt, EARTH_STEPS);
    let e = M15::identity();
    let mut worst: f64 = 0.0;
    for (i, j) in EARTH_BLOCKS {
        let err = (blk(an, i, j) - blk(&num, i, j)).amax();
        let scale = (blk(&num, i, j) - blk(&e, i, j)).amax();
        let ratio = err / (RTOL_EARTH * scale + fd_floor(i, EARTH_STEPS[j]) + blk(extra, i, j).amax());
        if ratio.is_nan() || ratio > 1.0 {
            return Err(format!(
                "block ({}, {}): |Δ| {err:e}, |Φ_fd − I| {scale:e}, ratio {ratio}\nanalytic {}\nnumerical {}",
                NAMES[i],
                NAMES[j],
                blk(an, i, j),
                blk(&num, i, j)
            ));
        }
        worst = worst.max(ratio);
    }
    Ok(worst)
}

/// Full mechanizations whose every Earth term the check above can see: WGS-84
/// gravity; constant gravity; constant gravity with the Earth rate off.
fn earth_models(d: Discretisation) -> [PhiAngleModel<f64>; 3] {
    let c = GravityModel::Constant(G);
    [
        full(d),
        PhiAngleModel::new(StrapdownConfig::full(c), ErrorModelTerms::Full, noise(), d).unwrap(),
        PhiAngleModel::new(
            StrapdownConfig {
                earth_rate: false,
                ..StrapdownConfig::full(c)
            },
            ErrorModelTerms::Full,
            noise(),
            d,
        )
        .unwrap(),
    ]
}

/// The Earth blocks are 1e-13–1e-6 per step: move fast (up to 200 m/s) so that the
/// transport terms are visible.
fn fast_state() -> impl Strategy<Value = InsState<f64>> {
    state(200.0)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    #[test]
    fn full_model_earth_terms_match_finite_differences(
        x in fast_state(),
        (u, dt) in prop_oneof![imu(Motion::General), imu(Motion::RotatingY)],
    ) {
        let inc = increments(&u, dt);
        for d in [Discretisation::SecondOrder, Discretisation::VanLoan] {
            for m in earth_models(d) {
                let extra = allowance(&m, &x, &u, dt);
                let an = transition(&m, &x, &u, dt).unwrap();
                let r = check_earth_blocks(&m, &an, &x, &u, dt, &extra);
                prop_assert!(r.is_ok(), "rates {d:?} {:?}: {}", m.mechanization(), r.unwrap_err());
                let mi = m.with_input::<Increments>();
                let an = transition(&mi, &x, &inc, dt).unwrap();
                let r = check_earth_blocks(&mi, &an, &x, &inc, dt, &extra);
                prop_assert!(r.is_ok(), "increments {d:?} {:?}: {}", m.mechanization(), r.unwrap_err());
            }
        }
    }
}

/// Negate block (i, j) of F and discretise.
fn flipped<U: StrapdownInput<f64>>(
    m: &PhiAngleModel<f64, U>,
    x: &InsState<f64>,
    u: &U,
    dt: f64,
    (i, j): (usize, usize),
) -> M15 {
    let (mut f, q_c) = m.continuous(x, u, dt).unwrap();
    let b = -f.fixed_view::<3, 3>(3 * i, 3 * j).into_owned();
    f.fixed_view_mut::<3, 3>(3 * i, 3 * j).copy_from(&b);
    discretise::<f64, 15, 30>(m.discretisation(), &f, &q_c, dt)
        .unwrap()
        .0
}

/// The low-cost model over input `u` passes the check, and with any of its non-zero F
/// blocks negated fails it: δp–δv, δv–φ, δv–δb_a, φ–δb_g, δb_g–δb_g (Gauss–Markov; the
/// accelerometer bias is a random walk, its block zero).
fn assert_flips_detected<U: StrapdownInput<f64>>(
    m: &PhiAngleModel<f64, U>,
    x: &InsState<f64>,
    u: &U,
    dt: f64,
    extra: &M15,
    what: &str,
) {
    let numerical = fd(m, x, u, dt);
    check_blocks(&transition(m, x, u, dt).unwrap(), &numerical, extra).unwrap();
    for b in [(0, 1), (1, 2), (1, 3), (2, 4), (4, 4)] {
        let r = check_blocks(&flipped(m, x, u, dt, b), &numerical, extra);
        assert!(r.is_err(), "{what}: flipping F block {b:?} went unnoticed");
    }
}

/// The negative control of the Φ tests: every non-zero block of F, negated, makes the
/// check fail (with the unmodified model passing at the same points), for both input
/// forms.
#[test]
fn flipping_any_block_of_f_is_detected() {
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    for motion in [Motion::General, Motion::RotatingY, Motion::Swing] {
        for _ in 0..4 {
            let x = state(5.0).new_tree(&mut runner).unwrap().current();
            let (u, dt) = imu(motion).new_tree(&mut runner).unwrap().current();
            for d in [
                Discretisation::FirstOrder,
                Discretisation::SecondOrder,
                Discretisation::VanLoan,
            ] {
                let m = low_cost(d);
                let extra = allowance(&m, &x, &u, dt);
                assert_flips_detected(&m, &x, &u, dt, &extra, &format!("{motion:?} {d:?} rates"));
                let inc = increments(&u, dt);
                let mi = m.with_input::<Increments>();
                assert_flips_detected(&mi, &x, &inc, dt, &extra, &format!("{motion:?} {d:?} increments"));
            }
        }
    }
    // The Earth blocks of the full model, each flipped, against the fine check.
    for _ in 0..4 {
        let x = fast_state().new_tree(&mut runner).unwrap().current();
        let (u, dt) = imu(Motion::General).new_tree(&mut runner).unwrap().current();
        let inc = increments(&u, dt);
        for m in earth_models(Discretisation::SecondOrder) {
            let extra = allowance(&m, &x, &u, dt);
            let mi = m.with_input::<Increments>();
            check_earth_blocks(&m, &transition(&m, &x, &u, dt).unwrap(), &x, &u, dt, &extra).unwrap();
            check_earth_blocks(&mi, &transition(&mi, &x, &inc, dt).unwrap(), &x, &inc, dt, &extra).unwrap();
            for b in EARTH_BLOCKS {
                // δv–δp with the Earth rate off and constant gravity holds only
                // transport terms (≈ v²/R² · Δt ≈ 1e-11); still visible.
                let r = check_earth_blocks(&m, &flipped(&m, &x, &u, dt, b), &x, &u, dt, &extra);
                assert!(
                    r.is_err(),
                    "{:?}: flipping F block {b:?} went unnoticed",
                    m.mechanization()
                );
                let r = check_earth_blocks(&mi, &flipped(&mi, &x, &inc, dt, b), &x, &inc, dt, &extra);
                assert!(
                    r.is_err(),
                    "{:?} increments: flipping F block {b:?} went unnoticed",
                    m.mechanization()
                );
            }
        }
    }
}

// ---------------------------------------------------------------- closed forms

/// A stationary INS at 100 Hz for 10 s with the Earth terms off; the error propagated
/// through the model's Φ products (mean) and its covariance step (no process noise).
struct ClosedForm {
    delta: SVector<f64, 15>,
    p: M15,
    c_bn: Matrix3<f64>,
}

fn propagate_errors(model: &PhiAngleModel<f64>, yaw: f64, delta0: SVector<f64, 15>, p0: M15) -> ClosedForm {
    let x0 = InsState::new(
        GeodeticPosition::from_degrees(52.0, -1.0, 80.0),
        Vector3::zeros(),
        estim_models::EulerAngles::new(0.0, 0.0, yaw).to_quaternion(),
    );
    let g_n = model.mechanization().gravity.gravity_n(&x0.position);
    let imu = ImuInterval::constant(ImuRates::new(
        Vector3::zeros(),
        -x0.q_bn.inverse_transform_vector(&g_n),
    ));
    let (mut x, mut delta, mut p) = (x0, delta0, p0);
    let dt = 0.01;
    for _ in 0..1000 {
        // The model's own step with its declared covariance step, without process noise.
        let step = Discrete {
            noise: M15::zeros(),
            ..model.discretise(&x, &imu, dt).unwrap()
        };
        let phi = step.transition.expect("analytic Φ");
        delta = phi * delta;
        p = step.propagate_covariance(&p, &phi);
        x = model.propagate(&x, &imu, dt).unwrap();
    }
    assert!(x.boxminus(&x0).norm() < 1e-9, "the nominal INS must stay put");
    ClosedForm {
        delta,
        p,
        c_bn: x0.c_bn(),
    }
}

/// The low-cost model with constant biases and constant gravity (WGS-84 normal gravity
/// has a north component of −8·10⁻⁹ h sin 2L m/s² above the ellipsoid, which would
/// couple the heading error into east velocity at the 1e-7 level).
fn closed_form_model(d: Discretisation) -> PhiAngleModel<f64> {
    let noise = ImuNoise::isotropic(1e-3, 1e-2, BiasModel::RandomConstant, BiasModel::RandomConstant);
    let config = StrapdownConfig {
        gravity: GravityModel::Constant(G),
        ..StrapdownConfig::default()
    };
    PhiAngleModel::new(config, ErrorModelTerms::LowCost, noise, d).unwrap()
}

#[test]
fn constant_accelerometer_bias_gives_half_b_t_squared() {
    // With δb = b − b̂ = b (truth biased, estimate not), f̂ − f = b: the INS accelerates
    // by Ĉb, so the error (truth − estimate) is δv = −Ĉ b t, δp = −½ Ĉ b t².
    let b = Vector3::new(0.05, -0.03, 0.0);
    let sigma = 0.02;
    for d in [
        Discretisation::FirstOrder,
        Discretisation::SecondOrder,
        Discretisation::VanLoan,
    ] {
        let model = closed_form_model(d);
        let mut delta0 = SVector::<f64, 15>::zeros();
        delta0
            .fixed_rows_mut::<3>(InsState::<f64>::BA.start)
            .copy_from(&b);
        let mut p0 = M15::zeros();
        p0[(9, 9)] = sigma * sigma;
        let r = propagate_errors(&model, 30.0 * DEG, delta0, p0);
        let t = 10.0;
        let dp = r.delta.fixed_rows::<3>(0).into_owned();
        let expect = -r.c_bn * b * (0.5 * t * t);
        // Horizontal: 2.5 m north-east-ish; first order integrates δp with a one-step
        // lag, an error of b t Δt / 2 = 2.5 mm.
        let tol = if d == Discretisation::FirstOrder {
            0.6 * b.norm() * t * 0.01
        } else {
            1e-9
        };
        assert!((dp - expect).norm() < tol, "{d:?}: {dp} vs {expect}");
        assert!(expect.z.abs() < 1e-15 && expect.xy().norm() > 2.9);
        assert!((r.delta.fixed_rows::<3>(3) + r.c_bn * b * t).norm() < 1e-9);
        // Covariance: P_pp = (½t²)² Ĉ e_x σ² e_xᵀ Ĉᵀ.
        let col = r.c_bn.column(0) * (0.5 * t * t * sigma);
        let p_pp = r.p.fixed_view::<3, 3>(0, 0);
        let rel = if d == Discretisation::FirstOrder {
            3e-3
        } else {
            1e-9
        };
        assert!(
            (p_pp - col * col.transpose()).amax() < rel * col.norm_squared(),
            "{d:?}: {p_pp}"
        );
    }
}

#[test]
fn constant_z_gyro_bias_gives_heading_error_b_t() {
    // φ̇ = −Ĉ δb_g: a z-gyro bias b makes the estimated heading run ahead by b t, so
    // φ_D = −b t; level, f^n ∥ down, so no velocity error follows.
    let b = 0.2 * DEG;
    for d in [
        Discretisation::FirstOrder,
        Discretisation::SecondOrder,
        Discretisation::VanLoan,
    ] {
        let model = closed_form_model(d);
        let mut delta0 = SVector::<f64, 15>::zeros();
        delta0[14] = b;
        let mut p0 = M15::zeros();
        p0[(14, 14)] = b * b;
        let r = propagate_errors(&model, -70.0 * DEG, delta0, p0);
        let t = 10.0;
        let phi = r.delta.fixed_rows::<3>(6).into_owned();
        assert!(
            (phi - Vector3::new(0.0, 0.0, -b * t)).norm() < 1e-12 * b * t,
            "{d:?}: {phi}"
        );
        assert!(
            r.delta.fixed_rows::<6>(0).norm() < 1e-12,
            "{d:?}: no position or velocity error"
        );
        assert!((r.p[(8, 8)] - (b * t).powi(2)).abs() < 1e-12 * (b * t).powi(2));
        assert!((r.p[(8, 14)] + b * b * t).abs() < 1e-12 * b * b * t);
    }
}

#[test]
fn horizontal_gyro_bias_gives_a_cubic_position_error() {
    // Level, heading north, x-gyro bias b: φ_N = −b t, δv̇ = −f^n × φ with
    // f^n = (0, 0, −g): δv_E = −½ g b t², δp_E = −⅙ g b t³ (the Schuler loop is off).
    let b = 1e-4;
    let model = closed_form_model(Discretisation::VanLoan);
    let mut delta0 = SVector::<f64, 15>::zeros();
    delta0[12] = b;
    let r = propagate_errors(&model, 0.0, delta0, M15::zeros());
    let t = 10.0;
    let g = G;
    assert!((r.delta[6] + b * t).abs() < 1e-12);
    assert!((r.delta[4] + 0.5 * g * b * t * t).abs() < 1e-9, "{}", r.delta[4]);
    assert!(
        (r.delta[1] + g * b * t.powi(3) / 6.0).abs() < 1e-9,
        "{}",
        r.delta[1]
    );
}

// ---------------------------------------------------------------- discretisation

/// F and Q_c of the full model on a rotating, accelerating IMU with every noise on.
fn f_and_q() -> (M15, M15) {
    let x = InsState {
        position: GeodeticPosition::new(0.9, 0.1, 200.0),
        v_n: Vector3::new(3.0, -1.0, 0.2),
        q_bn: exp_so3(&Vector3::new(0.3, -0.5, 2.0)).into(),
        b_a: Vector3::new(0.01, 0.02, -0.03),
        b_g: Vector3::new(1e-3, -2e-3, 5e-4),
    };
    let u = ImuInterval::constant(ImuRates::new(
        Vector3::new(0.2, 1.5, -0.3),
        Vector3::new(1.0, -2.0, -9.0),
    ));
    full(Discretisation::VanLoan).continuous(&x, &u, 0.01).unwrap()
}

fn disc(d: Discretisation, f: &M15, q: &M15, dt: f64) -> (M15, M15) {
    discretise::<f64, 15, 30>(d, f, q, dt).unwrap()
}

#[test]
fn van_loan_and_series_agree_for_small_dt_with_the_expected_orders() {
    let (f, q) = f_and_q();
    let err = |d, dt: f64| {
        let (phi_s, q_s) = disc(d, &f, &q, dt);
        let (phi_e, q_e) = disc(Discretisation::VanLoan, &f, &q, dt);
        ((phi_s - phi_e).amax(), (q_s - q_e).amax())
    };
    // Small Δt: all three agree.
    let (e1, q1) = err(Discretisation::FirstOrder, 1e-3);
    let (e2, q2) = err(Discretisation::SecondOrder, 1e-3);
    let (_, q_e) = disc(Discretisation::VanLoan, &f, &q, 1e-3);
    let (q1, q2) = (q1 / q_e.amax(), q2 / q_e.amax());
    assert!(e1 < 1e-4 && q1 < 1e-2, "{e1} {q1}");
    assert!(e2 < 1e-7 && q2 < 1e-4, "{e2} {q2}");
    // Doubling Δt: first-order Φ and Q_d errors grow ×4 (O(Δt²)), second-order ×8
    // (O(Δt³)) — the leading terms ½F²Δt², ½(FQ + QFᵀ)Δt², ⅙F³Δt³ and
    // (1/12)(2FQFᵀ − F²Q − QF²ᵀ)Δt³ (trapezoidal minus exact).
    for dt in [2e-3, 5e-3] {
        for (d, order) in [
            (Discretisation::FirstOrder, 4.0),
            (Discretisation::SecondOrder, 8.0),
        ] {
            let (ea, qa) = err(d, dt);
            let (eb, qb) = err(d, 2.0 * dt);
            let (rp, rq) = (eb / ea, qb / qa);
            assert!(
                (rp / order - 1.0).abs() < 0.15 && (rq / order - 1.0).abs() < 0.15,
                "{d:?} at {dt}: Φ ×{rp}, Q_d ×{rq}"
            );
        }
    }
}

/// A standard normal vector from a seeded generator.
fn normals(rng: &mut rand_chacha::ChaCha8Rng) -> SVector<f64, 15> {
    use rand_distr::{Distribution, StandardNormal};
    SVector::from_fn(|_, _| StandardNormal.sample(rng))
}

#[test]
fn q_d_matches_a_monte_carlo_of_the_continuous_noise() {
    use rand::SeedableRng;
    // Euler–Maruyama on dδ = F δ dt + L dW (L Lᵀ = Q_c) with 100 substeps per step,
    // 3000 seeded runs from δ = 0; the sample covariance S against Van Loan's Q_d.
    let (f, q) = f_and_q();
    let dt = 0.02;
    let (_, q_d) = disc(Discretisation::VanLoan, &f, &q, dt);
    let eig = q.symmetric_eigen();
    let l = eig.eigenvectors * M15::from_diagonal(&eig.eigenvalues.map(|v| v.max(0.0).sqrt()));
    let (runs, substeps) = (3000usize, 100usize);
    let h = dt / substeps as f64;
    let (a, b) = (M15::identity() + f * h, l * h.sqrt());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20_240_611);
    let mut samples = Vec::with_capacity(runs);
    for _ in 0..runs {
        let mut d = SVector::<f64, 15>::zeros();
        for _ in 0..substeps {
            d = a * d + b * normals(&mut rng);
        }
        samples.push(d);
    }
    // Whitened with Q_d's Cholesky factor, the samples are N(0, I) if Q_d is right:
    // W = L⁻¹ S L⁻ᵀ has entries with standard deviation √((1 + δ_ij)/n) about δ_ij, and
    // n·tr(W) ~ χ²(15 n).
    let check = |q_d: &M15| -> Result<(), String> {
        let chol = q_d.cholesky().ok_or("Q_d not positive definite")?;
        let mut w = M15::zeros();
        for d in &samples {
            let z = chol.l().solve_lower_triangular(d).ok_or("singular factor")?;
            w += z * z.transpose();
        }
        let n = runs as f64;
        w /= n;
        for i in 0..15 {
            for j in 0..15 {
                let expect = if i == j { 1.0 } else { 0.0 };
                let sd = ((1.0 + expect) / n).sqrt();
                if (w[(i, j)] - expect).abs() > 5.0 * sd {
                    return Err(format!("W[{i},{j}] = {} (±{sd})", w[(i, j)]));
                }
            }
        }
        let bounds = estim_core::ChiSquareBounds::new(0.999, 15, runs).map_err(|e| e.to_string())?;
        if !bounds.contains(w.trace()) {
            return Err(format!(
                "trace {} outside [{}, {}]",
                w.trace(),
                bounds.lower,
                bounds.upper
            ));
        }
        Ok(())
    };
    check(&q_d).unwrap();
    // The test has the power to see a 10 % error in the noise density.
    assert!(check(&(q_d * 1.1)).is_err());
    // And the second-order (trapezoidal) Q_d's δp block, qΔt³/2 instead of qΔt³/3, is
    // a third-order term beyond its accuracy — visible at this Δt.
    let (_, q_2) = disc(Discretisation::SecondOrder, &f, &q, dt);
    assert!(check(&q_2).is_err());
}

// ---------------------------------------------------------------- covariance step

fn spd() -> impl Strategy<Value = M15> {
    (
        prop::collection::vec(-1.0..1.0f64, 225),
        prop::collection::vec(-3.0..1.0f64, 15),
    )
        .prop_map(|(a, s)| {
            // Scales from 1e-3 to 10 per state, like an INS covariance.
            let scale = M15::from_diagonal(&SVector::<f64, 15>::from_iterator(
                s.into_iter().map(|e| 10f64.powf(e)),
            ));
            let a = M15::from_column_slice(&a);
            let p = scale * (a * a.transpose() + M15::identity() * 1e-3) * scale;
            (p + p.transpose()) * 0.5
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn structured_covariance_step_equals_the_dense_one(
        p in spd(),
        x in state(50.0),
        (u, dt) in prop_oneof![imu(Motion::General), imu(Motion::RotatingY), imu(Motion::Swing)],
        which in 0..6usize,
    ) {
        let d = [Discretisation::FirstOrder, Discretisation::SecondOrder, Discretisation::VanLoan][which % 3];
        let m = if which < 3 { low_cost(d) } else { full(d) };
        let (phi, q_d) = m.discrete(&x, &u, dt).unwrap();
        let dense = dense_covariance_step(&p, &phi, &q_d);
        // The covariance step the model declares to the engines: the low-cost kernel
        // for the low-cost terms, the structured step otherwise.
        let declared = m.discretise(&x, &u, dt).unwrap().propagate_covariance(&p, &phi);
        let structured = structured_covariance_step(&p, &phi, &q_d);
        if which < 3 {
            prop_assert_eq!(declared, low_cost_covariance_step(&p, &phi, &q_d));
        } else {
            prop_assert_eq!(declared, structured);
        }
        // The 15-state Φ takes the partitioned path (bias rows diagonal).
        prop_assert_eq!(Some(structured), partitioned_covariance_step::<f64, 15, 9, 6>(&p, &phi, &q_d));
        let blocks = block_covariance_step(&p, &phi, &q_d);
        for y in [declared, structured, blocks] {
            // 1e-12 relative to the largest entry (a covariance's scale), and exactly
            // symmetric (the dense product is symmetric only to rounding).
            prop_assert!((y - dense).amax() <= 1e-12 * dense.amax(), "{}", (y - dense).amax() / dense.amax());
            prop_assert_eq!(y, y.transpose());
        }
        let cost = covariance_step_cost(&phi);
        prop_assert_eq!(cost.partitioned_flops, Some(cost.structured_flops));
        prop_assert!((cost.structured_flops as f64) < 0.52 * cost.dense_flops as f64, "{cost:?}");
        let bound = if which < 3 { 0.25 } else { 0.45 };
        prop_assert!((cost.block_flops as f64) < bound * cost.dense_flops as f64, "{cost:?}");
    }
}
