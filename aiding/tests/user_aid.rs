//! The plug-in point works from outside the crate: a user-defined aid (a flat-floor
//! height constraint) composes with the ZUPT through the navigator's public API,
//! changes the result, reports its own events, and removing it restores the result
//! exactly.

use estim_aiding::aid::{Aid, AidInput, NavEvent};
use estim_aiding::navigator::{alignment_window, NavigatorConfig, PedestrianNavigator};
use estim_core::{ChiSquareGate, Estimator, MeasurementModel, ModelError};
use estim_models::{InsState, LocalNed};
use estim_sensors::simulator::Scenario;
use estim_sensors::{ImuLog, ImuPreset, ImuSample};
use nalgebra::{Matrix1, Vector1};

/// Height above the ellipsoid, m (H by finite differences: the default).
struct Height;

impl MeasurementModel<f64, 15, 1> for Height {
    type State = InsState<f64>;
    type Measurement = Vector1<f64>;
    type Context = f64; // σ, m
    fn predict(&self, x: &InsState<f64>, _: &f64) -> Result<Vector1<f64>, ModelError> {
        Ok(Vector1::new(x.position.h))
    }
    fn noise(&self, _: &InsState<f64>, sigma: &f64) -> Result<Matrix1<f64>, ModelError> {
        Ok(Matrix1::new(sigma * sigma))
    }
}

struct FlatFloor {
    floor: Option<f64>,
    gate: ChiSquareGate,
}

impl<E: Estimator<f64, 15, State = InsState<f64>>> Aid<E, 15> for FlatFloor {
    fn name(&self) -> &str {
        "flat-floor"
    }
    fn epoch(&mut self, input: &AidInput<'_>, engine: &mut E, events: &mut Vec<NavEvent>) {
        if input.stance {
            let floor = *self.floor.get_or_insert(engine.state().position.h);
            let r = engine.update(&Height, &Vector1::new(floor), &0.02, &mut self.gate);
            events.push(NavEvent::from_update("flat-floor", r));
        }
    }
}

#[test]
fn a_user_aid_composes_with_zupt_and_removing_it_restores_the_result() {
    let sc = Scenario::square_walk().seed(11).build().unwrap();
    let truth: Vec<_> = sc.samples().take(3000).collect(); // 30 s
    let mut errors = ImuPreset::Gx3_25
        .error_model::<f64>()
        .simulator(sc.rate_hz(), 11)
        .unwrap();
    let noisy: Vec<ImuSample> = truth
        .iter()
        .map(|s| errors.apply(&s.imu()).unwrap().sample)
        .collect();
    let log = ImuLog::new(noisy, "square walk, 30 s").unwrap();
    let start = LocalNed::new(*sc.origin()).to_geodetic(&truth[0].p_n);
    let yaw = truth[0].q_bn.euler_angles().2;
    let align = alignment_window(&log, 1.0);
    let nav = || PedestrianNavigator::new(NavigatorConfig::default(), align, start, yaw).unwrap();

    let plain = nav().run_log(&log).unwrap();
    let mut with = nav().with_aid(FlatFloor {
        floor: None,
        gate: ChiSquareGate::new(0.9999, usize::MAX).unwrap(),
    });
    assert_eq!(with.aid_names(), ["zupt", "flat-floor"]);
    let aided = with.run_log(&log).unwrap();
    let again = nav().run_log(&log).unwrap();

    // It ran, after the ZUPT at each stance epoch, at its own dimension.
    let (applied, _, failed) = aided.counts("flat-floor");
    assert!(applied > 500 && failed == 0, "{applied} {failed}");
    let stance_epoch = aided.epochs.iter().find(|e| e.stance).unwrap();
    let names: Vec<_> = stance_epoch.events.iter().filter_map(|e| e.aid()).collect();
    assert_eq!(names, ["zupt", "flat-floor"]);
    match stance_epoch.events.iter().find(|e| e.aid() == Some("flat-floor")) {
        Some(NavEvent::Update { outcome, .. }) => assert_eq!(outcome.innovation().len(), 1),
        other => panic!("{other:?}"),
    }
    // It changed the result: the vertical drift is held.
    let dz = |t: &estim_aiding::Trajectory| {
        let p = t.positions_ned();
        (p.last().unwrap().z - truth.last().unwrap().p_n.z).abs()
    };
    assert!(
        dz(&aided) < 0.5 * dz(&plain),
        "aided {} plain {}",
        dz(&aided),
        dz(&plain)
    );
    assert_ne!(
        aided.epochs.last().unwrap().state,
        plain.epochs.last().unwrap().state
    );
    // Without it, the result is exactly the plain one.
    assert_eq!(again, plain);
}
