//! PyShoe VICON trials: MATLAB v5 `.mat` files (MicroStrain IMU, 200 Hz) with VICON
//! position truth and stance labels.
//!
//! Variables (MATLAB column-major; N samples):
//! - `imu`: N × 6 double, acc x, y, z [m/s²] then gyro x, y, z [rad/s] — required.
//! - `ts`: 1 × N (or N × 1) time stamps \[s\], ≈ 200 Hz — required.
//! - `gt`: N × 3 VICON foot position \[m\], one per sample — optional; attached as
//!   [`PositionTruth`](super::PositionTruth). In the shared files z is up (heights 0.05–0.65 m).
//! - `zv_shoe_opt`, `zv_ared_opt`, `zv_amvd_opt`, `zv_mbgtd_opt`, `zv_vicon_opt`: 1 × N
//!   0/1 labels (int64 or double) — each optional; attached as [`StanceLabels`]. The
//!   `zv_vicon_opt` labels come from the VICON truth; the others are each detector's
//!   output at its grid-searched optimal threshold.
//! - Any other small numeric variable (`G_*_opt`, `trial_error`, `best_error`) is kept in
//!   [`Recording::metadata`].
//!
//! Axes: z points down (acc_z ≈ −9.4…−9.5 m/s² at rest: [`AxisConvention::ZDown`]).
//!
//! The MAT file is read by this crate's own level-5 reader (`mat5`), which checks
//! every size against the file before it reads or allocates, inflates a compressed
//! variable no further than its declared dimensions allow, and reads only the variables
//! used here (plus small metadata): a damaged or hostile file is a typed error naming
//! the byte offset and, once known, the variable — a truncated file is
//! [`LogError::MatTruncated`], a decompression bomb [`LogError::MatInflation`]. A NaN or
//! ±∞ is a [`LogError::NonFinite`] naming variable, row and column; a time stamp that
//! goes back or repeats is an error naming its `ts` element.
//!
//! Source: `mtahakoroglu/gait-driven-inertial-navigation-dataset`, re-hosting the
//! PyShoe data (Wagstaff, Peretroukhin & Kelly, IEEE Sensors J. 2020);
//! ../shared/data/pyshoe-vicon-200hz/SOURCE.md.

use std::path::Path;

use crate::imu::{AxisConvention, TimeSource};

use super::error::{Location, LogError};
use super::mat5::{self, Class, Header, Variable};
use super::timeline::Row;
use super::{
    build_log, check_timeline, flag_column, force_first_samples, position_truth, LoadReport, ReadOptions,
    Recording, StanceLabels,
};

/// PyShoe's nominal rate \[Hz\].
pub const NOMINAL_RATE_HZ: f64 = 200.0;

/// The stance-label variables a PyShoe trial may hold, in the order they are attached.
pub const LABEL_VARIABLES: [&str; 5] = [
    "zv_shoe_opt",
    "zv_ared_opt",
    "zv_amvd_opt",
    "zv_mbgtd_opt",
    "zv_vicon_opt",
];

/// Variables with at most this many elements that are not used otherwise are kept as
/// [`Recording::metadata`].
const METADATA_MAX_ELEMENTS: usize = 64;

/// The shape a variable must have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Shape {
    /// N × `cols`.
    Columns(usize),
    /// 1 × N or N × 1.
    Vector,
}

impl Shape {
    fn of(name: &str) -> Option<Self> {
        match name {
            "imu" => Some(Self::Columns(6)),
            "gt" => Some(Self::Columns(3)),
            "ts" => Some(Self::Vector),
            _ if LABEL_VARIABLES.contains(&name) => Some(Self::Vector),
            _ => None,
        }
    }

    /// The sample count of `dims` if it has this shape.
    fn samples(self, dims: &[usize]) -> Option<usize> {
        match (self, dims) {
            (Self::Columns(c), [r, k]) if k == &c => Some(*r),
            (Self::Vector, [1, m] | [m, 1]) => Some(*m),
            _ => None,
        }
    }

    fn describe(self, n: Option<usize>) -> String {
        let n = n.map_or_else(|| "N".to_string(), |n| n.to_string());
        match self {
            Self::Columns(c) => format!("{n} × {c}"),
            Self::Vector => format!("1 × {n} or {n} × 1"),
        }
    }
}

/// Whether to read a variable's data: the used variables when their shape is right,
/// and small others (metadata).
fn wanted(h: &Header) -> bool {
    match Shape::of(&h.name) {
        Some(shape) => shape.samples(&h.dims).is_some(),
        None => h.numel <= METADATA_MAX_ELEMENTS,
    }
}

fn mat_location(path: &Path, h: &Header) -> Location {
    Location::mat(path, Some(&h.name), h.offset, None)
}

/// A variable's data as a column-major matrix.
struct Matrix {
    name: String,
    rows: usize,
    data: Vec<f64>,
}

impl Matrix {
    fn get(&self, r: usize, c: usize) -> f64 {
        self.data.get(c * self.rows + r).copied().unwrap_or(f64::NAN)
    }

    fn check_finite(&self, path: &Path) -> Result<(), LogError> {
        match self.data.iter().position(|x| !x.is_finite()) {
            None => Ok(()),
            Some(k) => {
                let (r, c) = (k % self.rows.max(1), k / self.rows.max(1));
                Err(LogError::NonFinite {
                    location: Location::element(path, &self.name, r + 1, c + 1),
                    field: self.name.clone(),
                    text: self.data.get(k).map_or_else(String::new, |x| x.to_string()),
                })
            }
        }
    }
}

/// The variable `name` with its shape checked (and, if `n` is given, its sample count).
fn matrix(
    vars: &mut Vec<Variable>,
    name: &str,
    n: Option<usize>,
    path: &Path,
) -> Result<Option<Matrix>, LogError> {
    let Some(k) = vars.iter().position(|v| v.header.name == name) else {
        return Ok(None);
    };
    let v = vars.swap_remove(k);
    let h = &v.header;
    let shape = Shape::of(name).unwrap_or(Shape::Vector);
    let rows = shape.samples(&h.dims).filter(|m| n.is_none_or(|n| n == *m));
    let Some(rows) = rows else {
        return Err(LogError::Shape {
            location: mat_location(path, h),
            variable: name.to_string(),
            expected: shape.describe(n),
            found: h.dims.clone(),
        });
    };
    let problem = match h.class {
        Class::Other(class) => Some(format!("class {class} is not numeric")),
        Class::Numeric(_) if h.complex => Some("complex data is not supported".to_string()),
        Class::Numeric(_) => None,
    };
    if let Some(problem) = problem {
        return Err(LogError::VariableType {
            location: mat_location(path, h),
            variable: name.to_string(),
            problem,
        });
    }
    match v.data {
        Some(data) if data.len() == h.numel => Ok(Some(Matrix {
            name: name.to_string(),
            rows: if matches!(shape, Shape::Vector) {
                h.numel
            } else {
                rows
            },
            data,
        })),
        _ => Err(LogError::Mat {
            location: mat_location(path, h),
            message: "the variable's data were not read".to_string(),
        }),
    }
}

/// Reads a PyShoe VICON trial `.mat` file.
pub fn read(path: impl AsRef<Path>, opts: &ReadOptions) -> Result<Recording, LogError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        location: Location::file(path),
        source,
    })?;
    let mut vars = mat5::read_variables(&bytes, path, &wanted)?;
    drop(bytes);
    let missing = |name: &str| LogError::MissingVariable {
        location: Location::file(path),
        name: name.into(),
    };
    let imu = matrix(&mut vars, "imu", None, path)?.ok_or_else(|| missing("imu"))?;
    let n = imu.rows;
    if n == 0 {
        return Err(LogError::Empty {
            location: Location::file(path),
        });
    }
    let ts = matrix(&mut vars, "ts", Some(n), path)?.ok_or_else(|| missing("ts"))?;
    let gt = matrix(&mut vars, "gt", Some(n), path)?;
    imu.check_finite(path)?;
    ts.check_finite(path)?;
    if let Some(g) = &gt {
        g.check_finite(path)?;
    }
    let mut labels: Vec<(String, Vec<bool>)> = Vec::new();
    for name in LABEL_VARIABLES {
        let Some(v) = matrix(&mut vars, name, Some(n), path)? else {
            continue;
        };
        let mut flags = Vec::with_capacity(n);
        for (k, &x) in v.data.iter().enumerate() {
            if x != 0.0 && x != 1.0 {
                return Err(LogError::InvalidLabel {
                    location: Location::element(path, name, k + 1, 1),
                    field: name.into(),
                    text: x.to_string(),
                });
            }
            flags.push(x == 1.0);
        }
        labels.push((name.to_string(), flags));
    }
    let rows: Vec<Row> = (0..n)
        .map(|r| {
            let mut values: Vec<f64> = (0..6).map(|c| imu.get(r, c)).collect();
            if let Some(g) = &gt {
                values.extend((0..3).map(|c| g.get(r, c)));
            }
            Row {
                record: r as u64 + 1,
                t: ts.get(r, 0),
                values,
                flags: labels
                    .iter()
                    .map(|(_, f)| f.get(r).copied().unwrap_or(false))
                    .collect(),
            }
        })
        .collect();
    drop(imu);
    let mut report = LoadReport::new("PyShoe MAT v5", vec![path.to_path_buf()], n, opts.repair);
    // ts is stored 1 × N: the sample number is its column (and row for N × 1 storage);
    // the location reports it as the row, the sample number.
    let locate = |r: u64| Location::element(path, "ts", usize::try_from(r).unwrap_or(usize::MAX), 1);
    let rows = check_timeline(rows, opts, &locate, path, &mut report)?;
    let samples = force_first_samples(&rows);
    let truth = gt
        .as_ref()
        .map(|_| position_truth(&rows, "VICON room frame as stored in `gt` (z up)".to_string()));
    let stance = labels
        .iter()
        .enumerate()
        .map(|(k, (name, _))| StanceLabels {
            name: name.clone(),
            description: if name == "zv_vicon_opt" {
                "reference stance from VICON (PyShoe's optimal-threshold VICON labels)".to_string()
            } else {
                format!("PyShoe detector output `{name}` at its grid-searched optimal threshold")
            },
            stance: flag_column(&rows, k),
        })
        .collect();
    // What is left: real numeric variables small enough to have been read.
    let mut metadata: Vec<(String, Vec<f64>)> = vars
        .into_iter()
        .filter(|v| Shape::of(&v.header.name).is_none())
        .filter_map(|v| v.data.map(|d| (v.header.name, d)))
        .collect();
    metadata.sort_by(|a, b| a.0.cmp(&b.0));
    let imu_log = build_log(
        samples,
        path,
        format!("PyShoe MAT v5 (MicroStrain), {}", path.display()),
        Some(NOMINAL_RATE_HZ),
        AxisConvention::ZDown,
        TimeSource::Recorded,
    )?;
    Ok(Recording {
        imu: imu_log,
        truth,
        stance,
        metadata,
        report,
    })
}
