//! The low-cost fast path equals the generic dense path to rounding: Φ and Q_d built
//! block by block against [`discretise`] of the 15×15 F and Q_c, and the block-sparse
//! covariance step against the dense `Φ P Φᵀ + Q_d`, over random states, IMU inputs,
//! noise models and step lengths; a Φ outside the low-cost pattern falls back to the
//! structured step.

use estim_core::{Estimator, ProcessModel};
use estim_models::error_model::{
    dense_covariance_step, discretise, low_cost_covariance_step, structured_covariance_step, BiasModel,
    Discretisation, ErrorModelTerms, ImuNoise, PhiAngleModel,
};
use estim_models::{GeodeticPosition, ImuIncrements, ImuInterval, ImuRates, InsState, StrapdownConfig};
use nalgebra::{SMatrix, UnitQuaternion, Vector3};
use proptest::prelude::*;

type M15 = SMatrix<f64, 15, 15>;

/// Entrywise agreement to `rel` of the entry, with a floor of `rel` times the geometric
/// mean of the two diagonal entries (the scale of a covariance entry).
fn assert_close(a: &M15, b: &M15, rel: f64, what: &str) -> Result<(), TestCaseError> {
    for i in 0..15 {
        for j in 0..15 {
            let scale = (b[(i, i)].abs() * b[(j, j)].abs()).sqrt().max(b[(i, j)].abs());
            let tol = rel * scale + 1e-300;
            prop_assert!(
                (a[(i, j)] - b[(i, j)]).abs() <= tol,
                "{what}[({i}, {j})]: fast {:e} dense {:e}",
                a[(i, j)],
                b[(i, j)]
            );
        }
    }
    Ok(())
}

fn vec3(range: f64) -> impl Strategy<Value = Vector3<f64>> {
    prop::array::uniform3(-range..range).prop_map(Vector3::from)
}

fn bias_model(scale: f64) -> impl Strategy<Value = BiasModel<f64>> {
    prop_oneof![
        Just(BiasModel::RandomConstant),
        prop::array::uniform3(0.0..scale).prop_map(|d| BiasModel::RandomWalk {
            density: Vector3::from(d)
        }),
        (
            prop::array::uniform3(0.0..scale),
            prop::array::uniform3(1.0..1000.0)
        )
            .prop_map(|(s, t)| {
                BiasModel::GaussMarkov {
                    sigma: Vector3::from(s),
                    tau: Vector3::from(t),
                }
            }),
    ]
}

fn noise() -> impl Strategy<Value = ImuNoise<f64>> {
    (
        prop::array::uniform3(0.0..1e-2),
        prop::array::uniform3(0.0..1e-1),
        bias_model(1e-3),
        bias_model(1e-2),
    )
        .prop_map(|(g, a, gb, ab)| ImuNoise {
            gyro_arw: Vector3::from(g),
            accel_vrw: Vector3::from(a),
            gyro_bias: gb,
            accel_bias: ab,
        })
}

fn state() -> impl Strategy<Value = InsState<f64>> {
    (
        -1.3..1.3f64,
        -3.0..3.0f64,
        -100.0..3000.0f64,
        vec3(5.0),
        vec3(3.0),
        vec3(0.5),
        vec3(0.05),
    )
        .prop_map(|(lat, lon, h, v, att, ba, bg)| {
            let mut x = InsState::new(
                GeodeticPosition::new(lat, lon, h),
                v,
                UnitQuaternion::from_scaled_axis(att),
            );
            x.b_a = ba;
            x.b_g = bg;
            x
        })
}

fn interval() -> impl Strategy<Value = ImuInterval<f64>> {
    (vec3(8.0), vec3(30.0), vec3(8.0), vec3(30.0))
        .prop_map(|(w0, f0, w1, f1)| ImuInterval::new(ImuRates::new(w0, f0), ImuRates::new(w1, f1)))
}

/// A random covariance: `L Lᵀ` with scales spanning the INS states' units.
fn covariance() -> impl Strategy<Value = M15> {
    prop::collection::vec(-1.0..1.0f64, 225).prop_map(|v| {
        let scale = [
            1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 0.02, 0.02, 0.05, 0.05, 0.05, 0.05, 3e-3, 3e-3, 3e-3,
        ];
        let l = M15::from_fn(|i, j| if j <= i { v[i * 15 + j] * scale[i] } else { 0.0 });
        l * l.transpose() + M15::from_diagonal(&nalgebra::SVector::from(scale).map(|s| 1e-6 * s * s))
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The block-wise Φ and Q_d (first and second order) against `discretise` of the
    /// dense F and Q_c, rate samples and increments.
    #[test]
    fn block_phi_and_q_match_dense(
        x in state(), u in interval(), noise in noise(), dt in 1e-4..0.1f64,
    ) {
        let base = PhiAngleModel::low_cost(noise).unwrap();
        for method in [Discretisation::FirstOrder, Discretisation::SecondOrder] {
            let m = base.with_discretisation(method);
            let (phi, q) = m.discrete(&x, &u, dt).unwrap();
            let (f, q_c) = m.continuous(&x, &u, dt).unwrap();
            let (phi_d, q_d) = discretise::<f64, 15, 30>(method, &f, &q_c, dt).unwrap();
            assert_close(&phi, &phi_d, 1e-13, "Φ")?;
            assert_close(&q, &q_d, 1e-12, "Q_d")?;
            prop_assert_eq!(q, q.transpose());
            // The structural zeros are exact.
            for (a, b) in phi.iter().zip(phi_d.iter()) {
                prop_assert_eq!(*a == 0.0, *b == 0.0);
            }
            let inc = ImuIncrements::from_interval(&u, dt);
            let mi = m.with_input::<ImuIncrements<f64>>();
            let (phi, q) = mi.discrete(&x, &inc, dt).unwrap();
            let (f, q_c) = mi.continuous(&x, &inc, dt).unwrap();
            let (phi_d, q_d) = discretise::<f64, 15, 30>(method, &f, &q_c, dt).unwrap();
            assert_close(&phi, &phi_d, 1e-13, "Φ (increments)")?;
            assert_close(&q, &q_d, 1e-12, "Q_d (increments)")?;
        }
    }

    /// The block-sparse covariance step against the dense product, for the Φ of every
    /// discretisation (Van Loan's has the pattern too), and the whole EKF predict
    /// against one with the dense F, Φ, Q_d and covariance step.
    #[test]
    fn block_covariance_step_matches_dense(
        x in state(), u in interval(), noise in noise(), dt in 1e-4..0.1f64, p in covariance(),
    ) {
        let base = PhiAngleModel::low_cost(noise).unwrap();
        for method in [Discretisation::FirstOrder, Discretisation::SecondOrder, Discretisation::VanLoan] {
            let (phi, q) = base.with_discretisation(method).discrete(&x, &u, dt).unwrap();
            let fast = low_cost_covariance_step(&p, &phi, &q);
            let dense = dense_covariance_step(&p, &phi, &q);
            assert_close(&fast, &dense, 1e-12, "Φ P Φᵀ + Q_d")?;
            prop_assert_eq!(fast, fast.transpose());
        }
        let m = base;
        let step = m.discretise(&x, &u, dt).unwrap();
        let phi = step.transition.unwrap();
        assert_close(&step.propagate_covariance(&p, &phi), &dense_covariance_step(&p, &phi, &step.noise), 1e-12, "declared step")?;
        let mut fast = estim_core::Ekf::new(x, p).unwrap();
        fast.predict(&m, &u, dt).unwrap();
        let (f, q_c) = m.continuous(&x, &u, dt).unwrap();
        let (phi_d, q_d) = discretise::<f64, 15, 30>(m.discretisation(), &f, &q_c, dt).unwrap();
        let p_dense = dense_covariance_step(&p, &phi_d, &q_d);
        let p_dense = (p_dense + p_dense.transpose()) * 0.5;
        assert_close(fast.covariance(), &p_dense, 1e-12, "EKF predict")?;
        prop_assert_eq!(fast.state(), &m.propagate(&x, &u, dt).unwrap());
    }

    /// The fused step (no Φ or Q_d formed) against the dense product of `discrete`'s Φ
    /// and Q_d, and its state against `propagate`'s to the bit, first and second order,
    /// rate samples and increments, the Earth terms off (shared increments) and on;
    /// Van Loan and the full terms have none.
    #[test]
    fn fused_step_matches_dense(
        x in state(), u in interval(), noise in noise(), dt in 1e-4..0.1f64, p in covariance(),
    ) {
        let earth = PhiAngleModel::new(
            StrapdownConfig::full(estim_models::GravityModel::Wgs84),
            ErrorModelTerms::LowCost,
            noise,
            Discretisation::SecondOrder,
        )
        .unwrap();
        let base = PhiAngleModel::low_cost(noise).unwrap();
        for (m, what) in [
            (base.with_discretisation(Discretisation::FirstOrder), "first order"),
            (base, "second order"),
            (earth, "Earth terms on"),
        ] {
            let (phi, q) = m.discrete(&x, &u, dt).unwrap();
            let mut fused = M15::repeat(f64::NAN);
            let next = m.fused_step(&x, &u, dt, &p, &mut fused).unwrap();
            prop_assert_eq!(next, Some(m.propagate(&x, &u, dt).unwrap()), "{}", what);
            assert_close(&fused, &dense_covariance_step(&p, &phi, &q), 1e-12, what)?;
            prop_assert_eq!(fused, fused.transpose());
            let inc = ImuIncrements::from_interval(&u, dt);
            let mi = m.with_input::<ImuIncrements<f64>>();
            let (phi, q) = mi.discrete(&x, &inc, dt).unwrap();
            let mut fused = M15::repeat(f64::NAN);
            let next = mi.fused_step(&x, &inc, dt, &p, &mut fused).unwrap();
            prop_assert_eq!(next, Some(mi.propagate(&x, &inc, dt).unwrap()), "{} (increments)", what);
            assert_close(&fused, &dense_covariance_step(&p, &phi, &q), 1e-12, what)?;
        }
        let van_loan = base.with_discretisation(Discretisation::VanLoan);
        let mut out = M15::zeros();
        prop_assert!(van_loan.fused_step(&x, &u, dt, &p, &mut out).unwrap().is_none());
        let full = PhiAngleModel::full(estim_models::GravityModel::Wgs84, noise).unwrap();
        prop_assert!(full.fused_step(&x, &u, dt, &p, &mut out).unwrap().is_none());
        prop_assert_eq!(out, M15::zeros());
    }

    /// A Φ outside the pattern (a random dense one, or the low-cost one with one
    /// structural zero disturbed) takes the structured step, still equal to dense.
    #[test]
    fn other_transitions_fall_back(
        p in covariance(), entries in prop::collection::vec(-0.1..0.1f64, 225), r in 0usize..15, c in 0usize..15,
    ) {
        let dense_phi = M15::identity() + M15::from_column_slice(&entries);
        let q = M15::from_diagonal_element(1e-4);
        let fast = low_cost_covariance_step(&p, &dense_phi, &q);
        prop_assert_eq!(fast, structured_covariance_step(&p, &dense_phi, &q));
        let mut phi = M15::identity();
        phi[(r, c)] += 0.25;
        let fast = low_cost_covariance_step(&p, &phi, &q);
        assert_close(&fast, &dense_covariance_step(&p, &phi, &q), 1e-12, "perturbed Φ")?;
    }
}

/// Records whether each predict reported Φ.
struct Transitions {
    wants: bool,
    reported: Vec<bool>,
}

impl estim_core::Observer<f64, InsState<f64>, 15> for Transitions {
    fn wants_transition(&self) -> bool {
        self.wants
    }
    fn on_predict(&mut self, r: &estim_core::PredictRecord<'_, f64, InsState<f64>, 15>) {
        self.reported.push(r.transition.is_some());
    }
}

/// The EKF takes the fused step only for an observer that does not want Φ, and both
/// paths give the same belief; a failing fused step leaves the belief unchanged.
#[test]
fn ekf_takes_the_fused_step_only_without_a_transition_observer() {
    let noise = ImuNoise::isotropic(1e-3, 1e-2, BiasModel::RandomConstant, BiasModel::RandomConstant);
    let m = PhiAngleModel::low_cost(noise).unwrap();
    let mut x = InsState::new(
        GeodeticPosition::from_degrees(52.0, 0.0, 0.0),
        Vector3::new(0.3, -0.1, 0.0),
        UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7),
    );
    x.b_g = Vector3::new(1e-3, -2e-3, 5e-4);
    let u = ImuInterval::new(
        ImuRates::new(Vector3::new(0.1, 0.6, 0.0), Vector3::new(0.5, 0.2, -9.8)),
        ImuRates::new(Vector3::new(0.2, 0.5, 0.1), Vector3::new(0.4, 0.3, -9.7)),
    );
    let p0 = M15::from_fn(|i, j| if i == j { 1e-2 } else { 1e-4 });
    let run = |wants: bool| {
        let mut ekf = estim_core::Ekf::new(x, p0).unwrap().with_observer(Transitions {
            wants,
            reported: Vec::new(),
        });
        for _ in 0..50 {
            ekf.predict(&m, &u, 0.01).unwrap();
        }
        ekf
    };
    let (fused, formed) = (run(false), run(true));
    assert!(fused.observer().reported.iter().all(|&r| !r));
    assert!(formed.observer().reported.iter().all(|&r| r));
    assert_eq!(fused.state(), formed.state());
    let scale = formed.covariance().amax();
    assert!((fused.covariance() - formed.covariance()).amax() <= 1e-12 * scale);

    let mut bad = run(false);
    let before = bad.belief().clone();
    let broken = ImuInterval::constant(ImuRates::new(Vector3::new(f64::NAN, 0.0, 0.0), Vector3::zeros()));
    assert!(bad.predict(&m, &broken, 0.01).is_err());
    assert_eq!(bad.belief(), &before);
}

/// f32 runs the same path (no f64-only code in it).
#[test]
fn runs_in_f32() {
    let noise = ImuNoise::isotropic(
        1e-3f32,
        1e-2,
        BiasModel::GaussMarkov {
            sigma: Vector3::repeat(1e-3),
            tau: Vector3::repeat(100.0),
        },
        BiasModel::RandomWalk {
            density: Vector3::repeat(1e-4),
        },
    );
    let m = PhiAngleModel::low_cost(noise).unwrap();
    let x = InsState::new(
        GeodeticPosition::new(0.9f32, 0.1, 50.0),
        Vector3::new(1.0, 0.5, 0.0),
        UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
    );
    let u = ImuInterval::constant(ImuRates::new(
        Vector3::new(0.1, 0.6, 0.0),
        Vector3::new(0.5, 0.2, -9.8),
    ));
    let (phi, q) = m.discrete(&x, &u, 0.01).unwrap();
    let (f, q_c) = m.continuous(&x, &u, 0.01).unwrap();
    let (phi_d, q_d) = discretise::<f32, 15, 30>(Discretisation::SecondOrder, &f, &q_c, 0.01).unwrap();
    assert!((phi - phi_d).amax() < 1e-6);
    assert!((q - q_d).amax() <= 1e-5 * q_d.amax());
    let p = SMatrix::<f32, 15, 15>::identity() * 1e-2;
    let y = low_cost_covariance_step(&p, &phi, &q);
    assert!((y - dense_covariance_step(&p, &phi, &q)).amax() < 1e-6);
}

/// Bad input is refused as on the dense path, not a panic.
#[test]
fn refuses_bad_input() {
    let noise = ImuNoise::isotropic(1e-3, 1e-2, BiasModel::RandomConstant, BiasModel::RandomConstant);
    let m = PhiAngleModel::low_cost(noise).unwrap();
    let x = InsState::new(
        GeodeticPosition::new(0.9, 0.1, 50.0),
        Vector3::zeros(),
        UnitQuaternion::identity(),
    );
    let u = ImuInterval::constant(ImuRates::new(Vector3::zeros(), Vector3::new(0.0, 0.0, -9.8)));
    for dt in [0.0, -0.01, f64::NAN, f64::INFINITY] {
        assert!(m.discrete(&x, &u, dt).is_err(), "dt {dt}");
    }
    let bad = ImuInterval::constant(ImuRates::new(Vector3::new(f64::NAN, 0.0, 0.0), Vector3::zeros()));
    assert!(m.discrete(&x, &bad, 0.01).is_err());
}
