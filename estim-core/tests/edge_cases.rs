//! Cases the rest of the suite does not reach, each pinning a behaviour a mutant of the
//! engines could otherwise change unnoticed: the conditional variance of a precise
//! measurement kept by both covariance forms, the relative
//! symmetry tolerance on noise and covariance matrices, dt = 0, a known state (P = 0),
//! the UKF's iterated manifold mean, and `set_belief`.

mod common;

use estim_core::lie::{GlobalSo3, LieGroup};
use estim_core::{
    AnyEngine, Belief, CovarianceForm, Discrete, Ekf, EkfConfig, EngineConfig, Estimator, FilterError,
    Manifold, MeasurementModel, ModelError, NoGate, ProcessModel, Ukf, UkfConfig,
};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector1, Vector2, Vector3};

/// Random walk with a fixed, caller-chosen Q_d (Φ = I).
struct FixedNoise<const N: usize>(SMatrix<f64, N, N>);

impl<const N: usize> ProcessModel<f64, N> for FixedNoise<N> {
    type State = SVector<f64, N>;
    type Input = ();
    fn propagate(&self, x: &SVector<f64, N>, _: &(), _: f64) -> Result<SVector<f64, N>, ModelError> {
        Ok(*x)
    }
    fn discretise(&self, _: &SVector<f64, N>, _: &(), dt: f64) -> Result<Discrete<f64, N>, ModelError> {
        Ok(Discrete::analytic(SMatrix::identity(), self.0 * dt))
    }
}

/// The first component observed.
struct First<const N: usize>(f64);

impl<const N: usize> MeasurementModel<f64, N, 1> for First<N> {
    type State = SVector<f64, N>;
    type Measurement = Vector1<f64>;
    type Context = ();
    fn predict(&self, x: &SVector<f64, N>, _: &()) -> Result<Vector1<f64>, ModelError> {
        Ok(Vector1::new(x[0]))
    }
    fn noise(&self, _: &SVector<f64, N>, _: &()) -> Result<SMatrix<f64, 1, 1>, ModelError> {
        Ok(SMatrix::<f64, 1, 1>::new(self.0))
    }
    fn jacobian(&self, _: &SVector<f64, N>, _: &()) -> Result<SMatrix<f64, 1, N>, ModelError> {
        let mut h = SMatrix::<f64, 1, N>::zeros();
        h[0] = 1.0;
        Ok(h)
    }
}

/// A very precise measurement of one of two strongly correlated, very uncertain states
/// (R ≪ H P Hᵀ; Bierman 1977, §V.3; Grewal & Andrews 2008, §6.4). The variance left in
/// the other state is a small difference of huge numbers. The engine forms either
/// covariance form on the upper triangle and mirrors it, and both keep that variance to
/// 1e-6; the standard form evaluated on the whole `(I − K H) P` and then averaged with
/// its transpose lost it (35 % off, or a covariance the engine refused).
#[test]
fn both_covariance_forms_keep_the_conditional_variance_of_a_precise_measurement() {
    let (sigma, r, one_minus_rho, n) = (1e6f64, 1e-10, 1e-9, 20);
    let rho = 1.0 - one_minus_rho;
    let p0 = Matrix2::new(1.0, rho, rho, 1.0) * (sigma * sigma);
    // Exact posterior variance of state 1 after n measurements of state 0:
    // p₁₁ = σ² (σ²(1 − ρ²) + r/n) / (σ² + r/n), with 1 − ρ² formed without cancellation.
    let s2 = sigma * sigma;
    let rn = r / n as f64;
    let exact = s2 * (s2 * one_minus_rho * (1.0 + rho) + rn) / (s2 + rn);
    let run = |form: CovarianceForm| -> Result<f64, FilterError> {
        let config = EkfConfig {
            covariance_form: form,
            ..EkfConfig::default()
        };
        let mut ekf = Ekf::with_config(Vector2::zeros(), p0, config)?;
        for k in 0..n {
            ekf.update(&First::<2>(r), &Vector1::new(0.1 * k as f64), &(), &mut NoGate)?;
        }
        Ok(ekf.covariance()[(1, 1)])
    };
    for form in [CovarianceForm::Joseph, CovarianceForm::Standard] {
        let p11 = run(form).unwrap();
        assert!(
            (p11 / exact - 1.0).abs() < 1e-6,
            "{form:?}: {p11} vs exact {exact}"
        );
    }
}

/// Q_d and R are checked for symmetry relative to their own scale: a tiny noise matrix
/// with a large relative asymmetry is refused, a huge one with a negligible relative
/// asymmetry is accepted.
#[test]
fn noise_symmetry_is_judged_relative_to_the_matrix_scale() {
    let x0 = Vector2::new(0.0, 0.0);
    let mut ekf = Ekf::new(x0, Matrix2::identity()).unwrap();
    let tiny = Matrix2::new(1.0, 0.5, 0.5 + 1e-4, 1.0) * 1e-12;
    assert!(matches!(
        ekf.predict(&FixedNoise(tiny), &(), 1.0),
        Err(FilterError::NotSymmetric { what: "Q_d", .. })
    ));
    let huge = Matrix2::new(1.0, 0.5, 0.5 * (1.0 + 1e-13), 1.0) * 1e12;
    ekf.predict(&FixedNoise(huge), &(), 1.0).unwrap();
    // The same rule for P: a prior of 1e10 with a 1e-13 relative asymmetry is valid.
    let p = Matrix2::new(1.0, 0.5, 0.5 * (1.0 + 1e-13), 1.0) * 1e10;
    Belief::new(x0, p).unwrap();
    assert!(matches!(
        Belief::new(x0, Matrix2::new(1.0, 0.5, 0.6, 1.0)),
        Err(FilterError::NotSymmetric { what: "P", .. })
    ));
}

/// dt = 0 is a legal step that changes nothing; P = 0 is a legal (known) state that
/// every engine runs: an update then moves nothing, and a predict adds Q_d.
#[test]
fn zero_step_and_known_state() {
    let x0 = Vector2::new(1.0, -2.0);
    let q = Matrix2::new(0.2, 0.05, 0.05, 0.1);
    for config in [EngineConfig::ekf(), EngineConfig::iekf(), EngineConfig::ukf()] {
        let name = config.name();
        let mut e = AnyEngine::new(config, x0, Matrix2::zeros()).unwrap();
        let o = e
            .update(&First::<2>(0.5), &Vector1::new(3.0), &(), &mut NoGate)
            .unwrap();
        assert!(o.applied());
        assert_eq!(e.state(), &x0, "{name}: a known state moved");
        assert_eq!(e.covariance(), &Matrix2::zeros(), "{name}");
        e.predict(&FixedNoise(q), &(), 0.0).unwrap();
        assert_eq!(e.state(), &x0, "{name}");
        assert_eq!(e.covariance(), &Matrix2::zeros(), "{name}: dt = 0 added noise");
        e.predict(&FixedNoise(q), &(), 2.0).unwrap();
        assert!((e.covariance() - q * 2.0).amax() < 1e-15, "{name}");
    }
}

/// `set_belief` replaces the belief, on every engine.
#[test]
fn set_belief_replaces_the_belief() {
    let b = Belief::new(Vector2::new(4.0, 5.0), Matrix2::new(2.0, 0.1, 0.1, 3.0)).unwrap();
    for config in [EngineConfig::ekf(), EngineConfig::iekf(), EngineConfig::ukf()] {
        let mut e = AnyEngine::new(config, Vector2::zeros(), Matrix2::identity()).unwrap();
        e.set_belief(b.clone());
        assert_eq!(e.belief(), &b, "{}", config.name());
    }
    let mut ukf = Ukf::new(Vector2::zeros(), Matrix2::identity()).unwrap();
    ukf.set_belief(b.clone());
    assert_eq!(ukf.belief(), &b);
}

/// Attitude driven by a state-dependent rotation, `R ← Exp(k (R e₃) × e₁ ⋯)`-style:
/// non-linear enough that the sigma points of a wide belief come out asymmetric on
/// SO(3), so their mean needs several Gauss–Newton iterations.
struct Twist;

impl ProcessModel<f64, 3> for Twist {
    type State = GlobalSo3<f64>;
    type Input = ();
    fn propagate(&self, x: &GlobalSo3<f64>, _: &(), dt: f64) -> Result<GlobalSo3<f64>, ModelError> {
        let up = x.rotation_matrix() * Vector3::z();
        let w = Vector3::new(2.0 * up.x * up.y, up.x + 1.5 * up.z, 3.0 * up.y) * dt;
        Ok(GlobalSo3::exp(&w).compose(x))
    }
    fn discretise(&self, _: &GlobalSo3<f64>, _: &(), dt: f64) -> Result<Discrete<f64, 3>, ModelError> {
        Ok(Discrete::numerical(Matrix3::identity() * 1e-6 * dt))
    }
}

/// The UKF's predicted mean is the fixed point of the manifold mean,
/// `Σ wᵢ (Yᵢ ⊟ ȳ) = 0`, to its tolerance (relative to the sigma-point spread
/// `max ‖Yᵢ ⊟ ȳ‖`) — which a single iteration does not reach.
#[test]
fn ukf_mean_is_the_fixed_point_of_the_manifold_mean() {
    let x0 = GlobalSo3::exp(&Vector3::new(0.4, -1.0, 0.7));
    let p0 = Matrix3::new(0.5, 0.1, 0.0, 0.1, 0.4, -0.05, 0.0, -0.05, 0.6);
    let residual = |config: UkfConfig<f64>| {
        let mut ukf = Ukf::with_config(x0, p0, config).unwrap();
        let w = *ukf.weights();
        ukf.predict(&Twist, &(), 1.0).unwrap();
        let mean = *ukf.state();
        // Re-draw the sigma points of the prior and propagate them independently.
        let l = p0.cholesky().unwrap().unpack() * w.c.sqrt();
        let y0 = Twist.propagate(&x0, &(), 1.0).unwrap();
        let mut d = y0.boxminus(&mean) * w.mean0;
        let mut spread = y0.boxminus(&mean).norm();
        for j in 0..3 {
            let col: Vector3<f64> = l.column(j).into_owned();
            let yp = Twist.propagate(&x0.boxplus(&col), &(), 1.0).unwrap();
            let ym = Twist.propagate(&x0.boxplus(&(-col)), &(), 1.0).unwrap();
            d += (yp.boxminus(&mean) + ym.boxminus(&mean)) * w.other;
            spread = spread
                .max(yp.boxminus(&mean).norm())
                .max(ym.boxminus(&mean).norm());
        }
        (d.norm(), spread)
    };
    let config = UkfConfig::default();
    let (converged, spread) = residual(config);
    let (one_step, _) = residual(UkfConfig {
        mean_max_iterations: 1,
        ..config
    });
    let bound = config.mean_relative_tolerance * spread * (1.0 + 1e-6);
    assert!(converged <= bound, "converged residual {converged:e} > {bound:e}");
    assert!(
        one_step > 1e-4,
        "one iteration already converged ({one_step:e}): the test is not asymmetric enough"
    );
}
