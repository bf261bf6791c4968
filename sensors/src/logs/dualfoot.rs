//! Dual-foot CSV (`Azurehappen/Constrained-ZUPT-FGO`, 60 Hz) with its separate
//! motion-capture truth file holding both feet.
//!
//! IMU file (`imuMeasLeft.csv`, `imuMeasRight.csv`), header required verbatim:
//! ```text
//! time_index,acc_x,acc_y,acc_z,gyro_x,gyro_y,gyro_z,is_zero_vel
//! ```
//! `time_index` counts samples at [`RATE_HZ`] = 60 Hz (no absolute time; t =
//! time_index / 60 s), acc in m/s², gyro in rad/s, `is_zero_vel` the authors' 0/1
//! detector output (noisy, many short toggles — loaded as [`StanceLabels`] named
//! `is_zero_vel`, not as a reference). z points up (f ≈ (0.33, 0.78, 9.87) m/s² at rest:
//! [`AxisConvention::ZUp`]).
//!
//! Truth file (`positionGt.csv`), header required verbatim:
//! ```text
//! time_index,pos_left_x,pos_left_y,pos_left_z,pos_right_x,pos_right_y,pos_right_z
//! ```
//! metres, one row per IMU sample with the same `time_index`. [`read`] attaches the
//! chosen foot's truth to the recording (row for row, checked); [`read_truth`] returns
//! both feet. Positions are as stored (the dataset does not name its frame; DESIGN.md §7
//! notes they line up with a z-down navigation frame's x, y by a rotation).
//!
//! A non-integer or decreasing `time_index`, a repeated one (unless repaired), or a
//! truth row whose `time_index` differs from the IMU row's is an error naming the line.
//!
//! Source: ../shared/data/dualfoot-mocap-60hz/SOURCE.md.

use std::path::Path;

use csv::StringRecord;
use nalgebra::Vector3;

use crate::imu::{AxisConvention, TimeSource};

use super::error::{Location, LogError};
use super::timeline::Row;
use super::{
    build_log, check_timeline, flag_column, force_first_samples, position_truth, text, vec3, LoadReport,
    PositionTruth, ReadOptions, Recording, StanceLabels,
};

/// The dataset's sample rate \[Hz\] (IMU yaml `update_rate: 60.0`).
pub const RATE_HZ: f64 = 60.0;

const IMU_HEADER: [&str; 8] = [
    "time_index",
    "acc_x",
    "acc_y",
    "acc_z",
    "gyro_x",
    "gyro_y",
    "gyro_z",
    "is_zero_vel",
];
const GT_HEADER: [&str; 7] = [
    "time_index",
    "pos_left_x",
    "pos_left_y",
    "pos_left_z",
    "pos_right_x",
    "pos_right_y",
    "pos_right_z",
];

/// Which foot's truth to attach.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Foot {
    /// Left foot (`pos_left_*`), for `imuMeasLeft.csv`.
    Left,
    /// Right foot (`pos_right_*`), for `imuMeasRight.csv`.
    Right,
}

/// Both feet's truth from `positionGt.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct DualFootTruth {
    /// Sample counter, one per row.
    pub time_index: Vec<u64>,
    /// t = time_index / 60 \[s\].
    pub t: Vec<f64>,
    /// Left-foot position \[m\].
    pub left: Vec<Vector3<f64>>,
    /// Right-foot position \[m\].
    pub right: Vec<Vector3<f64>>,
    /// What was read and repaired.
    pub report: LoadReport,
}

impl DualFootTruth {
    /// One foot's truth as a [`PositionTruth`].
    pub fn foot(&self, foot: Foot) -> PositionTruth {
        let p = match foot {
            Foot::Left => self.left.clone(),
            Foot::Right => self.right.clone(),
        };
        PositionTruth {
            t: self.t.clone(),
            p,
            frame: frame_note(foot),
        }
    }
}

fn frame_note(foot: Foot) -> String {
    format!("motion-capture position of the {foot:?} foot, frame as stored in positionGt.csv")
}

fn time_index(record: &StringRecord, path: &Path, line: u64) -> Result<u64, LogError> {
    let x = text::number(record, 0, "time_index", path, line)?;
    if x >= 0.0 && x.fract() == 0.0 && x < 9.0e15 {
        Ok(x as u64)
    } else {
        Err(LogError::Parse {
            location: Location::line(path, line, Some(1)),
            field: "time_index".into(),
            text: text::field(record, 0).to_string(),
        })
    }
}

struct GtRow {
    line: u64,
    index: u64,
    left: Vector3<f64>,
    right: Vector3<f64>,
}

fn read_gt_rows(path: &Path) -> Result<Vec<GtRow>, LogError> {
    let (mut reader, mut record, header_line) = text::open_with_header(path, false)?;
    text::check_header(&record, &GT_HEADER, path, header_line)?;
    let mut rows = Vec::new();
    while let Some(line) = text::next_record(&mut reader, &mut record, path)? {
        let (index, v) = text::parse_line(&mut reader, &record, |record| {
            text::check_count(record, GT_HEADER.len(), path, line)?;
            let index = time_index(record, path, line)?;
            let mut v = [0.0; 6];
            for (k, slot) in v.iter_mut().enumerate() {
                let name = GT_HEADER.get(k + 1).copied().unwrap_or("");
                *slot = text::number(record, k + 1, name, path, line)?;
            }
            Ok((index, v))
        })?;
        rows.push(GtRow {
            line,
            index,
            left: vec3(&v, 0),
            right: vec3(&v, 3),
        });
    }
    if rows.is_empty() {
        return Err(LogError::Empty {
            location: Location::file(path),
        });
    }
    Ok(rows)
}

/// Reads `positionGt.csv`: both feet, time stamps checked (and repaired per `opts`).
pub fn read_truth(path: impl AsRef<Path>, opts: &ReadOptions) -> Result<DualFootTruth, LogError> {
    let path = path.as_ref();
    let gt = read_gt_rows(path)?;
    let rows: Vec<Row> = gt
        .iter()
        .map(|g| Row {
            record: g.line,
            t: g.index as f64 / RATE_HZ,
            values: vec![
                g.index as f64,
                g.left.x,
                g.left.y,
                g.left.z,
                g.right.x,
                g.right.y,
                g.right.z,
            ],
            flags: Vec::new(),
        })
        .collect();
    let mut report = LoadReport::new(
        "dual-foot truth CSV",
        vec![path.to_path_buf()],
        rows.len(),
        opts.repair,
    );
    let locate = |r: u64| Location::line(path, r, Some(1));
    let rows = check_timeline(rows, opts, &locate, path, &mut report)?;
    Ok(DualFootTruth {
        time_index: rows
            .iter()
            .map(|r| r.values.first().copied().unwrap_or(0.0) as u64)
            .collect(),
        t: rows.iter().map(|r| r.t).collect(),
        left: rows.iter().map(|r| vec3(&r.values, 1)).collect(),
        right: rows.iter().map(|r| vec3(&r.values, 4)).collect(),
        report,
    })
}

/// Reads a dual-foot IMU CSV and, if `truth_path` is given, attaches `foot`'s truth from
/// the ground-truth file (checked row for row against the IMU file's `time_index`).
pub fn read(
    imu_path: impl AsRef<Path>,
    truth_path: Option<&Path>,
    foot: Foot,
    opts: &ReadOptions,
) -> Result<Recording, LogError> {
    let path = imu_path.as_ref();
    let (mut reader, mut record, header_line) = text::open_with_header(path, false)?;
    text::check_header(&record, &IMU_HEADER, path, header_line)?;
    let mut rows = Vec::new();
    let mut indices = Vec::new();
    while let Some(line) = text::next_record(&mut reader, &mut record, path)? {
        let (index, v, zv) = text::parse_line(&mut reader, &record, |record| {
            text::check_count(record, IMU_HEADER.len(), path, line)?;
            let index = time_index(record, path, line)?;
            let mut v = vec![0.0; 6];
            for (k, slot) in v.iter_mut().enumerate() {
                let name = IMU_HEADER.get(k + 1).copied().unwrap_or("");
                *slot = text::number(record, k + 1, name, path, line)?;
            }
            let zv = text::label(record, 7, "is_zero_vel", path, line)?;
            Ok((index, v, zv))
        })?;
        rows.push(Row {
            record: line,
            t: index as f64 / RATE_HZ,
            values: v,
            flags: vec![zv],
        });
        indices.push(index);
    }
    if rows.is_empty() {
        return Err(LogError::Empty {
            location: Location::file(path),
        });
    }
    let mut paths = vec![path.to_path_buf()];
    if let Some(gt_path) = truth_path {
        let gt = read_gt_rows(gt_path)?;
        if gt.len() != rows.len() {
            let line = gt.get(rows.len()).or(gt.last()).map_or(1, |g| g.line);
            return Err(LogError::TruthMismatch {
                location: Location::line(gt_path, line, None),
                message: format!(
                    "{} truth rows for {} IMU rows in {}",
                    gt.len(),
                    rows.len(),
                    path.display()
                ),
            });
        }
        for ((row, g), &imu_index) in rows.iter_mut().zip(&gt).zip(&indices) {
            if g.index != imu_index {
                return Err(LogError::TruthMismatch {
                    location: Location::line(gt_path, g.line, Some(1)),
                    message: format!(
                        "time_index {} but line {} of {} has {imu_index}",
                        g.index,
                        row.record,
                        path.display()
                    ),
                });
            }
            let p = match foot {
                Foot::Left => g.left,
                Foot::Right => g.right,
            };
            row.values.extend_from_slice(p.as_slice());
        }
        paths.push(gt_path.to_path_buf());
    }
    let mut report = LoadReport::new("dual-foot IMU CSV", paths, rows.len(), opts.repair);
    let locate = |r: u64| Location::line(path, r, Some(1));
    let rows = check_timeline(rows, opts, &locate, path, &mut report)?;
    // Columns: acc (f) first, then gyro (ω).
    let samples = force_first_samples(&rows);
    let truth = truth_path.map(|_| position_truth(&rows, frame_note(foot)));
    let stance = vec![StanceLabels {
        name: "is_zero_vel".to_string(),
        description: "the dataset authors' zero-velocity detector output (noisy; not a reference)"
            .to_string(),
        stance: flag_column(&rows, 0),
    }];
    let imu = build_log(
        samples,
        path,
        format!("dual-foot IMU CSV ({foot:?} foot), {}", path.display()),
        Some(RATE_HZ),
        AxisConvention::ZUp,
        TimeSource::Synthesised,
    )?;
    Ok(Recording {
        imu,
        truth,
        stance,
        metadata: Vec::new(),
        report,
    })
}
