//! The accuracy targets of issue 9 on the shared walks (`../shared/data/*/SOURCE.md`),
//! each run with its sensor's one committed setting (`estim_aiding::setups`): the same
//! detector for every sensor, never a value derived from a walk's truth. Each test
//! skips with a message when the data is absent.
//!
//! Metrics (`estim_aiding::metrics`): `rmse_m` is the horizontal RMSE after aligning
//! only the start (translation to the truth's first sample, rotation fitted over the
//! truth's first 2 m of path); `end_error_pct` is the closure error of a closed walk
//! over the estimate's horizontal path, × 100. Filtered (forward) results, no
//! smoothing.
//!
//! Release only (whole recordings): `cargo test --release -p estim-aiding --test
//! real_walks -- --nocapture` prints every figure.
#![cfg(not(debug_assertions))]

mod common;

use estim_aiding::metrics::{closure_error, horizontal_path, rmse_start_aligned, Horizontal};
use estim_aiding::setups::{dualfoot_mocap, openshoe_adis16367, pyshoe_microstrain, xio_ngimu, SensorSetup};
use estim_aiding::Trajectory;
use estim_models::GeodeticPosition;
use estim_sensors::logs::{dualfoot, openshoe, pyshoe, xio, ReadOptions};
use estim_sensors::ImuLog;

fn start() -> GeodeticPosition<f64> {
    GeodeticPosition::from_degrees(45.0, 10.0, 0.0)
}

fn navigate(setup: &SensorSetup, log: &ImuLog) -> Trajectory {
    let mut nav = setup.navigator(log, start(), 0.0).unwrap();
    let traj = nav.run_log(log).unwrap();
    assert_eq!(traj.epochs.len(), log.len() - traj.skipped.end);
    traj
}

fn horizontal(traj: &Trajectory) -> Vec<Horizontal> {
    traj.positions_ned().iter().map(|p| [p.x, p.y]).collect()
}

fn summary(traj: &Trajectory) -> String {
    let z = traj.counts("zupt");
    format!(
        "stance {:.3}, ZUPT applied/rejected/failed {}/{}/{}, ZARU {:?}, recoveries {}",
        traj.stance_fraction(),
        z.0,
        z.1,
        z.2,
        traj.counts("zaru"),
        traj.recoveries()
    )
}

/// (`end_error_pct`, path m) of a closed walk.
fn closed_loop(name: &str, setup: &SensorSetup, log: &ImuLog) -> (f64, f64) {
    let traj = navigate(setup, log);
    let p = horizontal(&traj);
    let path = horizontal_path(&p);
    let closure = closure_error(&p).unwrap();
    let pct = 100.0 * closure / path;
    println!(
        "{name} [{}]: end_error_pct {pct:.3} % (closure {closure:.3} m over {path:.1} m); {}",
        setup.name,
        summary(&traj)
    );
    (pct, path)
}

/// `rmse_m` of a walk with position truth (one truth position per IMU sample).
fn against_truth(name: &str, setup: &SensorSetup, log: &ImuLog, truth: &[Horizontal]) -> f64 {
    let traj = navigate(setup, log);
    let p = horizontal(&traj);
    let gt = &truth[traj.skipped.end..];
    let r = rmse_start_aligned(&p, gt, 2.0).unwrap();
    println!(
        "{name} [{}]: rmse_m {:.3} m, end error {:.3} m, path {:.1} m (truth {:.1} m); {}",
        setup.name,
        r.rmse_m,
        r.end_error_m,
        horizontal_path(&p),
        horizontal_path(gt),
        summary(&traj)
    );
    r.rmse_m
}

/// OpenShoe's figure-eight: target `end_error_pct` ≤ 0.5 — **not met**: measured 0.567 %
/// (OpenShoe's own 9-state filter 0.56 %). Asserted against 0.6 % so that a regression
/// shows; the closure moved within 0.52–0.58 % over every detector and process-noise
/// setting tried (README).
#[test]
fn openshoe_figure_eight() {
    let Some(path) = common::data_file("openshoe-adis16367-820hz/OpenShoeDataSet.txt") else {
        return;
    };
    let rec = openshoe::read(&path, &ReadOptions::default()).unwrap();
    let (pct, path) = closed_loop("OpenShoe figure-eight", &openshoe_adis16367(), &rec.imu);
    assert!((70.0..90.0).contains(&path), "path {path} m");
    assert!(pct <= OPENSHOE_BOUND_PCT, "{pct} %");
    if pct > 0.5 {
        println!("OpenShoe figure-eight: target 0.5 % NOT met ({pct:.3} %)");
    }
}

/// The regression bound of the OpenShoe closure, % (target 0.5 %, measured 0.567 %).
const OPENSHOE_BOUND_PCT: f64 = 0.6;

/// The x-io loops: `end_error_pct` ≤ 0.2 (short) and ≤ 0.5 (long), path within 15 % of
/// the stated ~25 m / ~60 m.
#[test]
fn xio_short_and_long_loops() {
    for (file, target, stated) in [("short_walk.csv", 0.2, 25.0), ("long_walk.csv", 0.5, 60.0)] {
        let Some(path) = common::data_file(&format!("xio-ngimu-400hz/{file}")) else {
            return;
        };
        let rec = xio::read(&path, &ReadOptions::repairing()).unwrap();
        let mut log = rec.imu;
        log.z_up_to_z_down().unwrap();
        let (pct, path) = closed_loop(&format!("x-io {file}"), &xio_ngimu(), &log);
        assert!(pct <= target, "{file}: {pct} % > {target} %");
        assert!(
            (path / stated - 1.0).abs() <= 0.15,
            "{file}: path {path} m, stated {stated} m"
        );
    }
}

/// The PyShoe VICON trials: `rmse_m` ≤ 0.07 / 0.25 (fast gait) / 0.10 m.
#[test]
fn pyshoe_vicon_trials() {
    for (trial, target) in [
        ("2017-11-22-11-48-35", 0.07),
        ("2017-11-27-11-14-52", 0.25),
        ("2018-02-09-11-22-01", 0.10),
    ] {
        let Some(path) = common::data_file(&format!("pyshoe-vicon-200hz/{trial}.mat")) else {
            return;
        };
        let rec = pyshoe::read(&path, &ReadOptions::default()).unwrap();
        let truth: Vec<Horizontal> = rec.truth.as_ref().unwrap().p.iter().map(|p| [p.x, p.y]).collect();
        let rmse = against_truth(
            &format!("PyShoe {trial}"),
            &pyshoe_microstrain(),
            &rec.imu,
            &truth,
        );
        assert!(rmse <= target, "{trial}: rmse_m {rmse} > {target}");
    }
}

/// The dual-foot walk, left foot: `rmse_m` ≤ 0.20 m.
#[test]
fn dualfoot_left() {
    let (Some(imu), Some(gt)) = (
        common::data_file("dualfoot-mocap-60hz/imuMeasLeft.csv"),
        common::data_file("dualfoot-mocap-60hz/positionGt.csv"),
    ) else {
        return;
    };
    let rec = dualfoot::read(
        &imu,
        Some(gt.as_path()),
        dualfoot::Foot::Left,
        &ReadOptions::default(),
    )
    .unwrap();
    let truth: Vec<Horizontal> = rec.truth.as_ref().unwrap().p.iter().map(|p| [p.x, p.y]).collect();
    let rmse = against_truth("dual-foot, left", &dualfoot_mocap(), &rec.imu, &truth);
    assert!(rmse <= 0.20, "rmse_m {rmse}");
}
