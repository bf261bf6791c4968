//! Errors as values: every bad input gives a typed `FilterError` and leaves the belief
//! (state and covariance) exactly as it was — for the EKF, the iterated EKF and the UKF.
//!
//! Model: 1-D constant velocity, state `[position m, velocity m/s]`, Δt = 1 s, with a
//! switchable fault in the process model and in a 2-D (position, velocity) sensor.

use estim_core::{
    AnyEngine, Belief, ChiSquareGate, Discrete, Ekf, EkfConfig, EngineConfig, Estimator, FilterError, Gate,
    GateDecision, MeasurementModel, ModelError, NoGate, ProcessModel, RtsSmoother, Stack, Ukf, UkfConfig,
};
use nalgebra::{Matrix2, Vector2};

type X = Vector2<f64>;

/// Which error a case must produce.
type Expect = fn(&FilterError) -> bool;

#[derive(Debug, Clone, Copy, PartialEq)]
enum ProcessFault {
    None,
    NanState,
    NanNoise,
    InfiniteNoise,
    NegativeNoise,
    AsymmetricNoise,
    NanTransition,
    Refuses,
    /// Valid only for steps up to 0.5 s.
    ShortValidity,
}

/// Constant velocity `p' = p + Δt v`, `v' = v`, white-acceleration noise of PSD 0.1
/// m²/s³ (Bar-Shalom, Li & Kirubarajan 2001, §6.2.2), Φ analytic — or one fault.
struct Process(ProcessFault);

impl ProcessModel<f64, 2> for Process {
    type State = X;
    type Input = ();
    fn propagate(&self, x: &X, _: &(), dt: f64) -> Result<X, ModelError> {
        match self.0 {
            ProcessFault::NanState => Ok(X::new(f64::NAN, x[1])),
            ProcessFault::Refuses => Err(ModelError::Domain("refused".into())),
            _ => Ok(X::new(x[0] + dt * x[1], x[1])),
        }
    }
    fn discretise(&self, _: &X, _: &(), dt: f64) -> Result<Discrete<f64, 2>, ModelError> {
        let q = Matrix2::new(dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt) * 0.1;
        let q_d = match self.0 {
            ProcessFault::NanNoise => Matrix2::new(f64::NAN, 0.0, 0.0, 1.0),
            ProcessFault::InfiniteNoise => Matrix2::new(1.0, 0.0, 0.0, f64::INFINITY),
            ProcessFault::NegativeNoise => Matrix2::new(-1.0, 0.0, 0.0, 1.0),
            ProcessFault::AsymmetricNoise => Matrix2::new(1.0, 0.5, 0.1, 1.0),
            _ => q,
        };
        let phi = match self.0 {
            ProcessFault::NanTransition => Matrix2::new(1.0, f64::NAN, 0.0, 1.0),
            _ => Matrix2::new(1.0, dt, 0.0, 1.0),
        };
        Ok(Discrete::analytic(phi, q_d))
    }
    fn max_dt(&self) -> Option<f64> {
        (self.0 == ProcessFault::ShortValidity).then_some(0.5)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum SensorFault {
    None,
    NegativeR,
    IndefiniteR,
    NanR,
    NanPrediction,
    Refuses,
    /// Refuses any state but the one given: the prior. The plain EKF evaluates the
    /// model only there; the iterated EKF's second iterate and the UKF's sigma points
    /// are elsewhere.
    RefusesAwayFrom(X),
}

/// Position and velocity measured directly, `z = x + v`, R = diag(0.5², 0.2²), H = I —
/// or one fault.
struct Sensor(SensorFault);

impl MeasurementModel<f64, 2, 2> for Sensor {
    type State = X;
    type Measurement = X;
    type Context = ();
    fn predict(&self, x: &X, _: &()) -> Result<X, ModelError> {
        match self.0 {
            SensorFault::Refuses => Err(ModelError::Domain("refused".into())),
            SensorFault::RefusesAwayFrom(prior) if *x != prior => {
                Err(ModelError::Domain("away from the prior".into()))
            }
            SensorFault::NanPrediction => Ok(X::new(x[0], f64::NAN)),
            _ => Ok(*x),
        }
    }
    fn noise(&self, _: &X, _: &()) -> Result<Matrix2<f64>, ModelError> {
        Ok(match self.0 {
            SensorFault::NegativeR => Matrix2::new(-0.25, 0.0, 0.0, 0.04),
            // Finite, symmetric, non-negative diagonal — but indefinite, so that S fails
            // its Cholesky factorisation.
            SensorFault::IndefiniteR => Matrix2::new(1.0, 3.0, 3.0, 1.0),
            SensorFault::NanR => Matrix2::new(0.25, 0.0, 0.0, f64::NAN),
            _ => Matrix2::new(0.25, 0.0, 0.0, 0.04),
        })
    }
    fn jacobian(&self, x: &X, _: &()) -> Result<Matrix2<f64>, ModelError> {
        self.predict(x, &())?;
        Ok(Matrix2::identity())
    }
}

/// A gate whose policy fails (e.g. a misconfigured threshold table).
struct BrokenGate;

impl Gate<f64> for BrokenGate {
    fn assess(&mut self, _: f64, _: usize) -> Result<GateDecision<f64>, FilterError> {
        Err(FilterError::Config("broken gate".into()))
    }
}

fn x0() -> X {
    X::new(1.0, 0.5)
}

fn p0() -> Matrix2<f64> {
    Matrix2::new(2.0, 0.3, 0.3, 1.0)
}

/// Run `f` on the engine; it must fail with an error `expected` accepts, and leave the
/// state and covariance bit-for-bit unchanged.
fn fails_unchanged<E, R>(
    e: &mut E,
    case: &str,
    f: impl FnOnce(&mut E) -> Result<R, FilterError>,
    expected: impl FnOnce(&FilterError) -> bool,
) where
    E: Estimator<f64, 2, State = X>,
    R: std::fmt::Debug,
{
    let (x_before, p_before) = (*e.state(), *e.covariance());
    match f(e) {
        Ok(r) => panic!("{case}: succeeded with {r:?}"),
        Err(err) => assert!(expected(&err), "{case}: unexpected error {err:?}"),
    }
    assert_eq!(e.state(), &x_before, "{case}: state changed");
    assert_eq!(e.covariance(), &p_before, "{case}: covariance changed");
}

/// Every failure case, on an engine that has already run one good step.
fn exercise<E: Estimator<f64, 2, State = X> + Clone>(mut e: E, label: &str, evaluates_away_from_prior: bool) {
    e.predict(&Process(ProcessFault::None), &(), 1.0).unwrap();
    e.update(&Sensor(SensorFault::None), &X::new(1.4, 0.6), &(), &mut NoGate)
        .unwrap();
    let ok = Process(ProcessFault::None);
    let case = |c: &str| format!("{label}: {c}");

    // Time steps.
    for dt in [f64::NAN, -1.0, -1e-300, f64::INFINITY] {
        fails_unchanged(
            &mut e,
            &case(&format!("dt = {dt}")),
            |e| e.predict(&ok, &(), dt),
            |err| matches!(err, FilterError::InvalidTimeStep(v) if v.to_bits() == dt.to_bits()),
        );
    }

    // A step longer than the model's stated validity names dt and the limit; a step
    // within it runs.
    fails_unchanged(
        &mut e,
        &case("dt beyond max_dt"),
        |e| e.predict(&Process(ProcessFault::ShortValidity), &(), 1.0),
        |err| *err == FilterError::TimeStepTooLong { dt: 1.0, max: 0.5 },
    );
    let mut copy = e.clone();
    copy.predict(&Process(ProcessFault::ShortValidity), &(), 0.5)
        .unwrap();

    // Process model faults.
    let process_cases: [(ProcessFault, Expect); 6] = [
        (ProcessFault::NanState, |e| matches!(e, FilterError::NonFinite(_))),
        (ProcessFault::NanNoise, |e| *e == FilterError::NonFinite("Q_d")),
        (ProcessFault::InfiniteNoise, |e| {
            *e == FilterError::NonFinite("Q_d")
        }),
        (ProcessFault::NegativeNoise, |e| {
            *e == FilterError::NotPositiveDefinite { what: "Q_d" }
        }),
        (ProcessFault::AsymmetricNoise, |e| {
            matches!(e, FilterError::NotSymmetric { what: "Q_d", .. })
        }),
        (ProcessFault::Refuses, |e| {
            matches!(e, FilterError::Model(ModelError::Domain(_)))
        }),
    ];
    for (fault, expected) in process_cases {
        let m = Process(fault);
        fails_unchanged(
            &mut e,
            &case(&format!("{fault:?}")),
            |e| e.predict(&m, &(), 1.0),
            expected,
        );
    }

    // Measurement faults.
    let good = Sensor(SensorFault::None);
    for z in [X::new(f64::NAN, 0.0), X::new(0.0, f64::INFINITY)] {
        fails_unchanged(
            &mut e,
            &case(&format!("z = {z:?}")),
            |e| e.update(&good, &z, &(), &mut NoGate),
            |err| *err == FilterError::NonFinite("measurement"),
        );
    }
    let z = X::new(1.5, 0.6);
    let sensor_cases: [(SensorFault, Expect); 5] = [
        (SensorFault::NegativeR, |e| {
            *e == FilterError::NotPositiveDefinite { what: "R" }
        }),
        (SensorFault::IndefiniteR, |e| {
            *e == FilterError::Factorisation { what: "S" }
        }),
        (SensorFault::NanR, |e| *e == FilterError::NonFinite("R")),
        (SensorFault::NanPrediction, |e| {
            *e == FilterError::NonFinite("innovation")
        }),
        (SensorFault::Refuses, |e| {
            matches!(e, FilterError::Model(ModelError::Domain(_)))
        }),
    ];
    for (fault, expected) in sensor_cases {
        let m = Sensor(fault);
        let mut gate = ChiSquareGate::new(0.99, 5).unwrap();
        fails_unchanged(
            &mut e,
            &case(&format!("{fault:?}")),
            |e| e.update(&m, &z, &(), &mut gate),
            expected,
        );
        // The gate was not consulted, so it counted nothing.
        assert_eq!(gate.consecutive_rejections(), 0);
        // The same faults through the run-time-dimension path, alone and stacked.
        let bound = m.bind(&z, &());
        fails_unchanged(
            &mut e,
            &case(&format!("{fault:?}, run-time dimension")),
            |e| e.update_dyn(&bound, &mut gate),
            expected,
        );
        let stack = Stack::new().with(good.bind(&z, &())).with(m.bind(&z, &()));
        fails_unchanged(
            &mut e,
            &case(&format!("{fault:?}, stacked")),
            |e| e.update_dyn(&stack, &mut NoGate),
            |err| {
                matches!(
                    err,
                    FilterError::NonFinite(_)
                        | FilterError::NotPositiveDefinite { .. }
                        | FilterError::Factorisation { .. }
                        | FilterError::Model(_)
                )
            },
        );
    }
    // An empty stack has no dimension: refused, not applied as a no-op.
    fails_unchanged(
        &mut e,
        &case("empty stack"),
        |e| e.update_dyn(&Stack::<f64, X, 2>::new(), &mut NoGate),
        |err| matches!(err, FilterError::Dimension { got: 0, .. }),
    );
    // A finite innovation whose NIS overflows is an error even without a gate.
    fails_unchanged(
        &mut e,
        &case("NIS overflows under NoGate"),
        |e| e.update(&good, &X::new(1e200, 0.0), &(), &mut NoGate),
        |err| *err == FilterError::NonFinite("NIS"),
    );
    fails_unchanged(
        &mut e,
        &case("gate error"),
        |e| e.update(&good, &z, &(), &mut BrokenGate),
        |err| matches!(err, FilterError::Config(_)),
    );

    // A model that fails only away from the prior: caught mid-iteration (IEKF) or at a
    // sigma point (UKF); the plain EKF never evaluates there and succeeds.
    let picky = Sensor(SensorFault::RefusesAwayFrom(*e.state()));
    if evaluates_away_from_prior {
        fails_unchanged(
            &mut e,
            &case("fails away from the prior"),
            |e| e.update(&picky, &z, &(), &mut NoGate),
            |err| matches!(err, FilterError::Model(ModelError::Domain(_))),
        );
    } else {
        let mut copy = e.clone();
        copy.update(&picky, &z, &(), &mut NoGate).unwrap();
    }

    // After all that, the engine still works.
    e.predict(&ok, &(), 1.0).unwrap();
    e.update(&good, &z, &(), &mut NoGate).unwrap();
}

#[test]
fn ekf_errors_leave_the_belief_unchanged() {
    let mut ekf = Ekf::new(x0(), p0()).unwrap();
    exercise(ekf.clone(), "EKF", false);
    // Only the EKF uses Φ.
    fails_unchanged(
        &mut ekf,
        "EKF: NaN Φ",
        |e| e.predict(&Process(ProcessFault::NanTransition), &(), 1.0),
        |err| *err == FilterError::NonFinite("Φ"),
    );
}

#[test]
fn engines_with_an_observer_or_chosen_at_run_time_fail_the_same_way() {
    exercise(
        Ekf::new(x0(), p0()).unwrap().with_observer(RtsSmoother::new()),
        "EKF + recorder",
        false,
    );
    exercise(
        Ukf::new(x0(), p0()).unwrap().with_observer(RtsSmoother::new()),
        "UKF + recorder",
        true,
    );
    for (name, away) in [("ekf", false), ("iekf", true), ("ukf", true)] {
        let config: EngineConfig<f64> = name.parse().unwrap();
        exercise(AnyEngine::new(config, x0(), p0()).unwrap(), name, away);
    }
    assert!("kalman".parse::<EngineConfig<f64>>().is_err());
}

#[test]
fn a_failed_step_records_nothing() {
    let mut ekf = Ekf::new(x0(), p0()).unwrap().with_observer(RtsSmoother::new());
    ekf.predict(&Process(ProcessFault::None), &(), 1.0).unwrap();
    assert!(ekf.predict(&Process(ProcessFault::NanNoise), &(), 1.0).is_err());
    assert!(ekf.predict(&Process(ProcessFault::None), &(), f64::NAN).is_err());
    assert_eq!(ekf.observer().pass().len(), 2);
    assert_eq!(ekf.observer().pass().nodes()[1].filtered, *ekf.belief());
}

#[test]
fn iterated_ekf_errors_leave_the_belief_unchanged() {
    let iekf = Ekf::with_config(x0(), p0(), EkfConfig::iterated(4, 1e-12)).unwrap();
    exercise(iekf, "IEKF", true);
}

#[test]
fn ukf_errors_leave_the_belief_unchanged() {
    exercise(Ukf::new(x0(), p0()).unwrap(), "UKF", true);
    let small = UkfConfig {
        alpha: 1e-2,
        ..UkfConfig::default()
    };
    exercise(Ukf::with_config(x0(), p0(), small).unwrap(), "UKF α=1e-2", true);
}

/// Bad initial beliefs are refused at construction, with the same typed errors from
/// `Belief::new`, `Ekf::new`, `Ekf::with_config` and `Ukf::new`.
#[test]
fn invalid_initial_beliefs_are_refused() {
    let asymmetric = Matrix2::new(1.0, 0.5, 0.4, 1.0);
    let indefinite = Matrix2::new(1.0, 2.0, 2.0, 1.0);
    let negative = Matrix2::new(-1.0, 0.0, 0.0, 1.0);
    let nan = Matrix2::new(1.0, f64::NAN, f64::NAN, 1.0);
    let cases: [(X, Matrix2<f64>, Expect); 5] = [
        (x0(), asymmetric, |e| {
            matches!(e, FilterError::NotSymmetric { what: "P", .. })
        }),
        (x0(), indefinite, |e| {
            *e == FilterError::NotPositiveDefinite { what: "P" }
        }),
        (x0(), negative, |e| {
            *e == FilterError::NotPositiveDefinite { what: "P" }
        }),
        (x0(), nan, |e| *e == FilterError::NonFinite("P")),
        (X::new(f64::NAN, 0.0), p0(), |e| {
            *e == FilterError::NonFinite("state")
        }),
    ];
    for (x, p, expected) in cases {
        let errs = [
            Belief::new(x, p).unwrap_err(),
            Ekf::new(x, p).unwrap_err(),
            Ekf::with_config(x, p, EkfConfig::iterated(3, 1e-9)).unwrap_err(),
            Ukf::new(x, p).unwrap_err(),
        ];
        for err in errs {
            assert!(expected(&err), "x = {x:?}, P = {p:?}: {err:?}");
        }
    }
    // A singular but PSD covariance (a state known exactly) is a valid belief.
    assert!(Belief::new(x0(), Matrix2::new(1.0, 0.0, 0.0, 0.0)).is_ok());
}

#[test]
fn invalid_configurations_are_refused() {
    let bad_ekf = [
        EkfConfig::iterated(0, 1e-9),
        EkfConfig::iterated(3, -1.0),
        EkfConfig::iterated(3, f64::NAN),
    ];
    for config in bad_ekf {
        let err = Ekf::with_config(x0(), p0(), config).unwrap_err();
        assert!(matches!(err, FilterError::Config(_)), "{config:?}: {err:?}");
    }
    let bad_ukf = [
        UkfConfig {
            alpha: 0.0,
            ..UkfConfig::default()
        },
        UkfConfig {
            kappa: -2.0, // α²(N + κ) = 0
            ..UkfConfig::default()
        },
        UkfConfig {
            alpha: f64::NAN,
            ..UkfConfig::default()
        },
        UkfConfig {
            mean_max_iterations: 0,
            ..UkfConfig::default()
        },
        UkfConfig {
            mean_relative_tolerance: -1e-9,
            ..UkfConfig::default()
        },
        UkfConfig {
            mean_relative_tolerance: f64::NAN,
            ..UkfConfig::default()
        },
    ];
    for config in bad_ukf {
        let err = Ukf::with_config(x0(), p0(), config).unwrap_err();
        assert!(matches!(err, FilterError::Config(_)), "{config:?}: {err:?}");
    }
    for p in [0.0, 1.0, 1.5, -0.1, f64::NAN] {
        assert!(
            matches!(ChiSquareGate::new(p, 5), Err(FilterError::Config(_))),
            "p = {p}"
        );
    }
}
