//! The pedestrian navigator end to end: simulated square walks (with and without a
//! rotating IMU) scored against the simulator's truth, and the shared real recordings
//! (../shared/data/*/SOURCE.md, skipped with a message when absent) scored by loop
//! closure (OpenShoe) and by horizontal RMSE against VICON (PyShoe).
//!
//! Heavy cases (whole real recordings, the rotating walk) run only in release builds
//! (`#[cfg(not(debug_assertions))]`); `cargo test --release -p estim-aiding --test
//! navigator -- --nocapture` prints every measured figure.

mod common;

#[cfg(not(debug_assertions))]
use estim_aiding::detector::SlidingDetector;
use estim_aiding::navigator::{
    alignment_window, NavEvent, NavigatorConfig, NavigatorError, PedestrianNavigator,
};
use estim_core::lie::log_so3;
use estim_core::{Ekf, EkfConfig, Ukf};
#[cfg(not(debug_assertions))]
use estim_models::{BiasModel, ImuNoise, Platform};
use estim_models::{GeodeticPosition, InsState, LocalNed};
use estim_sensors::simulator::{RotationScheme, Scenario};
use estim_sensors::{ImuLog, ImuPreset, ImuSample};
use nalgebra::{UnitQuaternion, Vector3};

const SEED: u64 = 20_240_611;

/// A simulated square walk with gx3-25 errors: the corrupted log, the truth positions
/// (NED at the scenario origin) and attitudes, and the origin.
struct SimWalk {
    log: ImuLog,
    p_n: Vec<Vector3<f64>>,
    q_bn: Vec<UnitQuaternion<f64>>,
    origin: GeodeticPosition<f64>,
}

fn sim_walk(rotation: RotationScheme) -> SimWalk {
    let sc = Scenario::square_walk()
        .rotation(rotation)
        .seed(SEED)
        .build()
        .unwrap();
    let truth: Vec<_> = sc.samples().collect();
    let mut errors = ImuPreset::Gx3_25
        .error_model::<f64>()
        .simulator(sc.rate_hz(), SEED)
        .unwrap();
    let noisy: Vec<ImuSample> = truth
        .iter()
        .map(|s| errors.apply(&s.imu()).unwrap().sample)
        .collect();
    SimWalk {
        log: ImuLog::new(noisy, "square walk").unwrap(),
        p_n: truth.iter().map(|s| s.p_n).collect(),
        q_bn: truth.iter().map(|s| s.q_bn).collect(),
        origin: *sc.origin(),
    }
}

/// Heading error (rad): the down component of the nav-frame attitude error
/// `Log(q_true ⊗ q̂⁻¹)`, well defined whatever the pitch.
fn heading_error(q_true: &UnitQuaternion<f64>, q_est: &UnitQuaternion<f64>) -> f64 {
    log_so3(&(q_true * q_est.inverse())).z
}

struct SimResult {
    final_horizontal: f64,
    max_horizontal: f64,
    final_heading_deg: f64,
    path: f64,
    stance_fraction: f64,
    zupt: (usize, usize, usize),
}

fn run_sim<E: estim_core::Estimator<f64, 15, State = InsState<f64>>>(
    w: &SimWalk,
    config: NavigatorConfig,
    make: impl FnOnce(InsState<f64>, nalgebra::SMatrix<f64, 15, 15>) -> Result<E, estim_core::FilterError>,
) -> SimResult {
    let ned = LocalNed::new(w.origin);
    let start = ned.to_geodetic(&w.p_n[0]);
    let yaw0 = w.q_bn[0].euler_angles().2;
    let align = alignment_window(&w.log, config.alignment.duration);
    let mut nav = PedestrianNavigator::with_engine(config, align, start, yaw0, make).unwrap();
    let traj = nav.run_log(&w.log).unwrap();
    assert_eq!(traj.epochs.len(), w.log.len());
    let mut max_h: f64 = 0.0;
    let mut path = 0.0;
    for (k, e) in traj.epochs.iter().enumerate() {
        assert_eq!(e.index, k);
        let d = ned.to_ned(&e.state.position) - w.p_n[k];
        max_h = max_h.max(d.xy().norm());
        if k > 0 {
            path += (w.p_n[k] - w.p_n[k - 1]).xy().norm();
        }
    }
    let last = traj.epochs.last().unwrap();
    let n = w.p_n.len() - 1;
    SimResult {
        final_horizontal: (ned.to_ned(&last.state.position) - w.p_n[n]).xy().norm(),
        max_horizontal: max_h,
        final_heading_deg: heading_error(&w.q_bn[n], &last.state.q_bn).to_degrees(),
        path,
        stance_fraction: traj.stance_fraction(),
        zupt: traj.counts("zupt"),
    }
}

fn print_sim(what: &str, r: &SimResult) {
    println!(
        "{what}: final horizontal error {:.3} m ({:.2} % of {:.1} m), max {:.3} m, final heading error {:.3}°, \
         stance fraction {:.3}, ZUPT applied/rejected/failed {:?}",
        r.final_horizontal,
        100.0 * r.final_horizontal / r.path,
        r.path,
        r.max_horizontal,
        r.final_heading_deg,
        r.stance_fraction,
        r.zupt,
    );
}

/// Always on: the whole square walk without rotation (≈ 6,000 samples at 100 Hz) on
/// the default EKF at DESIGN §6's defaults.
#[test]
fn square_walk_without_rotation_closes() {
    let w = sim_walk(RotationScheme::Off);
    let r = run_sim(&w, NavigatorConfig::default(), Ekf::new);
    print_sim("square walk, no rotation, EKF", &r);
    assert!(
        r.final_horizontal < FINAL_BOUND_NO_ROTATION,
        "{}",
        r.final_horizontal
    );
    assert!(
        r.final_heading_deg.abs() < HEADING_BOUND_DEG,
        "{}",
        r.final_heading_deg
    );
    // The detector found the stances and every ZUPT was used.
    assert!((0.2..0.6).contains(&r.stance_fraction));
    assert!(r.zupt.0 > 1000 && r.zupt.2 == 0);
}

/// Final horizontal error bound for the non-rotating lap, m. Measured 0.51 m (0.70 % of
/// the 72.8 m lap, seed 20240611), about what the measured 1.6° heading drift gives over
/// the 18 m sides (18.2 m × 0.028 rad ≈ 0.5 m): heading and the z-gyro bias are
/// unobservable under ZUPT without rotation (DESIGN §4). Bound ≈ 2× measured.
const FINAL_BOUND_NO_ROTATION: f64 = 1.0;
/// Heading drift bound over the lap, degrees (measured 1.6°; 3× margin for other seeds:
/// the gyro turn-on bias σ 0.2 °/s is unobservable in z for a minute).
const HEADING_BOUND_DEG: f64 = 5.0;

/// Always on: the other engines run the same navigator unchanged on the first 10 s.
#[test]
fn iterated_ekf_and_ukf_run_unchanged() {
    let w = sim_walk(RotationScheme::Off);
    let short = ImuLog::new(w.log.window(0.0, 10.0).to_vec(), "first 10 s").unwrap();
    let ned = LocalNed::new(w.origin);
    let start = ned.to_geodetic(&w.p_n[0]);
    let yaw0 = w.q_bn[0].euler_angles().2;
    let config = NavigatorConfig::default();
    let align = alignment_window(&short, 1.0);
    let ekf = PedestrianNavigator::new(config.clone(), align, start, yaw0)
        .unwrap()
        .run_log(&short)
        .unwrap();
    let iekf = PedestrianNavigator::with_engine(config.clone(), align, start, yaw0, |x, p| {
        Ekf::with_config(x, p, EkfConfig::iterated(5, 1e-10))
    })
    .unwrap()
    .run_log(&short)
    .unwrap();
    let ukf = PedestrianNavigator::with_engine(config, align, start, yaw0, Ukf::new)
        .unwrap()
        .run_log(&short)
        .unwrap();
    let end = short.len() - 1;
    let p_e = ekf.positions_ned();
    for (name, t) in [("iterated EKF", &iekf), ("UKF", &ukf)] {
        let p = t.positions_ned();
        let d = (p[end] - p_e[end]).norm();
        println!(
            "{name} vs EKF after 10 s: {d:.4} m apart; truth error EKF {:.4} m, {name} {:.4} m",
            (p_e[end] - w.p_n[end]).norm(),
            (p[end] - w.p_n[end]).norm()
        );
        assert_eq!(t.epochs.len(), short.len());
        assert!(d < 0.05, "{name}: {d}");
        assert!((p[end] - w.p_n[end]).xy().norm() < 0.3);
    }
}

/// Always on: typed input errors with the sample index, nothing silently dropped.
#[test]
fn bad_input_is_a_typed_error_with_the_index() {
    let f = Vector3::new(0.0, 0.0, -9.81);
    let still = |k: usize| ImuSample::new(k as f64 * 0.01, Vector3::zeros(), f);
    let align: Vec<_> = (0..=100).map(still).collect();
    let start = GeodeticPosition::from_degrees(52.0, 0.0, 0.0);
    let mut nav = PedestrianNavigator::new(NavigatorConfig::default(), &align, start, 0.0).unwrap();
    for k in 0..5 {
        nav.push(&still(k)).unwrap();
    }
    let mut nan = still(5);
    nan.f_ib_b.x = f64::NAN;
    assert_eq!(nav.push(&nan), Err(NavigatorError::NonFiniteSample { index: 5 }));
    assert_eq!(
        nav.push(&still(4)),
        Err(NavigatorError::NotIncreasing { index: 5 })
    );
    // Nothing changed: the stream goes on at index 5.
    let e = nav.push(&still(5)).unwrap().unwrap();
    assert_eq!(e.index, 5 - nav.latency());
    assert!(e.stance);
    assert!(matches!(
        e.events.first(),
        Some(NavEvent::Update { aid, .. }) if &**aid == "zupt"
    ));
    // A period that is too short or not still.
    let err = PedestrianNavigator::new(NavigatorConfig::default(), &align[..10], start, 0.0).unwrap_err();
    assert!(matches!(err, NavigatorError::Alignment(_)), "{err}");
    let mut kicked = align.clone();
    kicked[30].f_ib_b.x = 5.0;
    let err = PedestrianNavigator::new(NavigatorConfig::default(), &kicked, start, 0.0).unwrap_err();
    assert!(err.to_string().contains("sample 30"), "{err}");
}

/// Release only: the square walk spinning at 36 °/s about body y with the
/// platform-compensated detector, the (zero) lever-arm ZUPT and the perpendicular ZARU.
#[cfg(not(debug_assertions))]
#[test]
fn square_walk_with_rotation_stays_bounded() {
    let w = sim_walk(RotationScheme::Constant {
        rate: 36f64.to_radians(),
    });
    let config = NavigatorConfig {
        platform: Some(Platform::default()),
        zaru_sigma: Some(0.3f64.to_radians()),
        ..NavigatorConfig::default()
    };
    let r = run_sim(&w, config, Ekf::new);
    print_sim(
        "square walk, 36 °/s about y, compensated SHOE + perpendicular ZARU, EKF",
        &r,
    );
    assert!(
        r.final_horizontal < FINAL_BOUND_ROTATION,
        "{}",
        r.final_horizontal
    );
    assert!(r.max_horizontal < FINAL_BOUND_ROTATION);
    assert!(r.zupt.0 > 1000);
}

/// Bound for the rotating lap, m: measured final 0.07 m, max 0.65 m over the lap
/// (heading drift −0.56°); ≈ 2× the measured maximum.
#[cfg(not(debug_assertions))]
const FINAL_BOUND_ROTATION: f64 = 1.5;

/// OpenShoe's filter σ (per-sample process noise std, `P ← FPFᵀ + (Ts G) Q (Ts G)ᵀ`)
/// as a density: Ts² σ² per step = N² Ts ⇒ N = σ √Ts.
#[cfg(not(debug_assertions))]
fn openshoe_noise(sigma_acc: f64, sigma_gyro: f64, ts: f64) -> ImuNoise<f64> {
    ImuNoise::isotropic(
        sigma_gyro * ts.sqrt(),
        sigma_acc * ts.sqrt(),
        BiasModel::RandomConstant,
        BiasModel::RandomConstant,
    )
}

/// Bias priors: DESIGN §6's (loose for this walk) or tight ones that make the 15-state
/// filter close to OpenShoe's 9-state one (biases held near zero).
#[cfg(not(debug_assertions))]
fn with_bias_prior(mut config: NavigatorConfig, tight: bool) -> NavigatorConfig {
    if tight {
        config.initial.accel_bias = 0.005;
        config.initial.gyro_bias = 0.005f64.to_radians();
    }
    config
}

#[cfg(not(debug_assertions))]
#[test]
fn openshoe_figure_eight_closes() {
    use estim_sensors::logs::{openshoe, ReadOptions};
    let Some(path) = common::data_file("openshoe-adis16367-820hz/OpenShoeDataSet.txt") else {
        return;
    };
    let rec = openshoe::read(&path, &ReadOptions::default()).unwrap();
    let log = &rec.imu;
    let ts = 1.0 / log.nominal_rate_hz().unwrap();
    let start = GeodeticPosition::from_degrees(59.35, 18.07, 0.0);
    for tight in [false, true] {
        let mut config = NavigatorConfig {
            detector: SlidingDetector::openshoe(),
            noise: openshoe_noise(0.5, 0.5f64.to_radians(), ts),
            zupt_sigma: 0.01,
            ..NavigatorConfig::default()
        };
        // OpenShoe's initial σ (settings.m): position, velocity 1e-5, attitude 0.1°.
        config.initial.position = 1e-5;
        config.initial.velocity = 1e-5;
        config.initial.tilt = 0.1f64.to_radians();
        config.initial.yaw = 0.1f64.to_radians();
        let config = with_bias_prior(config, tight);
        let mut nav = PedestrianNavigator::from_log(config, log, start, 0.0).unwrap();
        let traj = nav.run_log(log).unwrap();
        let p = traj.positions_ned();
        let path: f64 = p.windows(2).map(|w| (w[1] - w[0]).xy().norm()).sum();
        let closure = (p[p.len() - 1] - p[0]).xy().norm();
        let z = traj.counts("zupt");
        let last = traj.epochs.last().unwrap();
        println!(
            "OpenShoe figure-eight, {} bias prior: closure {closure:.3} m over {path:.1} m = {:.2} % \
             (OpenShoe 0.56 %); of 80 m: {:.2} %; vertical {:.3} m; ZUPT applied/rejected/failed {z:?}; \
             b_g {:.3?} °/s, b_a {:.3?} m/s²",
            if tight { "tight" } else { "DESIGN §6" },
            100.0 * closure / path,
            100.0 * closure / 80.0,
            p[p.len() - 1].z - p[0].z,
            last.state.b_g.map(f64::to_degrees).as_slice(),
            last.state.b_a.as_slice(),
        );
        assert!((60.0..100.0).contains(&path), "{path}");
        let bound = if tight {
            OPENSHOE_CLOSURE_BOUND
        } else {
            OPENSHOE_LOOSE_BOUND
        };
        assert!(closure / 80.0 < bound, "{closure}");
        // Gate rejections are rare: the χ² gate does not starve the filter.
        assert!(z.1 * 20 < z.0, "{z:?}");
    }
}

/// Closure bound as a fraction of ~80 m for the tight bias prior: measured 0.45 m =
/// 0.57 % of the 79 m integrated path (OpenShoe's own 9-state filter: 0.56 %); bound
/// 1.5 %, ≈ 2.5× measured. The DESIGN §6 prior measured 2.54 m (2.97 %): with loose bias
/// priors the 15-state filter degrades on this walk (heading and the z-gyro bias are
/// unobservable under ZUPT, DESIGN §7); bounded loosely by [`OPENSHOE_LOOSE_BOUND`].
#[cfg(not(debug_assertions))]
const OPENSHOE_CLOSURE_BOUND: f64 = 0.015;
/// Closure bound for the DESIGN §6 bias prior, fraction of 80 m (measured 3.2 %).
#[cfg(not(debug_assertions))]
const OPENSHOE_LOOSE_BOUND: f64 = 0.06;

// The PyShoe VICON trials, the x-io loops, the OpenShoe figure-eight and the dual-foot
// walk against their accuracy targets, each with its sensor's committed setting, are in
// `tests/real_walks.rs` (the per-file threshold the PyShoe files carry is not read).

/// The x-io long walk (≈ 60 m closed loop, SOURCE.md), which does not start still:
/// the navigator finds its first still window, and the trajectory stays physical — no
/// position change between consecutive samples above 0.5 m — with the horizontal path
/// within 15 % of the stated 60 m, on the committed NGIMU setting
/// ([`estim_aiding::setups::xio_ngimu`]). Release only (28 k samples).
#[cfg(not(debug_assertions))]
#[test]
fn xio_long_walk_aligns_and_never_teleports() {
    use estim_sensors::logs::{xio, ReadOptions};
    let Some(path) = common::data_file("xio-ngimu-400hz/long_walk.csv") else {
        return;
    };
    let rec = xio::read(&path, &ReadOptions::repairing()).unwrap();
    let mut log = rec.imu;
    log.z_up_to_z_down().unwrap();
    let start = GeodeticPosition::from_degrees(51.45, -2.6, 0.0);
    // The committed NGIMU setting (recovery bound 0.5 m).
    let mut nav = estim_aiding::setups::xio_ngimu()
        .navigator(&log, start, 0.0)
        .unwrap();
    let traj = nav.run_log(&log).unwrap();
    let p = traj.positions_ned();
    let path: f64 = p.windows(2).map(|w| (w[1] - w[0]).xy().norm()).sum();
    let max_step = p.windows(2).map(|w| (w[1] - w[0]).norm()).fold(0.0, f64::max);
    let closure = (p[p.len() - 1] - p[0]).xy().norm();
    println!(
        "x-io long walk: aligned from sample {} (t = {:.3} s), {} epochs, path {path:.1} m (SOURCE ≈ 60 m), \
         closure {closure:.2} m, largest step between samples {max_step:.3} m, stance fraction {:.3}, \
         ZUPT {:?}, recoveries {}",
        traj.skipped.end,
        traj.epochs[0].t,
        traj.epochs.len(),
        traj.stance_fraction(),
        traj.counts("zupt"),
        traj.recoveries()
    );
    assert!(traj.skipped.end > 109, "{:?}", traj.skipped);
    assert!(max_step <= 0.5, "position jumped {max_step} m between samples");
    // Within 15 % of the stated loop (the forced-ZUPT navigator with the OpenShoe
    // detector made it 126 m).
    assert!((51.0..69.0).contains(&path), "path {path} m");
}
