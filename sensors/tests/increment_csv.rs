//! The increment form of the generic CSV: the writer's output reads back bit for bit,
//! other units convert to SI, and bad files — the other form, empty or overlapping
//! intervals, NaN, a truncated line, reversed or duplicate time stamps — are typed
//! errors naming line and column; time no increment covers is reported.

// Test helpers return `LogError` by value; its size is deliberate (see `logs`).
#![allow(clippy::result_large_err)]

mod common;

use approx::assert_relative_eq;
use common::{replace_field, swap_lines, write};
use estim_sensors::logs::generic::{self, IncrementRecording};
use estim_sensors::logs::writer::{
    write_imu_csv, write_increment_csv, write_increment_csv_file, INCREMENT_CSV_HEADER,
};
use estim_sensors::logs::{LogError, ReadOptions};
use estim_sensors::simulator::{RotationScheme, Scenario};
use estim_sensors::ImuIncrementSample;
use nalgebra::Vector3;
use proptest::prelude::*;

fn opts() -> ReadOptions {
    ReadOptions::default()
}

fn read(dir: &std::path::Path, name: &str, text: &str) -> Result<IncrementRecording, LogError> {
    generic::read_increments(write(dir, name, text), &opts())
}

/// 30 increments of a spinning square walk at 50 Hz, as the writer writes them.
fn sample_text() -> (Vec<ImuIncrementSample>, String) {
    let sc = Scenario::square_walk()
        .rate_hz(50.0)
        .rotation(RotationScheme::Constant { rate: 1.0 })
        .build()
        .unwrap();
    let incs: Vec<ImuIncrementSample> = sc.imu_increments().skip(100).take(30).collect();
    let mut buf = Vec::new();
    write_increment_csv(&mut buf, &incs, None, &["30 increments"]).unwrap();
    (incs, String::from_utf8(buf).unwrap())
}

#[test]
fn simulator_increments_round_trip_with_stance() {
    let sc = Scenario::square_walk().rate_hz(100.0).build().unwrap();
    let incs: Vec<ImuIncrementSample> = sc.imu_increments().collect();
    let truth: Vec<bool> = sc.samples().map(|s| s.stance).collect();
    let stance: Vec<bool> = truth.windows(2).map(|w| w[0] && w[1]).collect();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("inc.csv");
    write_increment_csv_file(&p, &incs, Some(&stance), &["a\nb"]).unwrap();
    let text = std::fs::read_to_string(&p).unwrap();
    let header = text.lines().nth(2).unwrap();
    assert_eq!(header, INCREMENT_CSV_HEADER.join(",") + ",stance[bool]");
    let rec = generic::read_increments(&p, &opts()).unwrap();
    assert_eq!(rec.increments, incs);
    assert_eq!(rec.stance_labels("stance").unwrap().stance, stance);
    assert!(rec.uncovered.is_empty() && rec.report.gaps.is_empty());
    assert_eq!(rec.report.samples, sc.sample_count() - 1);
    assert_eq!(rec.report.format, "generic increment CSV");
}

#[test]
fn units_order_and_aliases_convert_to_si() {
    let dir = tempfile::tempdir().unwrap();
    let text = "# other units, any order\n\
                dv_z[mm/s], t_end[ms], delta_theta_x[deg], dtheta_y[rad], dtheta_z[°], dv_x[m/s], t_start[ms], delta_v_y[mm/s]\n\
                -98.0665, 10, 0.5, 0.001, -1, 0.002, 0, 3\n\
                -98.0, 20, 0, 0, 0, 0, 10, 0\n";
    let rec = read(dir.path(), "u.csv", text).unwrap();
    let a = rec.increments[0];
    assert_eq!((a.t_start, a.t_end), (0.0, 0.01));
    assert_relative_eq!(
        a.dtheta_b,
        Vector3::new(0.5f64.to_radians(), 0.001, -(1f64.to_radians())),
        epsilon = 1e-16
    );
    assert_relative_eq!(a.dv_b, Vector3::new(0.002, 0.003, -0.0980665), epsilon = 1e-16);
    assert_relative_eq!(rec.increments[1].t_start, 0.01, epsilon = 1e-16);
    assert!(rec.stance.is_empty());
}

fn err_at(r: Result<IncrementRecording, LogError>, line: u64, column: Option<usize>) -> LogError {
    let e = r.expect_err("expected an error");
    assert_eq!(e.location().line_number(), Some(line), "{e}");
    assert_eq!(e.location().column(), column, "{e}");
    e
}

#[test]
fn bad_increment_files_name_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let (_, good) = sample_text();
    let read = |name: &str, text: &str| read(dir.path(), name, text);
    // Line 1 comment, 2 header, data from line 3 (t_start, t_end in columns 1, 2).
    let e = err_at(read("nan.csv", &replace_field(&good, 9, 6, "NaN")), 9, Some(6));
    assert!(matches!(e, LogError::NonFinite { ref field, .. } if field == "dv_x"));
    let e = err_at(read("rev.csv", &swap_lines(&good, 10, 11)), 11, Some(2));
    assert!(matches!(e, LogError::NonMonotonic { .. }));
    let t_end_10 = good
        .lines()
        .nth(9)
        .unwrap()
        .split(',')
        .nth(1)
        .unwrap()
        .to_string();
    let dup = replace_field(&replace_field(&good, 11, 2, &t_end_10), 11, 1, "0");
    let e = err_at(read("dup.csv", &dup), 11, Some(2));
    assert!(matches!(e, LogError::DuplicateTimestamp { .. }));
    let e = err_at(read("trunc.csv", &(good.clone() + "2.62,2.64,0.1")), 33, None);
    assert!(matches!(e, LogError::TruncatedLastLine { ref detail, .. } if detail == "3 of 8 fields"));
    let e = err_at(read("short.csv", &(good.clone() + "2.62,2.64,0.1\n")), 33, None);
    assert!(matches!(
        e,
        LogError::ColumnCount {
            expected: 8,
            found: 3,
            ..
        }
    ));
    // t_end before t_start on one row.
    let t_start_12 = good
        .lines()
        .nth(11)
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .to_string();
    let e = err_at(
        read("empty.csv", &replace_field(&good, 12, 2, &t_start_12)),
        12,
        Some(2),
    );
    assert!(matches!(e, LogError::EmptyInterval { .. }));
    // An interval starting half-way into the previous one.
    let l14: Vec<f64> = good
        .lines()
        .nth(13)
        .unwrap()
        .split(',')
        .map(|f| f.parse().unwrap())
        .collect();
    let early = (l14[0] - 0.01).to_string();
    let e = err_at(
        read("overlap.csv", &replace_field(&good, 14, 1, &early)),
        14,
        Some(1),
    );
    assert!(matches!(e, LogError::OverlappingIntervals { .. }));
    // A rate file and an increment file given to the other reader.
    let e = err_at(
        read(
            "rates.csv",
            "t[s],gx[rad/s],gy[rad/s],gz[rad/s],ax[g],ay[g],az[g]\n0,0,0,0,0,0,1\n",
        ),
        1,
        Some(1),
    );
    assert!(matches!(e, LogError::WrongForm { form: "rate", .. }), "{e}");
    let e = generic::read(write(dir.path(), "inc.csv", &good), &opts()).unwrap_err();
    assert!(
        matches!(
            e,
            LogError::WrongForm {
                form: "increment",
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(
        (e.location().line_number(), e.location().column()),
        (Some(2), Some(1))
    );
    assert!(e.to_string().contains("generic::read_increments"), "{e}");
    // Header problems.
    let e = err_at(
        read("unit.csv", &good.replacen("dtheta_y[rad]", "dtheta_y[rpm]", 1)),
        2,
        Some(4),
    );
    assert!(matches!(e, LogError::UnknownUnit { .. }));
    let e = err_at(
        read("vunit.csv", &good.replacen("dv_z[m/s]", "dv_z[km/h]", 1)),
        2,
        Some(8),
    );
    assert!(matches!(e, LogError::UnknownUnit { .. }));
    let no_start: String = good
        .lines()
        .map(|l| if l.starts_with('#') { l.to_string() } else { l.split_once(',').unwrap().1.to_string() } + "\n")
        .collect();
    let e = err_at(read("missing.csv", &no_start), 2, None);
    assert!(matches!(e, LogError::MissingColumn { ref name, .. } if name == "interval start"));
    let e = err_at(
        read("twice.csv", &good.replacen("dv_x[m/s]", "dv_y[mm/s]", 1)),
        2,
        Some(7),
    );
    assert!(matches!(e, LogError::DuplicateColumn { .. }));
    assert!(matches!(
        read("nodata.csv", &format!("{}\n", INCREMENT_CSV_HEADER.join(","))),
        Err(LogError::Empty { .. })
    ));
}

#[test]
fn uncovered_time_and_repairs_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let (incs, good) = sample_text();
    // Drop the interval on line 15: the time it covered is reported, nothing else.
    let mut lines: Vec<&str> = good.lines().collect();
    lines.remove(14);
    let rec = read(dir.path(), "hole.csv", &(lines.join("\n") + "\n")).unwrap();
    assert_eq!(rec.increments.len(), 29);
    assert_eq!(rec.uncovered.len(), 1);
    let hole = rec.uncovered[0];
    assert_eq!((hole.record, hole.index), (15, 12));
    assert_eq!((hole.t_before, hole.t_after), (incs[12].t_start, incs[12].t_end));
    // An exact duplicate row is an error by default and dropped (and listed) on request.
    let mut lines: Vec<&str> = good.lines().collect();
    lines.insert(8, lines[7]);
    let dup = lines.join("\n") + "\n";
    assert!(matches!(
        read(dir.path(), "dup.csv", &dup),
        Err(LogError::DuplicateTimestamp { .. })
    ));
    let rec =
        generic::read_increments(write(dir.path(), "dup.csv", &dup), &ReadOptions::repairing()).unwrap();
    assert_eq!(rec.increments, incs);
    assert_eq!(rec.report.dropped_duplicates, vec![9]);
}

#[test]
fn writer_refuses_what_the_reader_would_reject() {
    let (mut incs, _) = sample_text();
    let mut buf = Vec::new();
    assert!(matches!(
        write_increment_csv(&mut buf, &incs, Some(&[true]), &[]),
        Err(LogError::InvalidArgument { .. })
    ));
    incs.swap(3, 4);
    assert!(matches!(
        write_increment_csv(&mut buf, &incs, None, &[]),
        Err(LogError::InvalidArgument { .. })
    ));
    incs.swap(3, 4);
    incs[7].dv_b.z = f64::NAN;
    match write_increment_csv(&mut buf, &incs, None, &[]) {
        Err(LogError::NonFiniteOutput { row, field, .. }) => assert_eq!((row, field), (7, "dv_z[m/s]")),
        other => panic!("{other:?}"),
    }
    assert!(buf.is_empty(), "nothing is written for refused input");
    // The rate writer's output is not an increment file.
    let log = Scenario::square_walk()
        .rate_hz(10.0)
        .build()
        .unwrap()
        .imu_log()
        .unwrap();
    write_imu_csv(&mut buf, &log, None, &[]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let text = String::from_utf8(buf).unwrap();
    assert!(matches!(
        read(dir.path(), "r.csv", &text),
        Err(LogError::WrongForm { .. })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Any ordered, contiguous or gapped, sequence of increments reads back bit for bit.
    #[test]
    fn increment_csv_round_trip(
        steps in prop::collection::vec((1e-6f64..0.1, 0u8..4), 1..40),
        vals in prop::collection::vec(prop::array::uniform6(-1e3f64..1e3), 40),
        t0 in -10.0f64..10.0,
    ) {
        let mut t = t0;
        let mut incs = Vec::new();
        for ((dt, hole), v) in steps.iter().zip(&vals) {
            // One interval in four starts after a hole.
            if *hole == 0 {
                t += dt;
            }
            let end = t + dt;
            incs.push(ImuIncrementSample::new(t, end, Vector3::new(v[0], v[1], v[2]), Vector3::new(v[3], v[4], v[5])));
            t = end;
        }
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("inc.csv");
        write_increment_csv_file(&p, &incs, None, &[]).unwrap();
        let rec = generic::read_increments(&p, &ReadOptions::default()).unwrap();
        prop_assert_eq!(&rec.increments, &incs);
        let holes = steps.iter().skip(1).filter(|(_, h)| *h == 0).count();
        prop_assert_eq!(rec.uncovered.len(), holes);
    }
}
