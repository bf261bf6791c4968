//! Corrupted copies of each format, written to a temp dir, give the right typed error
//! with the right file, line (or MAT element) and column. Synthetic files always; copies
//! of the real files as well when ../shared/data is present.

mod common;

use std::path::Path;

use common::{head, line_of, replace_field, replace_line, swap_lines, write, PyShoeData};
use estim_sensors::logs::{dualfoot, openshoe, pyshoe, xio, LogError, Position, ReadOptions};

fn opts() -> ReadOptions {
    ReadOptions::default()
}

/// Asserts the error's location is `path` at `line` (and `column` if given).
fn at(e: &LogError, path: &Path, line: u64, column: Option<usize>) {
    let loc = e.location();
    assert_eq!(loc.path, path, "{e}");
    assert_eq!(loc.line_number(), Some(line), "{e}");
    if column.is_some() {
        assert_eq!(loc.column(), column, "{e}");
    }
}

// ---------- OpenShoe ----------

fn openshoe_text(n: usize) -> String {
    (0..n)
        .map(|i| {
            format!(
                "0.1,-0.4,{},0.001,-0.002,{}\r\n",
                9.8 + 0.001 * i as f64,
                0.0001 * i as f64
            )
        })
        .collect()
}

#[test]
fn openshoe_corruptions() {
    let dir = tempfile::tempdir().unwrap();
    let good = openshoe_text(50);
    let p = write(dir.path(), "ok.txt", &good);
    let rec = openshoe::read(&p, &opts()).unwrap();
    assert_eq!(rec.imu.len(), 50);
    assert_eq!(rec.imu.samples()[49].t, 49.0 / 820.0);

    // Truncated last line.
    let p = write(dir.path(), "trunc.txt", &(head(&good, 49) + "0.1,-0.4,9.8"));
    match openshoe::read(&p, &opts()) {
        Err(e @ LogError::TruncatedLastLine { .. }) => {
            at(&e, &p, 50, None);
            assert!(e.to_string().contains("truncated last line"), "{e}");
            assert!(e.to_string().contains("3 of 6 fields"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    // The same short line ended by a newline is a short line, not a cut file.
    let p = write(dir.path(), "short.txt", &(head(&good, 49) + "0.1,-0.4,9.8\n"));
    match openshoe::read(&p, &opts()) {
        Err(
            e @ LogError::ColumnCount {
                expected: 6,
                found: 3,
                ..
            },
        ) => at(&e, &p, 50, None),
        other => panic!("{other:?}"),
    }
    // Cut inside a number's exponent: the field is named.
    let p = write(dir.path(), "cut.txt", &(head(&good, 49) + "0.1,-0.4,9.8,1,2,3e"));
    match openshoe::read(&p, &opts()) {
        Err(e @ LogError::TruncatedLastLine { .. }) => at(&e, &p, 50, Some(6)),
        other => panic!("{other:?}"),
    }
    // A complete last line without a newline is read.
    let whole = good.trim_end().to_string();
    let p = write(dir.path(), "whole.txt", &whole);
    assert_eq!(openshoe::read(&p, &opts()).unwrap().imu.len(), 50);
    // NaN in column 4 of line 20.
    let p = write(dir.path(), "nan.txt", &replace_field(&good, 20, 4, "NaN"));
    match openshoe::read(&p, &opts()) {
        Err(e @ LogError::NonFinite { .. }) => at(&e, &p, 20, Some(4)),
        other => panic!("{other:?}"),
    }
    // Infinity and garbage.
    let p = write(dir.path(), "inf.txt", &replace_field(&good, 7, 1, "-inf"));
    assert!(matches!(
        openshoe::read(&p, &opts()),
        Err(LogError::NonFinite { .. })
    ));
    let p = write(dir.path(), "bad.txt", &replace_field(&good, 33, 6, "0.0x1"));
    match openshoe::read(&p, &opts()) {
        Err(e @ LogError::Parse { .. }) => {
            at(&e, &p, 33, Some(6));
            assert!(e.to_string().contains("w_z"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    // Empty and missing files.
    let p = write(dir.path(), "empty.txt", "");
    assert!(matches!(openshoe::read(&p, &opts()), Err(LogError::Empty { .. })));
    let missing = dir.path().join("nope.txt");
    match openshoe::read(&missing, &opts()) {
        Err(LogError::Io { location, .. }) => assert_eq!(location.path, missing),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        openshoe::read_with_rate(dir.path().join("ok.txt"), 0.0, &opts()),
        Err(LogError::InvalidArgument { .. })
    ));
}

// ---------- x-io ----------

const XIO_HEADER: &str = "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),\
Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)";

fn xio_text(n: usize) -> String {
    let mut s = format!("{XIO_HEADER}\n");
    for i in 0..n {
        s += &format!(
            "{},{},-0.7,0.2,-0.49,0.24,{}\n",
            i as f64 * 0.0025,
            0.01 * i as f64,
            0.83 + 1e-4 * i as f64
        );
    }
    s
}

#[test]
fn xio_corruptions() {
    let dir = tempfile::tempdir().unwrap();
    let good = xio_text(60);
    let p = write(dir.path(), "ok.csv", &good);
    let rec = xio::read(&p, &opts()).unwrap();
    assert_eq!(rec.imu.len(), 60);
    assert!((rec.imu.samples()[1].omega_ib_b.x - 0.01f64.to_radians()).abs() < 1e-15);

    let p = write(dir.path(), "trunc.csv", &(head(&good, 60) + "0.15,0.5,-0.7"));
    match xio::read(&p, &opts()) {
        Err(e @ LogError::TruncatedLastLine { .. }) => at(&e, &p, 61, None),
        other => panic!("{other:?}"),
    }
    let p = write(dir.path(), "nan.csv", &replace_field(&good, 10, 3, "nan"));
    match xio::read(&p, &opts()) {
        Err(e @ LogError::NonFinite { .. }) => {
            at(&e, &p, 10, Some(3));
            assert!(e.to_string().contains("Gyroscope Y (deg/s)"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    // Reversed time stamps: lines 30 and 31 swapped → line 31 goes back.
    let p = write(dir.path(), "rev.csv", &swap_lines(&good, 30, 31));
    for o in [opts(), ReadOptions::repairing()] {
        match xio::read(&p, &o) {
            Err(e @ LogError::NonMonotonic { .. }) => at(&e, &p, 31, Some(1)),
            other => panic!("{other:?}"),
        }
    }
    // An exact duplicate row: error by default, dropped and reported on request.
    let dup = replace_line(&good, 20, &line_of(&good, 19));
    let p = write(dir.path(), "dup.csv", &dup);
    match xio::read(&p, &opts()) {
        Err(e @ LogError::DuplicateTimestamp { .. }) => at(&e, &p, 20, Some(1)),
        other => panic!("{other:?}"),
    }
    let rec = xio::read(
        &p,
        &ReadOptions {
            gap_factor: 1.5,
            ..ReadOptions::repairing()
        },
    )
    .unwrap();
    assert_eq!(rec.imu.len(), 59);
    assert_eq!(rec.report.dropped_duplicates, vec![20]);
    // The removed sample leaves a 5 ms interval: a reported gap at line 21.
    assert_eq!(rec.report.gaps.len(), 1);
    assert_eq!(rec.report.gaps[0].record, 21);
    // Same time, different data: merged by averaging, reported.
    let t19 = line_of(&good, 19).split(',').next().unwrap().to_string();
    let conflict = replace_line(&good, 20, &format!("{t19},1.0,-0.7,0.2,-0.49,0.24,0.83"));
    let p = write(dir.path(), "conflict.csv", &conflict);
    assert!(matches!(
        xio::read(&p, &opts()),
        Err(LogError::DuplicateTimestamp { .. })
    ));
    let rec = xio::read(&p, &ReadOptions::repairing()).unwrap();
    assert_eq!(rec.imu.len(), 59);
    assert!(rec.report.dropped_duplicates.is_empty());
    assert_eq!(rec.report.merged_duplicates.len(), 1);
    assert_eq!(rec.report.merged_duplicates[0].records, vec![19, 20]);
    // Line 19 is sample 17 (line 2 is sample 0), ω_x = 0.17 °/s there.
    let merged = rec.imu.samples()[17];
    assert!((merged.omega_ib_b.x - (0.5 * (0.17 + 1.0f64)).to_radians()).abs() < 1e-12);
    // Unknown unit in the header.
    let p = write(
        dir.path(),
        "unit.csv",
        &good.replacen("Gyroscope X (deg/s)", "Gyroscope X (rpm)", 1),
    );
    match xio::read(&p, &opts()) {
        Err(e @ LogError::UnknownUnit { .. }) => {
            at(&e, &p, 1, Some(2));
            assert!(e.to_string().contains("rpm"));
        }
        other => panic!("{other:?}"),
    }
    // Extra NGIMU columns are ignored and listed; a bad g constant is refused.
    let with_mag: String = good
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                format!("{l},Magnetometer X (uT)\n")
            } else {
                format!("{l},21.5\n")
            }
        })
        .collect();
    let p = write(dir.path(), "mag.csv", &with_mag);
    let rec = xio::read(&p, &opts()).unwrap();
    assert_eq!(
        rec.report.ignored_columns,
        vec!["Magnetometer X (uT)".to_string()]
    );
    assert_eq!(rec.imu.len(), 60);
    let bad_g = ReadOptions {
        g_m_s2: -9.8,
        ..opts()
    };
    assert!(matches!(
        xio::read(&p, &bad_g),
        Err(LogError::InvalidArgument { .. })
    ));
    // A missing column.
    let no_az: String = good
        .lines()
        .map(|l| l.rsplit_once(',').unwrap().0.to_string() + "\n")
        .collect::<String>();
    let p = write(dir.path(), "missing.csv", &no_az);
    assert!(matches!(
        xio::read(&p, &opts()),
        Err(LogError::MissingColumn { .. })
    ));
}

// ---------- PyShoe ----------

#[test]
fn pyshoe_synthetic_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let d = PyShoeData::new(40);
    let p = dir.path().join("ok.mat");
    std::fs::write(&p, d.bytes()).unwrap();
    let rec = pyshoe::read(&p, &opts()).unwrap();
    assert_eq!(rec.imu.len(), 40);
    let s = rec.imu.samples()[7];
    assert_eq!(s.t, d.ts[7]);
    assert_eq!(s.f_ib_b.z, d.imu[2 * 40 + 7]);
    assert_eq!(s.omega_ib_b.x, d.imu[3 * 40 + 7]);
    assert_eq!(rec.truth.as_ref().unwrap().p[7].x, d.gt[7]);
    let zv = rec.stance_labels("zv_vicon_opt").unwrap();
    assert_eq!(zv.stance, d.zv.iter().map(|&z| z == 1).collect::<Vec<_>>());
    assert_eq!(rec.stance.len(), 1);
    assert_eq!(rec.metadata_value("best_error"), Some(&[0.029][..]));
}

#[test]
fn pyshoe_corruptions() {
    let dir = tempfile::tempdir().unwrap();
    let n = 40;
    let save = |name: &str, bytes: Vec<u8>| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    // Truncated file: cut inside the last element (imu).
    let full = PyShoeData::new(n).bytes();
    let p = save("trunc.mat", full[..full.len() - 100].to_vec());
    match pyshoe::read(&p, &opts()) {
        Err(LogError::MatTruncated {
            location, element, ..
        }) => {
            assert_eq!(location.path, p);
            assert!(matches!(
                location.position,
                Position::Mat {
                    variable: None,
                    inflated: None,
                    ..
                }
            ));
            assert_eq!(element, 3, "imu is the 4th element");
        }
        other => panic!("{other:?}"),
    }
    // NaN in imu row 7, column 5 (gyro y).
    let mut d = PyShoeData::new(n);
    d.imu[4 * n + 6] = f64::NAN;
    let p = save("nan.mat", d.bytes());
    match pyshoe::read(&p, &opts()) {
        Err(LogError::NonFinite { location, field, .. }) => {
            assert_eq!(field, "imu");
            assert_eq!(
                location.position,
                Position::Element {
                    variable: "imu".into(),
                    row: 7,
                    column: 5
                }
            );
        }
        other => panic!("{other:?}"),
    }
    // Reversed time stamps at samples 12 and 13.
    let mut d = PyShoeData::new(n);
    d.ts.swap(11, 12);
    let p = save("rev.mat", d.bytes());
    match pyshoe::read(&p, &opts()) {
        Err(LogError::NonMonotonic { location, .. }) => {
            assert_eq!(
                location.position,
                Position::Element {
                    variable: "ts".into(),
                    row: 13,
                    column: 1
                }
            );
        }
        other => panic!("{other:?}"),
    }
    // Duplicate time stamp at sample 20.
    let mut d = PyShoeData::new(n);
    d.ts[19] = d.ts[18];
    let p = save("dup.mat", d.bytes());
    match pyshoe::read(&p, &opts()) {
        Err(LogError::DuplicateTimestamp { location, .. }) => assert_eq!(location.row(), Some(20)),
        other => panic!("{other:?}"),
    }
    // Distinct data at the shared time: merged when repairing, labels AND-ed.
    let rec = pyshoe::read(&p, &ReadOptions::repairing()).unwrap();
    assert_eq!(rec.imu.len(), n - 1);
    assert_eq!(rec.report.merged_duplicates[0].records, vec![19, 20]);
    assert_eq!(rec.truth.as_ref().unwrap().p.len(), n - 1);
    // Missing variable, wrong shape, bad label.
    let d = PyShoeData::new(n);
    let p = save(
        "nots.mat",
        common::write_mat(&[common::MatVar::Double {
            name: "imu",
            rows: n,
            cols: 6,
            data: &d.imu,
        }]),
    );
    assert!(matches!(pyshoe::read(&p, &opts()), Err(LogError::MissingVariable { name, .. }) if name == "ts"));
    let p = save(
        "shape.mat",
        common::write_mat(&[
            common::MatVar::Double {
                name: "imu",
                rows: n,
                cols: 6,
                data: &d.imu,
            },
            common::MatVar::Double {
                name: "ts",
                rows: 1,
                cols: n - 1,
                data: &d.ts[..n - 1],
            },
        ]),
    );
    assert!(matches!(pyshoe::read(&p, &opts()), Err(LogError::Shape { variable, .. }) if variable == "ts"));
    let mut zv = d.zv.clone();
    zv[5] = 2;
    let p = save(
        "label.mat",
        common::write_mat(&[
            common::MatVar::Double {
                name: "imu",
                rows: n,
                cols: 6,
                data: &d.imu,
            },
            common::MatVar::Double {
                name: "ts",
                rows: 1,
                cols: n,
                data: &d.ts,
            },
            common::MatVar::Int64 {
                name: "zv_shoe_opt",
                rows: 1,
                cols: n,
                data: &zv,
            },
        ]),
    );
    match pyshoe::read(&p, &opts()) {
        Err(LogError::InvalidLabel { location, .. }) => assert_eq!(location.row(), Some(6)),
        other => panic!("{other:?}"),
    }
    // Not a MAT file at all.
    let p = save("text.mat", b"time,gx\n0,1\n".to_vec());
    assert!(matches!(pyshoe::read(&p, &opts()), Err(LogError::Mat { .. })));
}

// ---------- dual-foot ----------

const DF_IMU_HEADER: &str = "time_index,acc_x,acc_y,acc_z,gyro_x,gyro_y,gyro_z,is_zero_vel";
const DF_GT_HEADER: &str = "time_index,pos_left_x,pos_left_y,pos_left_z,pos_right_x,pos_right_y,pos_right_z";

fn dualfoot_texts(n: usize) -> (String, String) {
    let mut imu = format!("{DF_IMU_HEADER}\n");
    let mut gt = format!("{DF_GT_HEADER}\n");
    for i in 0..n {
        imu += &format!(
            "{i},0.33,0.78,{},0.01,0.004,-0.003,{}\n",
            9.87 + 1e-3 * i as f64,
            u8::from(i % 7 < 4)
        );
        gt += &format!(
            "{i},{},-0.3,-0.07,{},0.02,-0.07\n",
            0.01 * i as f64,
            0.02 * i as f64
        );
    }
    (imu, gt)
}

#[test]
fn dualfoot_corruptions() {
    let dir = tempfile::tempdir().unwrap();
    let (imu, gt) = dualfoot_texts(30);
    let pi = write(dir.path(), "imu.csv", &imu);
    let pg = write(dir.path(), "gt.csv", &gt);
    let rec = dualfoot::read(&pi, Some(&pg), dualfoot::Foot::Right, &opts()).unwrap();
    assert_eq!(rec.imu.len(), 30);
    assert_eq!(rec.truth.as_ref().unwrap().p[3].x, 0.06);
    assert_eq!(rec.imu.samples()[3].t, 3.0 / 60.0);
    assert!(dualfoot::read(&pi, None, dualfoot::Foot::Left, &opts())
        .unwrap()
        .truth
        .is_none());

    let p = write(dir.path(), "trunc.csv", &(head(&imu, 30) + "29,0.33,0.7"));
    match dualfoot::read(&p, None, dualfoot::Foot::Left, &opts()) {
        Err(e @ LogError::TruncatedLastLine { .. }) => at(&e, &p, 31, None),
        other => panic!("{other:?}"),
    }
    let p = write(dir.path(), "nan.csv", &replace_field(&imu, 12, 5, "NaN"));
    match dualfoot::read(&p, None, dualfoot::Foot::Left, &opts()) {
        Err(e @ LogError::NonFinite { .. }) => at(&e, &p, 12, Some(5)),
        other => panic!("{other:?}"),
    }
    let p = write(dir.path(), "rev.csv", &swap_lines(&imu, 8, 9));
    match dualfoot::read(&p, None, dualfoot::Foot::Left, &opts()) {
        Err(e @ LogError::NonMonotonic { .. }) => at(&e, &p, 9, Some(1)),
        other => panic!("{other:?}"),
    }
    let p = write(dir.path(), "dup.csv", &replace_field(&imu, 15, 1, "12"));
    match dualfoot::read(&p, None, dualfoot::Foot::Left, &opts()) {
        Err(e @ LogError::DuplicateTimestamp { .. }) => at(&e, &p, 15, Some(1)),
        other => panic!("{other:?}"),
    }
    let p = write(dir.path(), "frac.csv", &replace_field(&imu, 5, 1, "3.5"));
    assert!(matches!(
        dualfoot::read(&p, None, dualfoot::Foot::Left, &opts()),
        Err(LogError::Parse { .. })
    ));
    let p = write(dir.path(), "label.csv", &replace_field(&imu, 6, 8, "2"));
    match dualfoot::read(&p, None, dualfoot::Foot::Left, &opts()) {
        Err(e @ LogError::InvalidLabel { .. }) => at(&e, &p, 6, Some(8)),
        other => panic!("{other:?}"),
    }
    let p = write(dir.path(), "header.csv", &imu.replacen("gyro_y", "gyro_q", 1));
    match dualfoot::read(&p, None, dualfoot::Foot::Left, &opts()) {
        Err(e @ LogError::BadHeader { .. }) => at(&e, &p, 1, Some(6)),
        other => panic!("{other:?}"),
    }
    // Truth that does not line up: a different time_index on line 10, or a short file.
    let g = write(dir.path(), "gt_shift.csv", &replace_field(&gt, 10, 1, "99"));
    match dualfoot::read(&pi, Some(&g), dualfoot::Foot::Left, &opts()) {
        Err(e @ LogError::TruthMismatch { .. }) => at(&e, &g, 10, Some(1)),
        other => panic!("{other:?}"),
    }
    let g = write(dir.path(), "gt_short.csv", &head(&gt, 20));
    assert!(matches!(
        dualfoot::read(&pi, Some(&g), dualfoot::Foot::Left, &opts()),
        Err(LogError::TruthMismatch { .. })
    ));
    let g = write(dir.path(), "gt_nan.csv", &replace_field(&gt, 4, 6, "inf"));
    match dualfoot::read_truth(&g, &opts()) {
        Err(e @ LogError::NonFinite { .. }) => at(&e, &g, 4, Some(6)),
        other => panic!("{other:?}"),
    }
}

// ---------- copies of the real files ----------

#[test]
fn corrupted_copies_of_the_real_csv_files() {
    let dir = tempfile::tempdir().unwrap();
    let load = |rel: &str| common::data_file(rel).map(|p| std::fs::read_to_string(p).unwrap());
    if let Some(text) = load("openshoe-adis16367-820hz/OpenShoeDataSet.txt") {
        let t = head(&text, 2000);
        let p = write(
            dir.path(),
            "os_trunc.txt",
            &(head(&t, 1999) + "0.19594386,-0.42454505,9.8"),
        );
        match openshoe::read(&p, &opts()) {
            Err(e @ LogError::TruncatedLastLine { .. }) => at(&e, &p, 2000, None),
            other => panic!("{other:?}"),
        }
        let p = write(dir.path(), "os_nan.txt", &replace_field(&t, 1234, 2, "NaN"));
        match openshoe::read(&p, &opts()) {
            Err(e @ LogError::NonFinite { .. }) => at(&e, &p, 1234, Some(2)),
            other => panic!("{other:?}"),
        }
    }
    if let Some(text) = load("xio-ngimu-400hz/short_walk.csv") {
        let t = head(&text, 3000);
        let p = write(dir.path(), "x_rev.csv", &swap_lines(&t, 1500, 1501));
        match xio::read(&p, &ReadOptions::repairing()) {
            Err(e @ LogError::NonMonotonic { .. }) => at(&e, &p, 1501, Some(1)),
            other => panic!("{other:?}"),
        }
        let p = write(dir.path(), "x_nan.csv", &replace_field(&t, 777, 6, "NaN"));
        match xio::read(&p, &ReadOptions::repairing()) {
            Err(e @ LogError::NonFinite { .. }) => at(&e, &p, 777, Some(6)),
            other => panic!("{other:?}"),
        }
        let p = write(dir.path(), "x_trunc.csv", &(head(&t, 2999) + "7.5,0.1"));
        match xio::read(&p, &ReadOptions::repairing()) {
            Err(e @ LogError::TruncatedLastLine { .. }) => at(&e, &p, 3000, None),
            other => panic!("{other:?}"),
        }
    }
    if let (Some(imu), Some(gt)) = (
        load("dualfoot-mocap-60hz/imuMeasLeft.csv"),
        load("dualfoot-mocap-60hz/positionGt.csv"),
    ) {
        let pi = write(dir.path(), "df_rev.csv", &swap_lines(&head(&imu, 1000), 500, 501));
        let pg = write(dir.path(), "df_gt.csv", &head(&gt, 1000));
        match dualfoot::read(&pi, Some(&pg), dualfoot::Foot::Left, &opts()) {
            // The truth check runs first: the swapped IMU row no longer matches its truth row.
            Err(e @ LogError::TruthMismatch { .. }) => at(&e, &pg, 500, Some(1)),
            other => panic!("{other:?}"),
        }
        match dualfoot::read(&pi, None, dualfoot::Foot::Left, &opts()) {
            Err(e @ LogError::NonMonotonic { .. }) => at(&e, &pi, 501, Some(1)),
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn truncated_copy_of_a_real_mat_file() {
    let Some(src) = common::data_file("pyshoe-vicon-200hz/2017-11-22-11-48-35.mat") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(src).unwrap();
    let p = dir.path().join("half.mat");
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    match pyshoe::read(&p, &opts()) {
        Err(LogError::MatTruncated {
            location,
            needed,
            available,
            ..
        }) => {
            assert_eq!(location.path, p);
            assert!(needed > available);
        }
        other => panic!("{other:?}"),
    }
}
