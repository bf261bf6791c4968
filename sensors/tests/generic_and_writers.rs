//! The generic IMU CSV (header-declared columns and units), the IMU and trajectory
//! writers, and their round trips.

// Test helpers return `LogError` by value; its size is deliberate (see `logs`).
#![allow(clippy::result_large_err)]

mod common;

use approx::assert_relative_eq;
use common::{replace_field, swap_lines, write};
use estim_sensors::imu::{ImuLog, ImuSample};
use estim_sensors::logs::writer::{
    read_trajectory, write_imu_csv, write_imu_csv_file, write_trajectory, write_trajectory_file,
    TrajectoryRow, TRAJECTORY_HEADER,
};
use estim_sensors::logs::{generic, LogError, ReadOptions};
use estim_sensors::STANDARD_GRAVITY;
use nalgebra::{UnitQuaternion, Vector3};
use proptest::prelude::*;

fn opts() -> ReadOptions {
    ReadOptions::default()
}

#[test]
fn generic_csv_any_order_and_units_convert_to_si() {
    let dir = tempfile::tempdir().unwrap();
    let text = "# a comment before the header\n\
                az[g], t[ms], gx[deg/s], ay[mg], gyro_y[rad/s], f_x[m/s^2], omega_z[dps], stance[bool]\n\
                -1.0, 0, 90, 500, 0.1, 0.25, -180, 1\n\
                # a comment between data lines\n\
                -0.5, 10, 0, 0, 0, 0, 0, false\n";
    let p = write(dir.path(), "g.csv", text);
    let rec = generic::read(&p, &opts()).unwrap();
    assert_eq!(rec.imu.len(), 2);
    let s = rec.imu.samples()[0];
    assert_eq!(s.t, 0.0);
    assert_relative_eq!(
        s.omega_ib_b,
        Vector3::new(core::f64::consts::FRAC_PI_2, 0.1, -core::f64::consts::PI),
        epsilon = 1e-15
    );
    assert_relative_eq!(
        s.f_ib_b,
        Vector3::new(0.25, 0.5 * STANDARD_GRAVITY, -STANDARD_GRAVITY),
        epsilon = 1e-12
    );
    assert_relative_eq!(rec.imu.samples()[1].t, 0.01, epsilon = 1e-15);
    assert_eq!(rec.stance_labels("stance").unwrap().stance, vec![true, false]);
    assert!(rec.imu.nominal_rate_hz().is_none());
    // A different g constant for `g` columns.
    let rec = generic::read(
        &p,
        &ReadOptions {
            g_m_s2: 9.81,
            ..opts()
        },
    )
    .unwrap();
    assert_relative_eq!(rec.imu.samples()[0].f_ib_b.z, -9.81, epsilon = 1e-12);
}

const HEADER: &str = "t[s],gx[rad/s],gy[rad/s],gz[rad/s],ax[m/s^2],ay[m/s^2],az[m/s^2]";

fn generic_text(n: usize) -> String {
    let mut s = format!("{HEADER}\n");
    for i in 0..n {
        s += &format!(
            "{},0.01,0.02,0.03,0.1,0.2,{}\n",
            i as f64 * 0.01,
            -9.8 + 0.001 * i as f64
        );
    }
    s
}

fn err_at(r: Result<estim_sensors::logs::Recording, LogError>, line: u64, column: Option<usize>) -> LogError {
    let e = r.expect_err("expected an error");
    assert_eq!(e.location().line_number(), Some(line), "{e}");
    assert_eq!(e.location().column(), column, "{e}");
    e
}

#[test]
fn generic_csv_errors_name_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let good = generic_text(20);
    let read = |name: &str, text: &str| generic::read(write(dir.path(), name, text), &opts());
    let e = err_at(
        read("unit.csv", &good.replacen("gy[rad/s]", "gy[rev/min]", 1)),
        1,
        Some(3),
    );
    assert!(matches!(e, LogError::UnknownUnit { ref unit, .. } if unit == "rev/min"));
    let e = err_at(
        read("col.csv", &good.replacen("gy[rad/s]", "wy[rad/s]", 1)),
        1,
        Some(3),
    );
    assert!(matches!(e, LogError::UnknownColumn { ref name, .. } if name == "wy"));
    let e = err_at(
        read("nounit.csv", &good.replacen("gy[rad/s]", "gy", 1)),
        1,
        Some(3),
    );
    assert!(matches!(e, LogError::MissingUnit { .. }));
    let e = err_at(
        read("dupcol.csv", &good.replacen("gy[rad/s]", "gx[deg/s]", 1)),
        1,
        Some(3),
    );
    assert!(matches!(e, LogError::DuplicateColumn { .. }));
    let e = err_at(
        read(
            "stance.csv",
            &good.replacen("az[m/s^2]", "az[m/s^2],stance[int]", 1),
        ),
        1,
        Some(8),
    );
    assert!(matches!(e, LogError::UnknownUnit { .. }));
    let no_t: String = good
        .lines()
        .map(|l| l.split_once(',').unwrap().1.to_string() + "\n")
        .collect();
    let e = err_at(read("missing.csv", &no_t), 1, None);
    assert!(matches!(e, LogError::MissingColumn { ref name, .. } if name == "time"));
    let e = err_at(read("nan.csv", &replace_field(&good, 9, 6, "NaN")), 9, Some(6));
    assert!(matches!(e, LogError::NonFinite { .. }));
    let e = err_at(read("rev.csv", &swap_lines(&good, 5, 6)), 6, Some(1));
    assert!(matches!(e, LogError::NonMonotonic { .. }));
    let e = err_at(read("dup.csv", &replace_field(&good, 7, 1, "0.04")), 7, Some(1));
    assert!(matches!(e, LogError::DuplicateTimestamp { .. }));
    // Cut inside the last line (no final newline) vs. a short line ended by one.
    let e = err_at(read("trunc.csv", &(good.clone() + "0.2,0.01,0.02")), 22, None);
    assert!(matches!(e, LogError::TruncatedLastLine { ref detail, .. } if detail == "3 of 7 fields"));
    let e = err_at(read("short.csv", &(good.clone() + "0.2,0.01,0.02\n")), 22, None);
    assert!(matches!(
        e,
        LogError::ColumnCount {
            expected: 7,
            found: 3,
            ..
        }
    ));
    // Comment lines do not shift the line numbers reported, also for the line right
    // after them (the header here, then a data line after a comment with a quote).
    let commented = format!("# one\n# two\n{}", replace_field(&good, 4, 2, "x"));
    let e = err_at(read("comment.csv", &commented), 6, Some(2));
    assert!(matches!(e, LogError::Parse { .. }));
    let commented = format!(
        "# one\n# two, \"three\n{}",
        good.replacen("gy[rad/s]", "gy[rpm]", 1)
    );
    let e = err_at(read("comment_header.csv", &commented), 3, Some(3));
    assert!(matches!(e, LogError::UnknownUnit { .. }));
    let mut lines: Vec<String> = good.lines().map(str::to_string).collect();
    lines.insert(5, "# a comment, \"with a quote".to_string());
    lines[6] = replace_field(&(lines[6].clone() + "\n"), 1, 3, "inf")
        .trim_end()
        .to_string();
    let e = err_at(read("comment_data.csv", &(lines.join("\n") + "\n")), 7, Some(3));
    assert!(matches!(e, LogError::NonFinite { .. }));
    assert!(matches!(
        read("empty.csv", "# only a comment\n"),
        Err(LogError::Empty { .. })
    ));
    assert!(matches!(
        read("header_only.csv", &format!("{HEADER}\n")),
        Err(LogError::Empty { .. })
    ));
}

fn log_from(ts: &[f64], vals: &[[f64; 6]]) -> ImuLog {
    let s = ts
        .iter()
        .zip(vals)
        .map(|(&t, v)| ImuSample::new(t, Vector3::new(v[0], v[1], v[2]), Vector3::new(v[3], v[4], v[5])))
        .collect();
    ImuLog::new(s, "test").unwrap()
}

#[test]
fn imu_writer_output_is_the_documented_format() {
    let log = log_from(
        &[0.0, 0.5],
        &[
            [0.1, 0.2, 0.3, 1.0, 2.0, -9.8],
            [1e-9, -2.5e-7, 0.0, 3.0, 4.0, 5.0],
        ],
    );
    let mut buf = Vec::new();
    write_imu_csv(
        &mut buf,
        &log,
        Some(&[true, false]),
        &["scenario square-walk\nseed 7"],
    )
    .unwrap();
    let text = String::from_utf8(buf).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "# scenario square-walk");
    assert_eq!(lines[1], "# seed 7");
    assert_eq!(
        lines[2],
        "t[s],omega_x[rad/s],omega_y[rad/s],omega_z[rad/s],f_x[m/s^2],f_y[m/s^2],f_z[m/s^2],stance[bool]"
    );
    assert_eq!(lines[3], "0,0.1,0.2,0.3,1,2,-9.8,1");
    assert_eq!(lines.len(), 5);
    let mut buf = Vec::new();
    assert!(matches!(
        write_imu_csv(&mut buf, &log, Some(&[true]), &[]),
        Err(LogError::InvalidArgument { .. })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Writing a log in the generic format and reading it back gives it back bit for bit.
    #[test]
    fn imu_csv_round_trip(
        steps in prop::collection::vec(1e-6f64..0.1, 1..40),
        vals in prop::collection::vec(prop::array::uniform6(-1e3f64..1e3), 40),
        stance in prop::collection::vec(any::<bool>(), 40),
        t0 in -10.0f64..10.0,
    ) {
        let mut ts = vec![t0];
        for dt in &steps {
            let next = ts.last().unwrap() + dt;
            ts.push(next);
        }
        let n = ts.len().min(vals.len());
        let log = log_from(&ts[..n], &vals[..n]);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("imu.csv");
        write_imu_csv_file(&p, &log, Some(&stance[..n]), &["round trip"]).unwrap();
        let rec = generic::read(&p, &ReadOptions::default()).unwrap();
        prop_assert_eq!(rec.imu.samples(), log.samples());
        prop_assert_eq!(&rec.stance_labels("stance").unwrap().stance, &stance[..n].to_vec());
    }

    /// Trajectory CSV: positions, velocities and time come back exactly, angles to within
    /// the degree ↔ radian rounding.
    #[test]
    fn trajectory_round_trip(
        rows in prop::collection::vec(
            (prop::array::uniform3(-1e4f64..1e4), prop::array::uniform3(-10f64..10.0),
             -3.1f64..3.1, -1.5f64..1.5, -3.1f64..3.1),
            1..30),
    ) {
        let traj: Vec<TrajectoryRow> = rows
            .iter()
            .enumerate()
            .map(|(k, (p, v, roll, pitch, yaw))| TrajectoryRow {
                t: k as f64 * 0.01,
                p_n: Vector3::from(*p),
                v_n: Vector3::from(*v),
                roll: *roll,
                pitch: *pitch,
                yaw: *yaw,
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("traj.csv");
        write_trajectory_file(&p, &traj).unwrap();
        let back = read_trajectory(&p).unwrap();
        prop_assert_eq!(back.len(), traj.len());
        for (a, b) in traj.iter().zip(&back) {
            prop_assert_eq!(a.t, b.t);
            prop_assert_eq!(a.p_n, b.p_n);
            prop_assert_eq!(a.v_n, b.v_n);
            for (x, y) in [(a.roll, b.roll), (a.pitch, b.pitch), (a.yaw, b.yaw)] {
                prop_assert!((x - y).abs() <= 1e-15 * x.abs().max(1.0), "{} vs {}", x, y);
            }
        }
    }
}

#[test]
fn trajectory_header_units_and_attitude() {
    let q = UnitQuaternion::from_euler_angles(0.1, -0.2, 2.5);
    let row =
        TrajectoryRow::from_attitude(1.5, Vector3::new(1.0, 2.0, -0.5), Vector3::new(0.1, 0.0, 0.0), &q);
    assert_relative_eq!(row.yaw, 2.5, epsilon = 1e-12);
    assert_relative_eq!(row.pitch, -0.2, epsilon = 1e-12);
    assert!(row.attitude().angle_to(&q) < 1e-12);
    let mut buf = Vec::new();
    write_trajectory(&mut buf, &[row]).unwrap();
    let text = String::from_utf8(buf).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), TRAJECTORY_HEADER.join(","));
    assert_eq!(
        lines
            .next()
            .unwrap()
            .split(',')
            .map(|f| f.parse::<f64>().unwrap())
            .collect::<Vec<_>>()[7..],
        [
            row.roll.to_degrees(),
            row.pitch.to_degrees(),
            row.yaw.to_degrees()
        ]
    );
    // An empty trajectory still has its header.
    let mut buf = Vec::new();
    write_trajectory(&mut buf, &[]).unwrap();
    assert_eq!(
        String::from_utf8(buf).unwrap().trim_end(),
        TRAJECTORY_HEADER.join(",")
    );
    // Non-finite output is refused.
    let bad = TrajectoryRow {
        v_n: Vector3::new(0.0, f64::NAN, 0.0),
        ..row
    };
    match write_trajectory(&mut Vec::new(), &[row, bad]) {
        Err(LogError::NonFiniteOutput {
            row: 1,
            field: "v_e_m_s",
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn trajectory_reader_errors() {
    let dir = tempfile::tempdir().unwrap();
    let rows: Vec<TrajectoryRow> = (0..5)
        .map(|k| TrajectoryRow {
            t: k as f64,
            p_n: Vector3::new(k as f64, 0.0, 0.0),
            v_n: Vector3::zeros(),
            roll: 0.0,
            pitch: 0.0,
            yaw: 0.0,
        })
        .collect();
    let mut buf = Vec::new();
    write_trajectory(&mut buf, &rows).unwrap();
    let good = String::from_utf8(buf).unwrap();
    let p = write(dir.path(), "hdr.csv", &good.replacen("p_e_m", "p_e_ft", 1));
    match read_trajectory(&p) {
        Err(LogError::BadHeader { location, found, .. }) => {
            assert_eq!((location.line_number(), location.column()), (Some(1), Some(3)));
            assert_eq!(found, "p_e_ft");
        }
        other => panic!("{other:?}"),
    }
    let p = write(dir.path(), "rev.csv", &swap_lines(&good, 3, 4));
    match read_trajectory(&p) {
        Err(LogError::NonMonotonic { location, .. }) => assert_eq!(location.line_number(), Some(4)),
        other => panic!("{other:?}"),
    }
    let p = write(dir.path(), "nan.csv", &replace_field(&good, 5, 9, "nan"));
    match read_trajectory(&p) {
        Err(LogError::NonFinite { location, .. }) => assert_eq!(location.column(), Some(9)),
        other => panic!("{other:?}"),
    }
}
