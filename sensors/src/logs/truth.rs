//! The truth CSV of a simulated walk: what the IMU really did, one row per IMU sample
//! time, so that a navigation solution can be scored against it.
//!
//! ## Format
//! ```text
//! # comment lines (provenance, frames), only before the header
//! t[s],p_n[m],p_e[m],p_d[m],v_n[m/s],v_e[m/s],v_d[m/s],q_w[1],q_x[1],q_y[1],q_z[1],roll[deg],pitch[deg],yaw[deg],stance[bool],platform_angle[deg],platform_rate[deg/s],bias_gyro_x[rad/s],…,bias_accel_z[m/s^2],saturated[bool]
//! ```
//! The header is exactly [`TRUTH_HEADER`], in that order. Per row:
//! - t: time \[s\], strictly increasing;
//! - p, v: position and velocity of the IMU sensing point in the local NED frame n
//!   (north, east, down; the simulator's origin is on the floor at the route's start)
//!   \[m, m/s\];
//! - q: the attitude quaternion of C_b^n (body → nav), scalar first, of unit norm —
//!   exact, also where the Euler angles are singular (a platform turning about y
//!   passes pitch ±90°);
//! - roll, pitch, yaw: the ZYX Euler angles of C_b^n = R_z(yaw) R_y(pitch) R_x(roll)
//!   (Groves §2.2.2) in degrees, for plotting; the reader checks that they are numbers
//!   and takes the attitude from q ([`TruthRow::euler_angles`] recomputes them);
//! - stance: 1 inside a still foot-flat interval, else 0;
//! - platform angle and rate θ_p, θ̇_p of the IMU about the platform axis
//!   \[deg, deg/s\] (radians in [`TruthRow`]);
//! - bias: the additive gyro and accelerometer bias (turn-on + in-run) in the IMU
//!   output at that time \[rad/s, m/s²\]; scale factor, misalignment and g-sensitivity
//!   are not in it;
//! - saturated: 1 when any axis of the IMU output was clipped at the sensor's range.
//!
//! Numbers are written in Rust's shortest round-trip form (−0 as 0), so
//! [`read_truth_csv`] gives back t, p, v, q and the biases bit for bit and the angles
//! to within one rounding of the degree ↔ radian conversion. (A quaternion whose norm
//! is off by more than 10⁻¹⁴, but not more than 10⁻⁶, is renormalised on reading.)
//!
//! ## Bad input
//! A header that differs from [`TRUTH_HEADER`], a wrong column count, a field that is
//! not a number, NaN or ±∞, a label other than 0/1, a quaternion whose norm is not 1
//! within 10⁻⁶, or a time stamp that does not increase strictly is a typed
//! [`LogError`] naming the file, line and column.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::error_model::ImuBias;
use crate::simulator::TruthSample;

use super::error::{Location, LogError};
use super::{text, vec3};

/// The truth CSV header, in column order.
pub const TRUTH_HEADER: [&str; 24] = [
    "t[s]",
    "p_n[m]",
    "p_e[m]",
    "p_d[m]",
    "v_n[m/s]",
    "v_e[m/s]",
    "v_d[m/s]",
    "q_w[1]",
    "q_x[1]",
    "q_y[1]",
    "q_z[1]",
    "roll[deg]",
    "pitch[deg]",
    "yaw[deg]",
    "stance[bool]",
    "platform_angle[deg]",
    "platform_rate[deg/s]",
    "bias_gyro_x[rad/s]",
    "bias_gyro_y[rad/s]",
    "bias_gyro_z[rad/s]",
    "bias_accel_x[m/s^2]",
    "bias_accel_y[m/s^2]",
    "bias_accel_z[m/s^2]",
    "saturated[bool]",
];

/// Columns (0-based) that hold 0/1 labels.
const STANCE: usize = 14;
const SATURATED: usize = 23;
/// The first quaternion column (q_w).
const Q_W: usize = 7;

/// How far a quaternion's norm may be from 1 in a truth file.
const UNIT_NORM_TOLERANCE: f64 = 1e-6;

/// One truth row, SI units (angles in radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRow {
    /// Time \[s\].
    pub t: f64,
    /// Position of the sensing point in the NED frame n \[m\].
    pub p_n: Vector3<f64>,
    /// Velocity of the sensing point relative to n, resolved in n \[m/s\].
    pub v_n: Vector3<f64>,
    /// Attitude, body → nav (C_b^n).
    pub q_bn: UnitQuaternion<f64>,
    /// True inside a still foot-flat interval.
    pub stance: bool,
    /// Platform angle θ_p \[rad\].
    pub platform_angle: f64,
    /// Platform rate θ̇_p \[rad/s\].
    pub platform_rate: f64,
    /// Additive IMU biases in the output at this time (rad/s, m/s²).
    pub bias: ImuBias,
    /// True when any axis of the IMU output was clipped.
    pub saturated: bool,
}

impl TruthRow {
    /// The row of a simulator truth sample, with the additive bias of the IMU output at
    /// that time and whether it saturated.
    pub fn from_sample(s: &TruthSample, bias: &ImuBias, saturated: bool) -> Self {
        Self {
            t: s.t,
            p_n: s.p_n,
            v_n: s.v_n,
            q_bn: s.q_bn,
            stance: s.stance,
            platform_angle: s.platform_angle,
            platform_rate: s.platform_rate,
            bias: *bias,
            saturated,
        }
    }

    /// The ZYX Euler angles (roll φ, pitch θ, yaw ψ) of C_b^n \[rad\].
    pub fn euler_angles(&self) -> (f64, f64, f64) {
        self.q_bn.euler_angles()
    }

    /// The values as written, in [`TRUTH_HEADER`] order (file units: degrees, labels
    /// as 0/1).
    fn fields(&self) -> [f64; 24] {
        let (roll, pitch, yaw) = self.euler_angles();
        let q = self.q_bn.quaternion();
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        let (bg, ba) = (self.bias.gyro, self.bias.accel);
        [
            self.t,
            self.p_n.x,
            self.p_n.y,
            self.p_n.z,
            self.v_n.x,
            self.v_n.y,
            self.v_n.z,
            q.w,
            q.i,
            q.j,
            q.k,
            roll.to_degrees(),
            pitch.to_degrees(),
            yaw.to_degrees(),
            flag(self.stance),
            self.platform_angle.to_degrees(),
            self.platform_rate.to_degrees(),
            bg.x,
            bg.y,
            bg.z,
            ba.x,
            ba.y,
            ba.z,
            flag(self.saturated),
        ]
    }
}

/// Writes truth rows as they are produced (a long simulation need not hold them).
#[derive(Debug)]
pub struct TruthCsvWriter<W: Write> {
    out: W,
    location: Location,
    rows: usize,
}

impl TruthCsvWriter<BufWriter<File>> {
    /// Creates (or truncates) the file and writes the `#` comment lines (each entry may
    /// hold several lines) and the header.
    pub fn create(path: impl AsRef<Path>, comments: &[&str]) -> Result<Self, LogError> {
        let path = path.as_ref();
        let location = Location::file(path);
        let file = File::create(path).map_err(|source| LogError::Io {
            location: location.clone(),
            source,
        })?;
        Self::start(BufWriter::with_capacity(1 << 16, file), comments, location)
    }
}

impl<W: Write> TruthCsvWriter<W> {
    /// A writer into `out`; writes the `#` comment lines and the header now.
    pub fn new(out: W, comments: &[&str]) -> Result<Self, LogError> {
        Self::start(out, comments, Location::file(Path::new("<writer>")))
    }

    fn start(out: W, comments: &[&str], location: Location) -> Result<Self, LogError> {
        let mut w = Self {
            out,
            location,
            rows: 0,
        };
        let mut head = String::new();
        for c in comments {
            for line in c.lines() {
                head.push_str("# ");
                head.push_str(line);
                head.push('\n');
            }
        }
        head.push_str(&TRUTH_HEADER.join(","));
        head.push('\n');
        w.write(head.as_bytes())?;
        Ok(w)
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), LogError> {
        self.out.write_all(bytes).map_err(|source| LogError::Io {
            location: self.location.clone(),
            source,
        })
    }

    /// Appends one row. A NaN or ±∞ is refused with [`LogError::NonFiniteOutput`]
    /// (row counted from 0, field named by its header) and nothing of the row is
    /// written.
    pub fn write_row(&mut self, row: &TruthRow) -> Result<(), LogError> {
        let values = row.fields();
        if let Some(k) = values.iter().position(|x| !x.is_finite()) {
            return Err(LogError::NonFiniteOutput {
                location: self.location.clone(),
                row: self.rows,
                field: TRUTH_HEADER.get(k).copied().unwrap_or("?"),
            });
        }
        let mut line = String::with_capacity(400);
        for (k, x) in values.iter().enumerate() {
            if k > 0 {
                line.push(',');
            }
            // Shortest round-trip form (labels as 0/1); `+ 0.0` writes −0 as 0 and leaves
            // every other value unchanged.
            line.push_str(&(x + 0.0).to_string());
        }
        line.push('\n');
        self.write(line.as_bytes())?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Flushes and returns the underlying writer.
    pub fn finish(mut self) -> Result<W, LogError> {
        self.out.flush().map_err(|source| LogError::Io {
            location: self.location.clone(),
            source,
        })?;
        Ok(self.out)
    }
}

/// Reads a truth CSV (module documentation): `#` comment lines, the header
/// [`TRUTH_HEADER`], then the rows. A file with a header and no rows gives an empty
/// vector.
pub fn read_truth_csv(path: impl AsRef<Path>) -> Result<Vec<TruthRow>, LogError> {
    let path = path.as_ref();
    let (mut reader, mut record, header_line) = text::open_with_header(path, true)?;
    text::check_header(&record, &TRUTH_HEADER, path, header_line)?;
    let mut rows: Vec<TruthRow> = Vec::new();
    while let Some(line) = text::next_record(&mut reader, &mut record, path)? {
        let (v, flags) = text::parse_line(&mut reader, &record, |record| {
            text::check_count(record, TRUTH_HEADER.len(), path, line)?;
            let mut v = [0.0; 24];
            let mut flags = [false; 2];
            for (k, (slot, name)) in v.iter_mut().zip(TRUTH_HEADER).enumerate() {
                match k {
                    STANCE => flags[0] = text::label(record, k, name, path, line)?,
                    SATURATED => flags[1] = text::label(record, k, name, path, line)?,
                    _ => *slot = text::number(record, k, name, path, line)?,
                }
            }
            Ok((v, flags))
        })?;
        let [t, _, _, _, _, _, _, qw, qx, qy, qz, _roll, _pitch, _yaw, _, angle, rate, ..] = v;
        text::check_increasing(rows.last().map(|r| r.t), t, path, line)?;
        let q = Quaternion::new(qw, qx, qy, qz);
        let norm = q.norm();
        if (norm - 1.0).abs() > UNIT_NORM_TOLERANCE {
            return Err(LogError::InvalidValue {
                location: Location::line(path, line, Some(Q_W + 1)),
                field: TRUTH_HEADER[Q_W].to_string(),
                message: format!(
                    "the attitude quaternion (q_w, q_x, q_y, q_z) has norm {norm}, not 1 within {UNIT_NORM_TOLERANCE}"
                ),
            });
        }
        rows.push(TruthRow {
            t,
            p_n: vec3(&v, 1),
            v_n: vec3(&v, 4),
            // Kept as written when it is a unit quaternion to rounding (as this module
            // writes them), so such files read back bit for bit; renormalised otherwise.
            q_bn: if (norm - 1.0).abs() <= 1e-14 {
                UnitQuaternion::new_unchecked(q)
            } else {
                UnitQuaternion::new_normalize(q)
            },
            stance: flags[0],
            platform_angle: angle.to_radians(),
            platform_rate: rate.to_radians(),
            bias: ImuBias {
                gyro: vec3(&v, 17),
                accel: vec3(&v, 20),
            },
            saturated: flags[1],
        });
    }
    Ok(rows)
}
