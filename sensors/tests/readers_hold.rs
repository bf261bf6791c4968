//! Readers that hold: what used to get through a reader wrong — a merge of duplicate
//! time stamps that overflowed to ±∞, a value that overflowed in the unit conversion,
//! an interval longer than the largest float — is now a typed error naming file, line
//! and column, or a finite result; compressed MAT files read like plain ones.

// Test helpers return `LogError` by value; its size is deliberate (see `logs`).
#![allow(clippy::result_large_err)]

mod common;

use std::path::Path;

use common::{compress_elements, write, PyShoeData};
use estim_sensors::logs::{dualfoot, generic, pyshoe, xio, LogError, Position, ReadOptions};

const BIG: f64 = 1.7e308;

fn at(e: &LogError, path: &Path, line: u64, column: Option<usize>) {
    let loc = e.location();
    assert_eq!(loc.path, path, "{e}");
    assert_eq!(loc.line_number(), Some(line), "{e}");
    assert_eq!(loc.column(), column, "{e}");
    let shown = match column {
        Some(c) => format!("{}:{line}:{c}", path.display()),
        None => format!("{}:{line}", path.display()),
    };
    assert!(e.to_string().starts_with(&shown), "{e}");
}

const INC_HEADER: &str =
    "t_start[s],t_end[s],dtheta_x[rad],dtheta_y[rad],dtheta_z[rad],dv_x[m/s],dv_y[m/s],dv_z[m/s]";

#[test]
fn merging_duplicate_increments_of_huge_values_stays_finite() {
    let dir = tempfile::tempdir().unwrap();
    // Lines 3 and 4 share t_end = 0.02 with Δv_x = ±1.7e308 and +1.7e308.
    let text = format!(
        "{INC_HEADER}\n0,0.01,0,0,0,0,0,-0.098\n0.01,0.02,0,0,0,{BIG},0,-0.098\n\
         0.01,0.02,0,0,0,{BIG},1,-0.098\n0.02,0.03,0,0,0,-{BIG},0,-0.098\n0.02,0.03,0,0,0,-{BIG},2,-0.098\n0.03,0.04,0,0,0,0,0,-0.098\n"
    );
    let p = write(dir.path(), "inc.csv", &text);
    assert!(matches!(
        generic::read_increments(&p, &ReadOptions::default()),
        Err(LogError::DuplicateTimestamp { .. })
    ));
    let rec = generic::read_increments(&p, &ReadOptions::repairing()).unwrap();
    assert_eq!(rec.increments.len(), 4);
    assert_eq!(rec.report.merged_duplicates.len(), 2);
    for inc in &rec.increments {
        assert!(inc.is_finite(), "{inc:?}");
    }
    assert_eq!(rec.increments[1].dv_b.x, BIG);
    assert_eq!(rec.increments[1].dv_b.y, 0.5);
    assert_eq!(rec.increments[2].dv_b.x, -BIG);
}

#[test]
fn merging_duplicate_dualfoot_truth_rows_of_huge_values_stays_finite() {
    let dir = tempfile::tempdir().unwrap();
    let header = "time_index,pos_left_x,pos_left_y,pos_left_z,pos_right_x,pos_right_y,pos_right_z";
    let text = format!(
        "{header}\n0,0,0,0,0,0,0\n1,{BIG},{BIG},0,-{BIG},0,0\n1,{BIG},{BIG},1,-{BIG},0,0\n2,0,0,0,0,0,0\n"
    );
    let p = write(dir.path(), "gt.csv", &text);
    let truth = dualfoot::read_truth(&p, &ReadOptions::repairing()).unwrap();
    assert_eq!(truth.t.len(), 3);
    assert_eq!(truth.left[1].x, BIG);
    assert_eq!(truth.left[1].z, 0.5);
    assert_eq!(truth.right[1].x, -BIG);
    assert!(truth
        .left
        .iter()
        .chain(&truth.right)
        .all(|p| p.iter().all(|x| x.is_finite())));
}

const RATE_HEADER: &str = "t[s],gx[deg/s],gy[deg/s],gz[deg/s],ax[g],ay[g],az[g]";

#[test]
fn a_value_that_overflows_in_the_unit_conversion_names_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!("# c\n{RATE_HEADER}\n0,0,0,0,0,0,1\n0.01,0,0,0,0,1e308,1\n");
    let p = write(dir.path(), "g.csv", &text);
    match generic::read(&p, &ReadOptions::default()) {
        Err(e @ LogError::ConversionOverflow { .. }) => {
            at(&e, &p, 4, Some(6));
            assert!(e.to_string().contains("1e308 g overflows"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    // An x-io file: accelerometer in g.
    let xio_header = "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),\
                      Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)";
    let text = format!("{xio_header}\n0,0,0,0,0,0,1\n0.0025,0,0,0,-1.5e308,0,1\n");
    let p = write(dir.path(), "x.csv", &text);
    match xio::read(&p, &ReadOptions::default()) {
        Err(e @ LogError::ConversionOverflow { .. }) => at(&e, &p, 3, Some(5)),
        other => panic!("{other:?}"),
    }
    // A g value that makes every conversion overflow.
    let opts = ReadOptions {
        g_m_s2: 1e300,
        ..ReadOptions::default()
    };
    let text = format!("{RATE_HEADER}\n0,0,0,0,0,0,1e10\n");
    let p = write(dir.path(), "g2.csv", &text);
    match generic::read(&p, &opts) {
        Err(e @ LogError::ConversionOverflow { .. }) => at(&e, &p, 2, Some(7)),
        other => panic!("{other:?}"),
    }
}

#[test]
fn intervals_longer_than_the_largest_float_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!("{RATE_HEADER}\n-{BIG},0,0,0,0,0,1\n{BIG},0,0,0,0,0,1\n");
    let p = write(dir.path(), "t.csv", &text);
    match generic::read(&p, &ReadOptions::default()) {
        Err(e @ LogError::InvalidValue { .. }) => {
            at(&e, &p, 3, Some(1));
            assert!(e.to_string().contains("overflows"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    let text = format!("{INC_HEADER}\n-{BIG},{BIG},0,0,0,0,0,0\n");
    let p = write(dir.path(), "i.csv", &text);
    match generic::read_increments(&p, &ReadOptions::default()) {
        Err(e @ LogError::InvalidValue { .. }) => at(&e, &p, 2, Some(2)),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_truncated_last_line_is_reported_in_every_text_reader() {
    let dir = tempfile::tempdir().unwrap();
    // Generic: cut inside the last number's exponent, and a comment-free tail.
    let text = format!("{RATE_HEADER}\n0,0,0,0,0,0,1\n0.01,0,0,0,0,0,1e");
    let p = write(dir.path(), "g.csv", &text);
    match generic::read(&p, &ReadOptions::default()) {
        Err(e @ LogError::TruncatedLastLine { .. }) => at(&e, &p, 3, Some(7)),
        other => panic!("{other:?}"),
    }
    // A bad line followed by a comment is not the last line: an ordinary parse error.
    let text = format!("{RATE_HEADER}\n0,0,0,0,0,0,1\n0.01,0,0,0,0,0,1e\n# end");
    let p = write(dir.path(), "g2.csv", &text);
    match generic::read(&p, &ReadOptions::default()) {
        Err(e @ LogError::Parse { .. }) => at(&e, &p, 3, Some(7)),
        other => panic!("{other:?}"),
    }
    // Increments: fewer fields.
    let text = format!("{INC_HEADER}\n0,0.01,0,0,0,0,0,-0.098\n0.01,0.02,0,0");
    let p = write(dir.path(), "i.csv", &text);
    match generic::read_increments(&p, &ReadOptions::default()) {
        Err(LogError::TruncatedLastLine { detail, .. }) => assert_eq!(detail, "4 of 8 fields"),
        other => panic!("{other:?}"),
    }
    // Truth CSV: cut inside the row.
    let header = estim_sensors::logs::truth::TRUTH_HEADER.join(",");
    let text = format!("{header}\n0,1,2");
    let p = write(dir.path(), "truth.csv", &text);
    match estim_sensors::logs::truth::read_truth_csv(&p) {
        Err(e @ LogError::TruncatedLastLine { .. }) => at(&e, &p, 2, None),
        other => panic!("{other:?}"),
    }
}

#[test]
fn compressed_pyshoe_files_read_like_plain_ones() {
    let dir = tempfile::tempdir().unwrap();
    let plain = PyShoeData::new(30).bytes();
    let p0 = dir.path().join("plain.mat");
    std::fs::write(&p0, &plain).unwrap();
    let a = pyshoe::read(&p0, &ReadOptions::default()).unwrap();
    for (name, which) in [("all.mat", 0usize), ("odd.mat", 1)] {
        let bytes = compress_elements(&plain, |k| which == 0 || k % 2 == 1);
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        let b = pyshoe::read(&p, &ReadOptions::default()).unwrap();
        assert_eq!(a.imu.samples(), b.imu.samples(), "{name}");
        assert_eq!(a.truth, b.truth);
        assert_eq!(a.stance, b.stance);
        assert_eq!(a.metadata, b.metadata);
    }
}

#[test]
fn compressed_copies_of_the_real_pyshoe_files_read_like_the_originals() {
    let Some(src) = common::data_file("pyshoe-vicon-200hz/2017-11-27-11-14-52.mat") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(&src).unwrap();
    let p = dir.path().join("compressed.mat");
    std::fs::write(&p, compress_elements(&bytes, |_| true)).unwrap();
    let a = pyshoe::read(&src, &ReadOptions::default()).unwrap();
    let b = pyshoe::read(&p, &ReadOptions::default()).unwrap();
    assert_eq!(a.imu.samples(), b.imu.samples());
    assert_eq!(a.truth, b.truth);
    assert_eq!(a.stance, b.stance);
    assert_eq!(a.metadata, b.metadata);
}

#[test]
fn mat_structure_errors_name_variable_and_byte() {
    let dir = tempfile::tempdir().unwrap();
    let d = PyShoeData::new(20);
    let mut bytes = d.bytes();
    // The `gt` element (the second) declares 3 columns; make its dims 20 × 2^31-1.
    let gt_at = 128 + 8 + u32::from_le_bytes(bytes[132..136].try_into().unwrap()) as usize;
    let dims_at = gt_at + 8 + 16 + 8;
    bytes[dims_at + 4..dims_at + 8].copy_from_slice(&i32::MAX.to_le_bytes());
    let p = dir.path().join("dims.mat");
    std::fs::write(&p, &bytes).unwrap();
    match pyshoe::read(&p, &ReadOptions::default()) {
        Err(LogError::Shape {
            location, variable, ..
        }) => {
            assert_eq!(variable, "gt");
            assert_eq!(
                location.position,
                Position::Mat {
                    variable: Some("gt".into()),
                    offset: gt_at as u64,
                    inflated: None
                }
            );
        }
        other => panic!("{other:?}"),
    }
    // The real part of `gt` one element short.
    let mut bytes = d.bytes();
    let real_tag = gt_at + 8 + 16 + 16 + 16;
    assert_eq!(&bytes[real_tag..real_tag + 4], &9u32.to_le_bytes());
    bytes[real_tag + 4..real_tag + 8].copy_from_slice(&(8u32 * 59).to_le_bytes());
    let p = dir.path().join("short.mat");
    std::fs::write(&p, &bytes).unwrap();
    let e = pyshoe::read(&p, &ReadOptions::default()).unwrap_err();
    let shown = e.to_string();
    assert!(
        shown.contains(&format!("variable `gt`, byte {real_tag}")),
        "{shown}"
    );
}
