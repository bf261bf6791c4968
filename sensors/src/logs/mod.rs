//! Readers for recorded IMU logs, a generic CSV format (rate samples or increments), the
//! truth CSV of simulated walks, and CSV writers.
//!
//! | format | module | time | units in the file | z at rest | truth |
//! | --- | --- | --- | --- | --- | --- |
//! | OpenShoe CSV (ADIS16367, 820 Hz) | [`openshoe`] | none: t = i / 820 Hz | f m/s², ω rad/s | up | none (closed loop) |
//! | x-io NGIMU CSV (~400 Hz) | [`xio`] | `Time (s)` column | gyro °/s first, accel g | up, tilted | none (closed loops) |
//! | PyShoe MAT v5 (200 Hz) | [`pyshoe`] | `ts` | acc m/s² then gyro rad/s | down | VICON position + stance labels |
//! | dual-foot CSV (60 Hz) | [`dualfoot`] | `time_index` / 60 Hz | acc m/s² then gyro rad/s | up | mocap position, both feet |
//! | generic CSV | [`generic`] | `t[unit]` column | declared per column | as declared by the user | optional stance column |
//! | generic increment CSV | [`generic`] | `t_start[unit]`, `t_end[unit]` | declared per column | as declared by the user | optional stance column |
//!
//! The truth of a simulated walk (trajectory, attitude, stance, platform angle, IMU
//! biases) has its own CSV, written and read by [`truth`].
//!
//! Every IMU reader returns a [`Recording`]: the [`ImuLog`] in SI units (t s,
//! ω_ib^b rad/s, f_ib^b m/s²), truth where the dataset has it, and a [`LoadReport`]
//! that says what was read, repaired and noticed (the increment reader an
//! [`IncrementRecording`](generic::IncrementRecording): Δθ rad, Δv m/s per interval).
//! Axes are never flipped silently: each log records its [`AxisConvention`], and
//! [`ImuLog::z_up_to_z_down`] is the explicit mapping to the z-down body convention.
//! Truth positions are returned in the frame the dataset stores them in (DESIGN.md §7:
//! both truth sets line up with a z-down navigation frame's x, y by a rotation alone).
//!
//! ## Bad input
//! A malformed line, NaN or ±∞, a wrong column count, a time stamp that goes back, an
//! exact duplicate time stamp, an unknown unit, a missing file or variable: each is a
//! typed [`LogError`] whose [`Location`] names the file, the line (or MAT variable and
//! row, or MAT variable and byte offset) and, where it applies, the column. No row is
//! ever dropped silently. In particular:
//! - a last line that the file ends inside — no final newline, and too few fields or a
//!   field cut inside a number — is [`LogError::TruncatedLastLine`] (a complete last line
//!   without a newline is read as any other);
//! - a finite value that overflows once converted to SI units (1e308 g) is
//!   [`LogError::ConversionOverflow`], naming line and column; an interval between two
//!   time stamps that exceeds the `f64` range is an error too;
//! - a MAT file is checked size by size before anything is read or allocated, and a
//!   compressed variable is inflated no further than its declared dimensions allow
//!   ([`LogError::MatTruncated`], [`LogError::MatInflation`], [`LogError::Mat`]).
//!
//! No input makes a reader panic, in any build profile (fuzz-style property tests in
//! `tests/fuzz_readers.rs`), and readers print nothing. Memory: text files are streamed
//! record by record, and what is held is proportional to the rows kept; a MAT file is
//! held in memory whole, with the variables read from it.
//!
//! ## Duplicate time stamps and gaps
//! By default ([`Repair::Strict`]) a time stamp equal to its predecessor's is an error.
//! [`Repair::DropDuplicateTimestamps`] is the documented opt-in repair: a row identical to
//! one already kept at that time (same time, same values, same labels — the x-io case) is
//! dropped; distinct rows sharing one time stamp are merged into one sample, values
//! averaged (without overflow: the mean of finite values is finite) and labels AND-ed.
//! Both are listed in the [`LoadReport`] with their line numbers. Gaps — intervals longer than [`ReadOptions::gap_factor`] × the median
//! interval — are always listed in the report; [`ReadOptions::max_gap_s`] makes a longer
//! gap an error.

// `LogError` carries the file path and the offending text so that every message names
// file, line and column; that makes it larger than clippy's default for `Result::Err`.
// Readers are I/O-bound and fail at most once per file, so the size costs nothing.
#![allow(clippy::result_large_err)]

use std::fmt;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use crate::imu::{AxisConvention, ImuLog, ImuSample, TimeSource};
use crate::units::STANDARD_GRAVITY;

pub mod dualfoot;
pub mod error;
pub mod generic;
mod mat5;
pub mod openshoe;
pub mod pyshoe;
mod text;
mod timeline;
pub mod truth;
pub mod writer;
pub mod xio;

pub use error::{Location, LogError, Position};

/// What to do with exact duplicate time stamps (dt = 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Repair {
    /// Reject them with [`LogError::DuplicateTimestamp`] (the default).
    #[default]
    Strict,
    /// Drop rows identical to one already kept at the same time; merge (average values,
    /// AND labels) distinct rows that share a time stamp. Reported in the [`LoadReport`].
    DropDuplicateTimestamps,
}

/// Options shared by the readers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReadOptions {
    /// Duplicate-time-stamp policy; default [`Repair::Strict`].
    pub repair: Repair,
    /// An interval longer than `gap_factor` × median interval is reported as a gap;
    /// default 2.0, must be ≥ 1.
    pub gap_factor: f64,
    /// If set, an interval longer than this \[s\] is an error ([`LogError::Gap`]).
    pub max_gap_s: Option<f64>,
    /// The value of g [m/s²] used to convert specific force given in g; default
    /// [`STANDARD_GRAVITY`] (see [`units`](crate::units) for why not 9.81).
    pub g_m_s2: f64,
}

impl Default for ReadOptions {
    fn default() -> Self {
        Self {
            repair: Repair::Strict,
            gap_factor: 2.0,
            max_gap_s: None,
            g_m_s2: STANDARD_GRAVITY,
        }
    }
}

impl ReadOptions {
    /// The defaults with [`Repair::DropDuplicateTimestamps`].
    pub fn repairing() -> Self {
        Self {
            repair: Repair::DropDuplicateTimestamps,
            ..Self::default()
        }
    }
}

/// An interval longer than the gap threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gap {
    /// Line (text) or 1-based row (MAT) of the sample after the gap.
    pub record: u64,
    /// Index of the sample after the gap in the returned [`ImuLog`].
    pub index: usize,
    /// Time of the sample before the gap \[s\].
    pub t_before: f64,
    /// Time of the sample after the gap \[s\].
    pub t_after: f64,
    /// The interval \[s\].
    pub dt: f64,
}

/// Distinct rows that shared one time stamp and were merged into one sample.
#[derive(Debug, Clone, PartialEq)]
pub struct MergedRun {
    /// The shared time \[s\].
    pub t: f64,
    /// Lines (text) or 1-based rows (MAT) of the merged rows.
    pub records: Vec<u64>,
}

/// What a reader did: counts, repairs with their line numbers, gaps, ignored columns.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadReport {
    /// Format name.
    pub format: &'static str,
    /// Files read.
    pub paths: Vec<PathBuf>,
    /// Data rows read (before any repair).
    pub rows_read: usize,
    /// Samples in the returned log.
    pub samples: usize,
    /// The duplicate policy in force.
    pub repair: Repair,
    /// Lines (text) or 1-based rows (MAT) of rows dropped as exact duplicates.
    pub dropped_duplicates: Vec<u64>,
    /// Distinct rows with a shared time stamp that were merged.
    pub merged_duplicates: Vec<MergedRun>,
    /// Intervals longer than the gap threshold.
    pub gaps: Vec<Gap>,
    /// The gap threshold used \[s\] (`None` without time stamps or with < 2 samples).
    pub gap_threshold_s: Option<f64>,
    /// Header columns present but not used (e.g. an NGIMU magnetometer).
    pub ignored_columns: Vec<String>,
}

impl LoadReport {
    fn new(format: &'static str, paths: Vec<PathBuf>, rows_read: usize, repair: Repair) -> Self {
        Self {
            format,
            paths,
            rows_read,
            samples: 0,
            repair,
            dropped_duplicates: Vec::new(),
            merged_duplicates: Vec::new(),
            gaps: Vec::new(),
            gap_threshold_s: None,
            ignored_columns: Vec::new(),
        }
    }

    /// The largest gap, if any was found.
    pub fn largest_gap(&self) -> Option<&Gap> {
        self.gaps
            .iter()
            .max_by(|a, b| a.dt.partial_cmp(&b.dt).unwrap_or(core::cmp::Ordering::Equal))
    }
}

fn list(records: &[u64]) -> String {
    const SHOWN: usize = 10;
    let mut s: Vec<String> = records.iter().take(SHOWN).map(|r| r.to_string()).collect();
    if records.len() > SHOWN {
        s.push(format!("… ({} more)", records.len() - SHOWN));
    }
    s.join(", ")
}

impl fmt::Display for LoadReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let paths: Vec<String> = self.paths.iter().map(|p| p.display().to_string()).collect();
        writeln!(
            f,
            "{} [{}]: {} rows read, {} samples",
            self.format,
            paths.join(", "),
            self.rows_read,
            self.samples
        )?;
        if !self.dropped_duplicates.is_empty() {
            writeln!(
                f,
                "  dropped {} exact duplicate rows (dt = 0) at records {}",
                self.dropped_duplicates.len(),
                list(&self.dropped_duplicates)
            )?;
        }
        if !self.merged_duplicates.is_empty() {
            let firsts: Vec<u64> = self
                .merged_duplicates
                .iter()
                .filter_map(|m| m.records.first().copied())
                .collect();
            writeln!(
                f,
                "  merged {} runs of distinct rows sharing a time stamp (averaged) at records {}",
                self.merged_duplicates.len(),
                list(&firsts)
            )?;
        }
        if let Some(th) = self.gap_threshold_s {
            match self.largest_gap() {
                Some(g) => writeln!(
                    f,
                    "  {} gaps longer than {:.3} ms; largest {:.3} ms before record {}",
                    self.gaps.len(),
                    th * 1e3,
                    g.dt * 1e3,
                    g.record
                )?,
                None => writeln!(f, "  no gaps longer than {:.3} ms", th * 1e3)?,
            }
        }
        if !self.ignored_columns.is_empty() {
            writeln!(f, "  ignored columns: {}", self.ignored_columns.join(", "))?;
        }
        Ok(())
    }
}

/// Position truth: one position per time stamp, in the dataset's own frame and origin.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionTruth {
    /// Times \[s\], the IMU sample times.
    pub t: Vec<f64>,
    /// Positions \[m\].
    pub p: Vec<Vector3<f64>>,
    /// Which frame the positions are in, as far as the dataset says.
    pub frame: String,
}

/// A 0/1 stance (zero-velocity) label per IMU sample.
#[derive(Debug, Clone, PartialEq)]
pub struct StanceLabels {
    /// Name in the file (e.g. `zv_vicon_opt`, `is_zero_vel`).
    pub name: String,
    /// Where the labels come from (reference vs. a detector's output).
    pub description: String,
    /// One label per IMU sample: true = stance (foot still).
    pub stance: Vec<bool>,
}

/// A loaded recording: IMU log, truth where the dataset has it, and the load report.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The IMU samples, SI units, strictly increasing time.
    pub imu: ImuLog,
    /// Position truth, aligned sample for sample with `imu`.
    pub truth: Option<PositionTruth>,
    /// Stance labels, each aligned sample for sample with `imu`.
    pub stance: Vec<StanceLabels>,
    /// Other named numbers the file holds (e.g. PyShoe's `G_shoe_opt`, `best_error`), as
    /// stored (not checked: they may hold NaN).
    pub metadata: Vec<(String, Vec<f64>)>,
    /// What was read, repaired and noticed.
    pub report: LoadReport,
}

impl Recording {
    /// The stance labels of that name.
    pub fn stance_labels(&self, name: &str) -> Option<&StanceLabels> {
        self.stance.iter().find(|s| s.name == name)
    }

    /// The metadata entry of that name.
    pub fn metadata_value(&self, name: &str) -> Option<&[f64]> {
        self.metadata
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }
}

/// Builds an [`ImuLog`] from (t, ω, f) triples, mapping a validation failure (which the
/// readers' own checks make unreachable) to a typed error rather than a panic.
pub(crate) fn build_log(
    samples: Vec<ImuSample>,
    path: &Path,
    source: String,
    rate_hz: Option<f64>,
    z_axis: AxisConvention,
    time_source: TimeSource,
) -> Result<ImuLog, LogError> {
    let invalid = |source| LogError::InvalidLog {
        location: Location::file(path),
        source,
    };
    let mut log = ImuLog::new(samples, source).map_err(invalid)?;
    if let Some(r) = rate_hz {
        log = log.with_nominal_rate_hz(r).map_err(invalid)?;
    }
    Ok(log.with_z_axis(z_axis).with_time_source(time_source))
}

/// Checks the options that readers use outside the time-line check.
pub(crate) fn check_options(opts: &ReadOptions, path: &Path) -> Result<(), LogError> {
    if opts.g_m_s2.is_finite() && opts.g_m_s2 > 0.0 {
        Ok(())
    } else {
        Err(LogError::InvalidArgument {
            location: Location::file(path),
            message: format!("g_m_s2 must be finite and > 0, got {}", opts.g_m_s2),
        })
    }
}

/// Checks (and repairs, per `opts`) the time line of `rows` read from `path`
/// ([`timeline::check`]; `locate` places a record's time field) and fills `report`'s
/// repair and gap fields and its sample count from the result.
pub(crate) fn check_timeline(
    rows: Vec<timeline::Row>,
    opts: &ReadOptions,
    locate: &dyn Fn(u64) -> Location,
    path: &Path,
    report: &mut LoadReport,
) -> Result<Vec<timeline::Row>, LogError> {
    let (rows, summary) = timeline::check(rows, opts, locate, &Location::file(path))?;
    report.dropped_duplicates = summary.dropped;
    report.merged_duplicates = summary.merged;
    report.gaps = summary.gaps;
    report.gap_threshold_s = summary.gap_threshold_s;
    report.samples = rows.len();
    Ok(rows)
}

/// Label `k` of every row (false where a row has none).
pub(crate) fn flag_column(rows: &[timeline::Row], k: usize) -> Vec<bool> {
    rows.iter()
        .map(|r| r.flags.get(k).copied().unwrap_or(false))
        .collect()
}

/// The IMU samples of rows whose values start `f_ib_b` (3), `ω_ib_b` (3), SI units.
pub(crate) fn force_first_samples(rows: &[timeline::Row]) -> Vec<ImuSample> {
    rows.iter()
        .map(|r| ImuSample::new(r.t, vec3(&r.values, 3), vec3(&r.values, 0)))
        .collect()
}

/// The position truth held in `values[6..9]` of every row, in `frame`.
pub(crate) fn position_truth(rows: &[timeline::Row], frame: String) -> PositionTruth {
    PositionTruth {
        t: rows.iter().map(|r| r.t).collect(),
        p: rows.iter().map(|r| vec3(&r.values, 6)).collect(),
        frame,
    }
}

/// The vector made of `values[k..k + 3]` (zeros where absent — callers size rows so that
/// it never is).
pub(crate) fn vec3(values: &[f64], k: usize) -> Vector3<f64> {
    let g = |i: usize| values.get(k + i).copied().unwrap_or(0.0);
    Vector3::new(g(0), g(1), g(2))
}
