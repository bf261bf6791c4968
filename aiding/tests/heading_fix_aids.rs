//! The heading and fix aids through their public API: the straightness test and the
//! snapping of the building-heading aid; the aid's step logic on a hand-placed belief;
//! heading and position fixes against hand Kalman computations and their timing; and
//! the building-heading aid on the simulated square walk (estim-sensors' simulator,
//! gx3-25 errors, with and without the 36 °/s platform rotation about body y, 5 seeds),
//! in a minimal loop written here: EKF on the low-cost phi-angle model, truth stance
//! labels, ZUPT aid, then the building-heading aid.
//!
//! `cargo test -p estim-aiding --test heading_fix_aids -- --nocapture` prints every
//! measured figure.

use estim_aiding::aid::{Aid, AidInput, NavEvent};
use estim_aiding::aids::{
    circular_mean, dominant_direction, is_straight, snap, BuildingHeadingAid, BuildingHeadingConfig,
    DirectionSpacing, HeadingFix, HeadingFixAid, PositionFix, PositionFixAid, StepCounts, StepVariance,
    ZuptAid,
};
use estim_aiding::zupt::Zupt;
use estim_core::lie::log_so3;
use estim_core::manifold::wrap_angle;
use estim_core::stats::ChiSquareBounds;
use estim_core::{Belief, Ekf, Estimator, Manifold, MeasurementModel};
use estim_models::strapdown::{ImuInterval, ImuRates};
use estim_models::{BiasModel, EulerAngles, GeodeticPosition, ImuNoise, InsState, LocalNed, PhiAngleModel};
use estim_sensors::simulator::{RotationScheme, Scenario};
use estim_sensors::{ImuPreset, ImuSample};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, UnitQuaternion, Vector2, Vector3};

type Engine = Ekf<f64, InsState<f64>, 15>;

fn deg(v: f64) -> f64 {
    v.to_radians()
}

// ---------------------------------------------------------------------------------
// Straightness and snapping
// ---------------------------------------------------------------------------------

#[test]
fn snapping_to_90_and_45_degree_directions() {
    let right = DirectionSpacing::Right;
    let diag = DirectionSpacing::Diagonal;
    // 90°: azimuth 0 → {0, ±90°, 180°}.
    assert!((dominant_direction(deg(8.0), 0.0, right) - 0.0).abs() < 1e-12);
    assert!((dominant_direction(deg(50.0), 0.0, right) - deg(90.0)).abs() < 1e-12);
    assert!((dominant_direction(deg(-100.0), 0.0, right) - deg(-90.0)).abs() < 1e-12);
    // 45° spacing: 50° snaps to 45°, 70° to 90°.
    assert!((dominant_direction(deg(50.0), 0.0, diag) - deg(45.0)).abs() < 1e-12);
    assert!((dominant_direction(deg(70.0), 0.0, diag) - deg(90.0)).abs() < 1e-12);
    // A building turned by 20°: 100° → 110°, −65° → −70°.
    assert!((dominant_direction(deg(100.0), deg(20.0), right) - deg(110.0)).abs() < 1e-12);
    assert!((dominant_direction(deg(-65.0), deg(20.0), right) - deg(-70.0)).abs() < 1e-12);
    // An azimuth given outside (−π, π] is the same building.
    assert!((dominant_direction(deg(100.0), deg(380.0), right) - deg(110.0)).abs() < 1e-12);
}

#[test]
fn snapping_wraps_across_plus_minus_pi() {
    let right = DirectionSpacing::Right;
    // 178° and −177° both snap to 180° (= π, the wrapped representation).
    for h in [deg(178.0), deg(-177.0), deg(180.0), deg(-180.0)] {
        let d = dominant_direction(h, 0.0, right);
        assert!((wrap_angle(d - std::f64::consts::PI)).abs() < 1e-12, "{h} → {d}");
        assert!(d > 0.0, "wrapped to (−π, π]: {d}");
        let z = snap(h, 0.0, right, deg(15.0)).unwrap();
        assert!(wrap_angle(z - h).abs() <= deg(3.0) + 1e-12);
    }
    // With a building azimuth of 5°, −178° snaps to −175°, across the cut.
    let d = dominant_direction(deg(-178.0), deg(5.0), right);
    assert!((d - deg(-175.0)).abs() < 1e-12, "{}", d.to_degrees());
    let d = dominant_direction(deg(178.0), deg(5.0), right);
    assert!((d - deg(-175.0)).abs() < 1e-12, "{}", d.to_degrees());
    // 45°: −170° → 180°.
    let d = dominant_direction(deg(-170.0), 0.0, DirectionSpacing::Diagonal);
    assert!((wrap_angle(d - std::f64::consts::PI)).abs() < 1e-12);
}

#[test]
fn snap_window_refuses_far_steps() {
    let right = DirectionSpacing::Right;
    let w = deg(15.0);
    assert_eq!(snap(deg(14.9), 0.0, right, w), Some(0.0));
    assert_eq!(snap(deg(15.1), 0.0, right, w), None);
    assert_eq!(snap(deg(44.0), 0.0, right, w), None); // a diagonal in a 90° building
    assert_eq!(snap(deg(-74.9), 0.0, right, w), None); // 15.1° from −90°
    assert_eq!(snap(deg(-75.1), 0.0, right, w), Some(deg(-90.0)));
    // The same diagonal snaps with 45° spacing.
    assert!((snap(deg(44.0), 0.0, DirectionSpacing::Diagonal, w).unwrap() - deg(45.0)).abs() < 1e-12);
    // Diagonal spacing: every heading is within 22.5° of a direction; 15° still refuses.
    assert_eq!(snap(deg(22.0), 0.0, DirectionSpacing::Diagonal, w), None);
}

#[test]
fn straightness_is_closeness_to_the_circular_mean() {
    let tol = deg(5.0);
    assert!(is_straight(&[deg(10.0), deg(12.0), deg(8.0)], tol));
    // A 5°-per-step curve: the mean is the middle step, the ends are 5° away (straight
    // at the edge), 6° per step is not.
    assert!(is_straight(&[deg(0.0), deg(5.0) - 1e-9, deg(10.0) - 2e-9], tol));
    assert!(!is_straight(&[deg(0.0), deg(6.0), deg(12.0)], tol));
    // A turn of 90° spread over steps.
    assert!(!is_straight(&[deg(0.0), deg(45.0), deg(90.0)], tol));
    // Across ±π: 178°, −179°, 179° average to ≈ 179.3°, all within 2°.
    let hs = [deg(178.0), deg(-179.0), deg(179.0)];
    assert!(is_straight(&hs, tol));
    let m = circular_mean(&hs).unwrap();
    assert!(
        (wrap_angle(m - deg(179.333_333)).abs()) < 1e-6,
        "{}",
        m.to_degrees()
    );
    // A vector mean of the raw numbers would be ≈ 59°, far from every step.
    assert!(!is_straight(&[deg(178.0), deg(-179.0), deg(0.0)], tol));
    // Nothing, or directions that cancel, is not straight.
    assert!(!is_straight(&[], tol));
    assert!(circular_mean(&[0.0, std::f64::consts::PI]).is_none());
    assert!(!is_straight(&[0.0, std::f64::consts::PI], tol));
}

// ---------------------------------------------------------------------------------
// The aid's step logic on a hand-placed belief
// ---------------------------------------------------------------------------------

fn origin() -> GeodeticPosition<f64> {
    GeodeticPosition::from_degrees(52.94, -1.19, 50.0)
}

fn still_sample(t: f64) -> ImuSample<f64> {
    ImuSample::new(t, Vector3::zeros(), Vector3::new(0.0, 0.0, -9.81))
}

fn input(index: usize, t: f64, sample: &ImuSample<f64>, stance_end: bool) -> AidInput<'_> {
    AidInput {
        index,
        t,
        sample,
        dt: 0.01,
        stance: false,
        statistic: 0.0,
        threshold: 1.0,
        stance_start: false,
        stance_end,
    }
}

fn p0() -> SMatrix<f64, 15, 15> {
    let s = [
        1e-3,
        1e-3,
        1e-3,
        0.01,
        0.01,
        0.01,
        deg(0.5),
        deg(0.5),
        deg(1.0),
        0.1,
        0.1,
        0.1,
        deg(0.3),
        deg(0.3),
        deg(0.3),
    ];
    SMatrix::from_diagonal(&SVector::from_iterator(s.iter().map(|v| v * v)))
}

/// Places the foot at `p_n` (NED about the origin), keeping attitude and covariance.
fn place(engine: &mut Engine, frame: &LocalNed<f64>, p_n: Vector3<f64>) {
    let mut x = *engine.state();
    x.position = frame.to_geodetic(&p_n);
    let p = *engine.covariance();
    engine.set_belief(Belief::new(x, p).unwrap());
}

#[test]
fn the_aid_updates_only_on_straight_snapped_steps() {
    let frame = LocalNed::new(origin());
    let q = EulerAngles::new(0.0, 0.0, deg(123.0)).to_quaternion(); // IMU yaw: irrelevant
    let mut engine = Engine::new(InsState::new(origin(), Vector3::zeros(), q), p0()).unwrap();
    let mut aid = BuildingHeadingAid::new(BuildingHeadingConfig::default()).unwrap();
    assert_eq!(
        <BuildingHeadingAid as Aid<Engine, 15>>::name(&aid),
        "building-heading"
    );
    let sample = still_sample(0.0);
    // Steps of 1.4 m at these azimuths (deg), then what the aid must do with each.
    let plan: [(f64, f64, Option<f64>); 9] = [
        (0.0, 0.0, None),      // anchor only
        (1.4, 2.0, None),      // history 1 of 3
        (1.4, 1.0, None),      // 2 of 3
        (1.4, 3.0, Some(0.0)), // straight: z = 0
        (0.1, 90.0, None),     // too short: ignored, history kept
        (1.4, 2.5, Some(0.0)), // still straight
        (1.4, 30.0, None),     // a turn: not straight
        (1.4, 60.0, None),
        (1.4, 88.0, None),
    ];
    let mut p = Vector3::zeros();
    let mut updates = Vec::new();
    for (k, (len, az, want)) in plan.iter().enumerate() {
        p += Vector3::new(len * deg(*az).cos(), len * deg(*az).sin(), 0.0);
        place(&mut engine, &frame, p);
        let mut events = Vec::new();
        aid.epoch(&input(k, k as f64, &sample, true), &mut engine, &mut events);
        // An epoch that is not a stance end does nothing.
        aid.epoch(
            &input(k, k as f64 + 0.5, &sample, false),
            &mut engine,
            &mut events,
        );
        match want {
            None => assert!(events.is_empty(), "step {k}: {events:?}"),
            Some(z) => {
                assert_eq!(events.len(), 1, "step {k}");
                let NavEvent::Update { aid: name, outcome } = &events[0] else {
                    panic!("step {k}: {events:?}");
                };
                assert_eq!(&**name, "building-heading");
                // ν = z − azimuth of the estimated step (the state's position moved by the
                // update, so the next step starts from the corrected anchor).
                assert!(
                    (outcome.innovation()[0] - (z - deg(*az))).abs() < 1e-6,
                    "{}",
                    outcome.innovation()[0]
                );
                assert!(outcome.applied());
                updates.push(k);
            }
        }
        // Re-place from the corrected position for the next step.
        p = frame.to_ned(&engine.state().position);
    }
    assert_eq!(updates, vec![3, 5]);
    let c = aid.counts();
    assert_eq!(
        (c.steps, c.short, c.not_straight, c.outside_window, c.updates),
        (8, 1, 5, 0, 2)
    );
    // Three straight steps 20° off a dominant direction: outside the 15° window.
    for k in 0..3 {
        p += Vector3::new(1.4 * deg(110.0).cos(), 1.4 * deg(110.0).sin(), 0.0);
        place(&mut engine, &frame, p);
        let mut events = Vec::new();
        aid.epoch(
            &input(20 + k, 20.0 + k as f64, &sample, true),
            &mut engine,
            &mut events,
        );
        assert!(events.is_empty());
    }
    assert_eq!(aid.counts().outside_window, 1);
    // reset() forgets the anchor and the history: the next stance end is an anchor.
    <BuildingHeadingAid as Aid<Engine, 15>>::reset(&mut aid);
    assert_eq!(aid.history().count(), 0);
    let mut events = Vec::new();
    aid.epoch(&input(30, 30.0, &sample, true), &mut engine, &mut events);
    assert!(events.is_empty() && aid.counts().steps == 0);
}

#[test]
fn building_heading_corrects_a_heading_error_with_the_kalman_weight() {
    // The truth walks north; the estimate's heading is 2° off, so the estimated steps
    // point 2° off north. Three straight steps, then an update with z = 0.
    let frame = LocalNed::new(origin());
    let mut engine = Engine::new(
        InsState::new(origin(), Vector3::zeros(), UnitQuaternion::identity()),
        p0(),
    )
    .unwrap();
    let cfg = BuildingHeadingConfig::default();
    let mut aid = BuildingHeadingAid::new(cfg).unwrap();
    let sample = still_sample(0.0);
    let az = deg(2.0);
    let mut p = Vector3::zeros();
    let mut last = Vec::new();
    for k in 0..4 {
        if k > 0 {
            p += Vector3::new(1.4 * az.cos(), 1.4 * az.sin(), 0.0);
        }
        place(&mut engine, &frame, p);
        last.clear();
        aid.epoch(&input(k, k as f64, &sample, true), &mut engine, &mut last);
    }
    assert_eq!(last.len(), 1);
    // Hand Kalman: H = e(φ_D) for a level step, S = P_φD + σ_dir² (+ 0: P_pp did not
    // grow), K_φD = P_φD/S, φ̂_D = K ν with ν = 0 − 2°; yaw⁺ = yaw + φ̂_D.
    let p_phi = deg(1.0).powi(2);
    let s = p_phi + cfg.sigma_dir.powi(2);
    let nu = -az;
    let NavEvent::Update { outcome, .. } = &last[0] else {
        panic!()
    };
    // (The steps were placed through the origin's NED frame and are read back by the
    // geodetic ⊟ at the anchors: equal to ~1e-6 rad over these few metres.)
    assert!(
        (outcome.innovation()[0] - nu).abs() < 1e-5,
        "{}",
        outcome.innovation()[0]
    );
    assert!((outcome.innovation_covariance()[(0, 0)] - s).abs() < 1e-12);
    assert!((outcome.nis - nu * nu / s).abs() < 1e-3 * nu * nu / s);
    let yaw = engine.state().euler().yaw;
    assert!((yaw - p_phi / s * nu).abs() < 1e-6, "{}", yaw.to_degrees());
    assert!((engine.covariance()[(8, 8)] - p_phi * (1.0 - p_phi / s)).abs() < 1e-12);
}

// ---------------------------------------------------------------------------------
// Heading and position fixes
// ---------------------------------------------------------------------------------

/// P0 with a heading–gyro-bias correlation ρ = 0.5 (as after a walk).
fn correlated_p0() -> SMatrix<f64, 15, 15> {
    let mut p = p0();
    let c = 0.5 * (p[(8, 8)] * p[(14, 14)]).sqrt();
    p[(8, 14)] = c;
    p[(14, 8)] = c;
    p
}

#[test]
fn heading_fix_pulls_with_the_kalman_weight() {
    let x0 = InsState::new(
        origin(),
        Vector3::zeros(),
        EulerAngles::new(0.0, 0.0, deg(30.0)).to_quaternion(),
    );
    for sigma in [deg(0.5), deg(2.0)] {
        let mut engine = Engine::new(x0, correlated_p0()).unwrap();
        let mut aid = HeadingFixAid::new().unwrap();
        aid.push_fix(0.0, deg(31.5), sigma);
        let sample = still_sample(0.0);
        let mut events = Vec::new();
        aid.epoch(&input(0, 0.0, &sample, false), &mut engine, &mut events);
        assert_eq!(events.len(), 1);
        assert!(events[0].applied());
        // Level IMU: H = e(φ_D). S = P_DD + σ², K = P[:, D]/S, ν = 1.5°.
        let p = correlated_p0();
        let s = p[(8, 8)] + sigma * sigma;
        let nu = deg(1.5);
        let yaw = engine.state().euler().yaw;
        assert!((yaw - (deg(30.0) + p[(8, 8)] / s * nu)).abs() < 1e-9);
        // The correlated z-gyro bias moves by P_bD/S ν.
        assert!((engine.state().b_g.z - p[(14, 8)] / s * nu).abs() < 1e-12);
        assert!((engine.covariance()[(8, 8)] - (p[(8, 8)] - p[(8, 8)].powi(2) / s)).abs() < 1e-15);
        println!(
            "heading fix σ = {:.1}°: yaw 30° → {:.4}° (fix 31.5°), gain {:.3}",
            sigma.to_degrees(),
            yaw.to_degrees(),
            p[(8, 8)] / s
        );
    }
}

#[test]
fn heading_fix_wraps_across_plus_minus_pi() {
    let x0 = InsState::new(
        origin(),
        Vector3::zeros(),
        EulerAngles::new(0.0, 0.0, deg(179.0)).to_quaternion(),
    );
    let mut engine = Engine::new(x0, p0()).unwrap();
    let mut aid = HeadingFixAid::new().unwrap();
    aid.push_fix(0.0, deg(-179.0), deg(1.0)); // 2° further clockwise, across the cut
    let sample = still_sample(0.0);
    let mut events = Vec::new();
    aid.epoch(&input(0, 0.0, &sample, false), &mut engine, &mut events);
    let NavEvent::Update { outcome, .. } = &events[0] else {
        panic!()
    };
    assert!((outcome.innovation()[0] - deg(2.0)).abs() < 1e-9);
    // Gain ½ (P = σ²): the yaw moves to 180°.
    let yaw = engine.state().euler().yaw;
    assert!(
        wrap_angle(yaw - std::f64::consts::PI).abs() < 1e-9,
        "{}",
        yaw.to_degrees()
    );
    assert!(HeadingFix.predict(engine.state(), &0.1).is_ok());
}

#[test]
fn heading_fixes_are_applied_at_their_epoch_and_never_dropped() {
    let x0 = InsState::new(origin(), Vector3::zeros(), UnitQuaternion::identity());
    let mut engine = Engine::new(x0, p0()).unwrap();
    let mut aid = HeadingFixAid::new().unwrap();
    aid.push_fix(0.035, deg(0.5), deg(2.0)); // between epochs 3 and 4: applied at 4
    aid.push_fix(-5.0, deg(0.2), deg(2.0)); // older than the first epoch: at epoch 0
    aid.push_fix(0.02, f64::NAN, deg(2.0)); // non-finite: a failure at epoch 2
    aid.push_fix(0.05, deg(0.1), -1.0); // σ ≤ 0: a failure at epoch 5
    aid.push_fix(f64::INFINITY, 0.0, deg(1.0)); // no time: a failure at epoch 0
    assert_eq!(aid.pending(), 5);
    let mut at = Vec::new();
    for k in 0..8 {
        let t = k as f64 * 0.01;
        let sample = still_sample(t);
        let mut events = Vec::new();
        aid.epoch(&input(k, t, &sample, false), &mut engine, &mut events);
        for e in events {
            at.push((k, e.applied(), matches!(e, NavEvent::Failed { .. })));
        }
    }
    assert_eq!(
        at,
        vec![
            (0, false, true),
            (0, true, false),
            (2, false, true),
            (4, true, false),
            (5, false, true)
        ]
    );
    assert_eq!(aid.pending(), 0);
}

#[test]
fn position_fix_pulls_with_the_kalman_weight() {
    let frame = LocalNed::new(origin());
    let start = Vector3::new(10.0, -4.0, 0.2);
    let x0 = InsState::new(
        frame.to_geodetic(&start),
        Vector3::zeros(),
        UnitQuaternion::identity(),
    );
    let mut p = p0();
    for i in 0..3 {
        p[(i, i)] = [0.5f64, 1.0, 0.3][i].powi(2);
    }
    // Velocity correlated with north position (ρ = 0.5).
    let c = 0.5 * (p[(0, 0)] * p[(3, 3)]).sqrt();
    p[(0, 3)] = c;
    p[(3, 0)] = c;
    let fix = Vector2::new(11.0, -3.0);
    for r_diag in [Vector2::new(0.25, 0.25), Vector2::new(1.0, 0.04)] {
        let mut engine = Engine::new(x0, p).unwrap();
        let mut aid = PositionFixAid::new(PositionFix::horizontal(origin())).unwrap();
        aid.push_fix(0.0, fix, Matrix2::from_diagonal(&r_diag));
        let sample = still_sample(0.0);
        let mut events = Vec::new();
        aid.epoch(&input(0, 0.0, &sample, false), &mut engine, &mut events);
        assert!(events.len() == 1 && events[0].applied(), "{events:?}");
        // 14 m from the origin H = I to ~2e-6; per axis gain P/(P + R).
        let got = frame.to_ned(&engine.state().position);
        for i in 0..2 {
            let k = p[(i, i)] / (p[(i, i)] + r_diag[i]);
            let want = start[i] + k * (fix[i] - start[i]);
            assert!((got[i] - want).abs() < 1e-4, "axis {i}: {} vs {want}", got[i]);
        }
        // Down is not fixed; the correlated north velocity moves by P_vN,pN/S ν.
        assert!((got.z - start.z).abs() < 1e-4);
        let s_n = p[(0, 0)] + r_diag[0];
        assert!((engine.state().v_n.x - c / s_n * (fix.x - start.x)).abs() < 1e-5);
        println!(
            "position fix R = diag({}, {}) m²: ({:.3}, {:.3}) → ({:.3}, {:.3})",
            r_diag[0], r_diag[1], start.x, start.y, got.x, got.y
        );
    }
    // 3-D.
    let mut engine = Engine::new(x0, p).unwrap();
    let mut aid = PositionFixAid::new(PositionFix::new(origin())).unwrap();
    aid.push_fix(
        0.0,
        Vector3::new(10.0, -4.0, 1.2),
        Matrix3::from_diagonal_element(0.09),
    );
    let sample = still_sample(0.0);
    let mut events = Vec::new();
    aid.epoch(&input(0, 0.0, &sample, false), &mut engine, &mut events);
    let got = frame.to_ned(&engine.state().position);
    assert!((got.z - (0.2 + 0.5)).abs() < 1e-4, "{}", got.z); // gain 0.09/(0.09+0.09)
}

#[test]
fn position_fixes_are_applied_at_their_epoch() {
    let frame = LocalNed::new(origin());
    let x0 = InsState::new(origin(), Vector3::zeros(), UnitQuaternion::identity());
    let mut p = p0();
    for i in 0..3 {
        p[(i, i)] = 100.0; // 10 m: the fixes 1 m away pass the gate
    }
    let mut engine = Engine::new(x0, p).unwrap();
    let mut aid = PositionFixAid::new(PositionFix::horizontal(origin()))
        .unwrap()
        .named("uwb");
    let r = Matrix2::from_diagonal_element(1e-6);
    aid.push_fix(0.061, Vector2::new(0.0, 1.002), r); // epoch 7 (2 mm from the first: accepted)
    aid.push_fix(0.03, Vector2::new(0.0, 1.0), r); // epoch 3
    aid.push_fix(0.03, Vector2::new(0.0, 2.0), Matrix2::new(1.0, 0.5, 0.0, 1.0)); // asymmetric: fails at 3
    let mut log = Vec::new();
    for k in 0..10 {
        let t = k as f64 * 0.01;
        let sample = still_sample(t);
        let mut events = Vec::new();
        aid.epoch(&input(k, t, &sample, false), &mut engine, &mut events);
        for e in events {
            assert_eq!(e.aid(), Some("uwb"));
            log.push((k, e.applied(), frame.to_ned(&engine.state().position).xy()));
        }
    }
    assert_eq!(log.len(), 3);
    assert_eq!((log[0].0, log[0].1), (3, true));
    assert!((log[0].2 - Vector2::new(0.0, 1.0)).norm() < 1e-2);
    assert_eq!((log[1].0, log[1].1), (3, false));
    assert_eq!((log[2].0, log[2].1), (7, true));
    assert!(
        (log[2].2 - Vector2::new(0.0, 1.001)).norm() < 1e-4,
        "{}",
        log[2].2
    );
}

// ---------------------------------------------------------------------------------
// The simulated square walk
// ---------------------------------------------------------------------------------

/// Heading error (rad): the down component of the nav-frame attitude error
/// `Log(C_true Ĉᵀ)`, well defined whatever the IMU's orientation on its platform.
fn heading_error(q_true: &UnitQuaternion<f64>, x: &InsState<f64>) -> f64 {
    let q_est = UnitQuaternion::from_matrix(&x.c_bn());
    log_so3(&(q_true * q_est.inverse())).z
}

/// The filter's IMU noise: DESIGN §6 for the gx3-25 (the simulator's preset).
fn filter_noise() -> ImuNoise<f64> {
    let g = estim_models::earth::STANDARD_GRAVITY;
    ImuNoise::isotropic(
        deg(0.03),
        80e-6 * g,
        BiasModel::GaussMarkov {
            sigma: Vector3::repeat(1.076 * deg(18.0) / 3600.0),
            tau: Vector3::repeat(100.0),
        },
        BiasModel::GaussMarkov {
            sigma: Vector3::repeat(1.076 * 0.04e-3 * g),
            tau: Vector3::repeat(100.0),
        },
    )
}

/// P0 of the walks: DESIGN §6 (position 1 mm, velocity 0.01 m/s, tilt 0.5°, yaw 1°,
/// accel bias 0.01 g) with the gyro-bias σ of the simulated gx3-25's turn-on bias,
/// 0.2 °/s (DESIGN's range is 0.2–0.3 °/s), so that P0 is the distribution the truth
/// is drawn from.
fn walk_p0() -> SMatrix<f64, 15, 15> {
    let mut p = p0();
    for i in 9..12 {
        p[(i, i)] = (0.01 * estim_models::earth::STANDARD_GRAVITY).powi(2);
    }
    for i in 12..15 {
        p[(i, i)] = deg(0.2).powi(2);
    }
    p
}

/// The initial estimation error of a walk: position, velocity and attitude errors
/// drawn from P0 (seeded); the bias errors are the simulator's own turn-on draws.
fn initial_error(p: &SMatrix<f64, 15, 15>, seed: u64) -> SVector<f64, 15> {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_0001);
    SVector::from_fn(|i, _| {
        let n: f64 = StandardNormal.sample(&mut rng);
        if i < 9 {
            n * p[(i, i)].sqrt()
        } else {
            0.0
        }
    })
}

struct WalkResult {
    final_heading_deg: f64,
    /// Largest |heading error| after the first building-heading update (or after the
    /// first 10 s without the aid), °.
    max_heading_deg: f64,
    final_horizontal: f64,
    nis: Vec<f64>,
    rejected: usize,
    recoveries: usize,
    counts: StepCounts,
}

/// One simulated square walk (`laps` laps of the 18.2 m square, gx3-25 errors, seeded
/// as `seed`) through the minimal loop: EKF on the low-cost phi-angle model with
/// `ImuInterval` inputs, truth stance labels, the ZUPT aid, then (with `building`) the
/// building-heading aid.
fn run_walk(seed: u64, rotating: bool, laps: usize, building: Option<BuildingHeadingConfig>) -> WalkResult {
    let rotation = if rotating {
        RotationScheme::Constant { rate: deg(36.0) }
    } else {
        RotationScheme::Off
    };
    let sc = Scenario::square_walk_laps(laps)
        .rotation(rotation)
        .seed(seed)
        .build()
        .unwrap();
    let truth: Vec<_> = sc.samples().collect();
    let mut errors = ImuPreset::Gx3_25
        .error_model::<f64>()
        .simulator(sc.rate_hz(), seed)
        .unwrap();
    let imu: Vec<ImuSample<f64>> = truth
        .iter()
        .map(|s| errors.apply(&s.imu()).unwrap().sample)
        .collect();
    let frame = LocalNed::new(*sc.origin());
    let truth0 = InsState::new(frame.to_geodetic(&truth[0].p_n), Vector3::zeros(), truth[0].q_bn);
    let p_init = walk_p0();
    let x0 = truth0.boxplus(&initial_error(&p_init, seed));
    let model = PhiAngleModel::low_cost(filter_noise()).unwrap();
    let mut engine = Engine::new(x0, p_init).unwrap();
    let mut zupt = ZuptAid::new(Zupt::default()).unwrap();
    let mut aid = building.map(|c| BuildingHeadingAid::new(c).unwrap());
    let rates = |s: &ImuSample<f64>| ImuRates::new(s.omega_ib_b, s.f_ib_b);
    let mut events = Vec::new();
    let mut max_heading: f64 = 0.0;
    let mut settled = false;
    for k in 0..imu.len() {
        let dt = if k > 0 { imu[k].t - imu[k - 1].t } else { 0.0 };
        if k > 0 {
            let interval = ImuInterval::new(rates(&imu[k - 1]), rates(&imu[k]));
            engine.predict(&model, &interval, dt).unwrap();
        }
        let stance = truth[k].stance;
        let before = k > 0 && truth[k - 1].stance;
        let inp = AidInput {
            index: k,
            t: imu[k].t,
            sample: &imu[k],
            dt,
            stance,
            statistic: 0.0,
            threshold: 1.0,
            stance_start: stance && !before,
            stance_end: !stance && before,
        };
        zupt.epoch(&inp, &mut engine, &mut events);
        if let Some(a) = aid.as_mut() {
            a.epoch(&inp, &mut engine, &mut events);
            settled |= a.counts().updates > 0;
        } else {
            settled |= imu[k].t >= 10.0;
        }
        if settled {
            max_heading = max_heading.max(heading_error(&truth[k].q_bn, engine.state()).abs());
        }
    }
    assert!(
        events.iter().all(|e| !matches!(e, NavEvent::Failed { .. })),
        "no update may fail"
    );
    let building: Vec<&NavEvent> = events
        .iter()
        .filter(|e| e.aid() == Some("building-heading"))
        .collect();
    let n = truth.len() - 1;
    WalkResult {
        final_heading_deg: heading_error(&truth[n].q_bn, engine.state()).to_degrees(),
        max_heading_deg: max_heading.to_degrees(),
        final_horizontal: (frame.to_ned(&engine.state().position) - truth[n].p_n)
            .xy()
            .norm(),
        nis: building
            .iter()
            .filter(|e| matches!(e, NavEvent::Update { .. }) && e.applied())
            .filter_map(|e| e.nis())
            .collect(),
        rejected: building.iter().filter(|e| e.rejected()).count(),
        recoveries: building
            .iter()
            .filter(|e| matches!(e, NavEvent::Recovery { .. }))
            .count(),
        counts: aid.map(|a| a.counts()).unwrap_or_default(),
    }
}

const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn print(what: &str, seed: u64, r: &WalkResult) {
    println!(
        "{what}, seed {seed}: final heading error {:+.3}°, max after settling {:.3}°, final horizontal \
         {:.3} m; {} updates accepted (NIS mean {:.3}), {} rejected, {} recoveries; steps {:?}",
        r.final_heading_deg,
        r.max_heading_deg,
        r.final_horizontal,
        r.nis.len(),
        mean(&r.nis),
        r.rejected,
        r.recoveries,
        r.counts
    );
}

/// σ_dir for the simulated gait, with [`StepVariance::Off`]: the simulator's footprints
/// lie exactly on the route, so the true step directions have no scatter at all, and
/// what remains is the INS's own error of each estimated step that the heading does
/// not explain — about 1.3 mm over a 1.4 m step. Measured by sweeping σ_dir for the NIS
/// mean over seeds 1–15, both rotation cases (one value for the gait, not per seed or
/// case): 0.05° → 1.27 / 1.17 (no rotation / rotating), 0.055° → 1.22 / 1.04,
/// 0.06° → 1.13 / 0.94, 0.07° → 1.00 / 0.78; the rotating IMU's steps are a little
/// more accurate. The figure depends on the ZUPT aid's own gating and recovery (with an
/// earlier recovery rule it was 0.08°).
const SIM_SIGMA_DIR_DEG: f64 = 0.055;

fn sim_config(step_variance: StepVariance) -> BuildingHeadingConfig {
    BuildingHeadingConfig {
        sigma_dir: deg(SIM_SIGMA_DIR_DEG),
        step_variance,
        ..BuildingHeadingConfig::default()
    }
}

#[test]
fn building_heading_on_the_simulated_square_walk() {
    for rotating in [false, true] {
        let what = if rotating {
            "36 °/s about y"
        } else {
            "no rotation"
        };
        let mut nis = Vec::new();
        let (mut zupt_abs, mut aided_abs) = (Vec::new(), Vec::new());
        let (mut zupt_max, mut aided_max) = (Vec::new(), Vec::new());
        for seed in SEEDS {
            let zupt_only = run_walk(seed, rotating, 1, None);
            print(&format!("{what}, ZUPT only"), seed, &zupt_only);
            let aided = run_walk(seed, rotating, 1, Some(sim_config(StepVariance::Off)));
            print(&format!("{what}, ZUPT + building heading"), seed, &aided);
            nis.extend(aided.nis.iter().copied());
            zupt_abs.push(zupt_only.final_heading_deg.abs());
            zupt_max.push(zupt_only.max_heading_deg);
            aided_abs.push(aided.final_heading_deg.abs());
            aided_max.push(aided.max_heading_deg);
        }
        let b = ChiSquareBounds::new(0.95, 1, nis.len()).unwrap();
        println!(
            "{what}: building-heading NIS mean {:.3} over {} accepted updates, 95 % band [{:.3}, {:.3}]; \
             mean |final heading error| ZUPT only {:.3}°, with the aid {:.3}°",
            mean(&nis),
            nis.len(),
            b.lower,
            b.upper,
            mean(&zupt_abs),
            mean(&aided_abs)
        );
        assert!(
            b.contains(mean(&nis)),
            "{what}: NIS mean {} outside [{}, {}]",
            mean(&nis),
            b.lower,
            b.upper
        );
        // Measured (seeds 1–5): with the aid every final error ≤ 0.34° and every error
        // after the first update ≤ 0.50°; ZUPT alone, final 3.3–12.2° without rotation
        // (the z-gyro bias is unobservable) and 0.05–6.1° rotating (the bias becomes
        // observable, the initial heading error never does; largest error after 10 s
        // 1.2–6.2°): means 8.9° and 1.6° against 0.22° and 0.11°.
        assert!(
            aided_abs.iter().all(|e| *e < AIDED_HEADING_BOUND_DEG),
            "{what}: {aided_abs:?}"
        );
        assert!(
            aided_max.iter().all(|e| *e < AIDED_HEADING_BOUND_DEG),
            "{what}: {aided_max:?}"
        );
        assert!(
            mean(&zupt_abs) > 5.0 * mean(&aided_abs),
            "{what}: ZUPT only {} vs aided {}",
            mean(&zupt_abs),
            mean(&aided_abs)
        );
        assert!(
            mean(&zupt_max) > 3.0 * mean(&aided_max),
            "{what}: ZUPT only {zupt_max:?} vs aided {aided_max:?}"
        );
        if !rotating {
            assert!(mean(&zupt_abs) > 3.0, "{}", mean(&zupt_abs));
        }
    }
}

/// The bound on the heading error with the building-heading aid on the simulated
/// square walk, ° (measured ≤ 0.50°, 2× margin).
const AIDED_HEADING_BOUND_DEG: f64 = 1.0;

/// What the covariance-based step terms do on the same walks (module documentation of
/// `aids::heading`, "Noise of the step vector"): with the simulated gait's σ_dir, the
/// NIS mean falls far below its band — both terms overstate the step's own error,
/// because the filter's position covariance carries the error accumulated over the
/// whole walk, which no difference of marginal covariances separates from one step's.
#[test]
fn covariance_growth_step_terms_overstate_the_step_error() {
    for (variance, below) in [
        (StepVariance::PositionGrowth, 0.3),
        (StepVariance::ConditionalGrowth, 0.8),
    ] {
        let mut nis = Vec::new();
        let mut finals = Vec::new();
        for seed in SEEDS {
            let r = run_walk(seed, false, 1, Some(sim_config(variance)));
            nis.extend(r.nis.iter().copied());
            finals.push((r.final_heading_deg * 1000.0).round() / 1000.0);
        }
        let b = ChiSquareBounds::new(0.95, 1, nis.len()).unwrap();
        println!(
            "no rotation, {variance:?}: NIS mean {:.3} over {} updates (band [{:.3}, {:.3}]), final heading \
             errors {finals:?}°",
            mean(&nis),
            nis.len(),
            b.lower,
            b.upper,
        );
        assert!(
            mean(&nis) < below && mean(&nis) < b.lower,
            "{variance:?}: {}",
            mean(&nis)
        );
    }
}
