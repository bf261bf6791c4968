//! The generic IMU CSV: the header declares every column's quantity and unit. Two forms
//! share the syntax: **rate samples** (ω, f at time stamps; [`read`]) and
//! **increments** of an integrating IMU (Δθ, Δv over intervals; [`read_increments`]).
//!
//! ## Rate form
//! ```text
//! # estim generic IMU CSV — lines starting with '#' are comments, anywhere in the file
//! t[s],omega_x[rad/s],omega_y[rad/s],omega_z[rad/s],f_x[m/s^2],f_y[m/s^2],f_z[m/s^2],stance[bool]
//! 0,0.0012,-0.0005,0.0003,0.02,-0.01,-9.81,1
//! 0.01,0.0011,-0.0004,0.0002,0.03,-0.02,-9.80,1
//! ```
//! - The first non-comment line is the header: comma-separated `name[unit]` fields, in
//!   any order. Whitespace around fields is ignored.
//! - Required: one time column and the three axes of angular rate and of specific
//!   force. Optional: one stance column (0/1 labels, also `true` / `false`).
//!
//! | quantity | names (aliases) | units |
//! | --- | --- | --- |
//! | time | `t`, `time` | `s`, `ms`, `us` (`µs`) |
//! | angular rate ω_ib^b | `omega_x`, `gyro_x`, `gx` (and `_y`, `_z` / `gy`, `gz`) | `rad/s`, `deg/s` (`dps`, `°/s`) |
//! | specific force f_ib^b | `f_x`, `acc_x`, `ax` (and `_y`, `_z` / `ay`, `az`) | `m/s^2` (`m/s2`, `m/s²`), `g`, `mg` |
//! | stance label | `stance`, `zv` | `bool` |
//!
//! ## Increment form
//! ```text
//! t_start[s],t_end[s],dtheta_x[rad],dtheta_y[rad],dtheta_z[rad],dv_x[m/s],dv_y[m/s],dv_z[m/s],stance[bool]
//! 0,0.01,0,0,0,0,0,-0.0980665,1
//! 0.01,0.02,1.2e-5,-3e-6,0,0.0004,-0.0001,-0.0980412,1
//! ```
//! One row per interval [t_start, t_end]: the attitude increment Δθ (the rotation
//! vector of the body's attitude change relative to inertial space) and the velocity
//! increment Δv (specific force integrated in the start-of-interval body frame) of
//! [`ImuIncrementSample`], body axes. Required: both interval ends and the three axes
//! of Δθ and of Δv; optional: a stance column (the caller's meaning; `estim simulate`
//! writes 1 when the foot is still at both ends of the interval).
//!
//! | quantity | names (aliases) | units |
//! | --- | --- | --- |
//! | interval start | `t_start` | `s`, `ms`, `us` (`µs`) |
//! | interval end | `t_end` | `s`, `ms`, `us` (`µs`) |
//! | attitude increment Δθ | `dtheta_x`, `delta_theta_x` (and `_y`, `_z`) | `rad`, `deg` (`°`) |
//! | velocity increment Δv | `dv_x`, `delta_v_x` (and `_y`, `_z`) | `m/s`, `mm/s` |
//! | stance label | `stance`, `zv` | `bool` |
//!
//! Intervals: t_end > t_start on every row (else [`LogError::EmptyInterval`]); the
//! t_end column must increase strictly, with duplicates and gaps handled as the time
//! column of the rate form (below); an interval may not start before the previous one
//! ends ([`LogError::OverlappingIntervals`]); one that starts after it — time that no
//! increment covers — is listed in [`IncrementRecording::uncovered`]. Both
//! comparisons allow 10⁻⁶ of the previous interval's length for rounding of the time
//! stamps.
//!
//! ## Both forms
//! - Lines whose first field starts with `#` are comments, anywhere in the file.
//!   Fields are not quoted: a `"` is an ordinary character.
//! - `g` and `mg` use [`ReadOptions::g_m_s2`] (default 9.80665 m/s²).
//! - An unknown column name, a column without `[unit]`, an unknown unit, a quantity
//!   declared twice, a column of the other form ([`LogError::WrongForm`]) or a missing
//!   required column is an error naming the header line and column. Every data line
//!   must have as many fields as the header; every value must be a finite number.
//! - Time must increase strictly; exact duplicates follow [`ReadOptions::repair`]; gaps
//!   are reported (see [`logs`](crate::logs)).
//! - Axes: the format does not say which way z points; the log's convention is
//!   [`AxisConvention::Unknown`] until the caller sets it.
//!
//! [`writer::write_imu_csv`](super::writer::write_imu_csv) and
//! [`writer::write_increment_csv`](super::writer::write_increment_csv) write the two
//! forms in SI units, so a simulated walk can be read back by this module.

use std::path::Path;

use csv::StringRecord;

use crate::imu::{AxisConvention, ImuIncrementSample, ImuSample, TimeSource};
use crate::units::{AngleUnit, AngularRateUnit, SpecificForceUnit, TimeUnit, VelocityUnit};

use super::error::{Location, LogError};
use super::timeline::Row;
use super::{
    build_log, check_options, check_timeline, flag_column, text, vec3, Gap, LoadReport, ReadOptions,
    Recording, StanceLabels,
};

/// What a column holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Role {
    Time(TimeUnit),
    Gyro(usize, AngularRateUnit),
    Accel(usize, SpecificForceUnit),
    Stance,
    Ignored,
    IntervalStart(TimeUnit),
    IntervalEnd(TimeUnit),
    DeltaTheta(usize, AngleUnit),
    DeltaV(usize, VelocityUnit),
}

/// The two forms of the generic CSV.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Form {
    Rates,
    Increments,
}

impl Form {
    fn name(self) -> &'static str {
        match self {
            Self::Rates => "rate",
            Self::Increments => "increment",
        }
    }

    fn reader(self) -> &'static str {
        match self {
            Self::Rates => "generic::read",
            Self::Increments => "generic::read_increments",
        }
    }

    fn required(self) -> &'static [&'static str] {
        match self {
            Self::Rates => &[
                "time",
                "angular rate axis x",
                "angular rate axis y",
                "angular rate axis z",
                "specific force axis x",
                "specific force axis y",
                "specific force axis z",
            ],
            Self::Increments => &[
                "interval start",
                "interval end",
                "attitude increment axis x",
                "attitude increment axis y",
                "attitude increment axis z",
                "velocity increment axis x",
                "velocity increment axis y",
                "velocity increment axis z",
            ],
        }
    }
}

impl Role {
    /// The form a column belongs to (`None` for columns of both).
    fn form(&self) -> Option<Form> {
        match self {
            Role::Time(_) | Role::Gyro(..) | Role::Accel(..) => Some(Form::Rates),
            Role::IntervalStart(_) | Role::IntervalEnd(_) | Role::DeltaTheta(..) | Role::DeltaV(..) => {
                Some(Form::Increments)
            }
            Role::Stance | Role::Ignored => None,
        }
    }

    /// The quantity a column declares (`None` for ignored columns).
    fn key(&self) -> Option<String> {
        Some(match self {
            Role::Time(_) => "time".to_string(),
            Role::Gyro(a, _) => format!("angular rate axis {}", axis_name(*a)),
            Role::Accel(a, _) => format!("specific force axis {}", axis_name(*a)),
            Role::Stance => "stance".to_string(),
            Role::IntervalStart(_) => "interval start".to_string(),
            Role::IntervalEnd(_) => "interval end".to_string(),
            Role::DeltaTheta(a, _) => format!("attitude increment axis {}", axis_name(*a)),
            Role::DeltaV(a, _) => format!("velocity increment axis {}", axis_name(*a)),
            Role::Ignored => return None,
        })
    }
}

/// The meaning of each column of a header.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Layout {
    pub roles: Vec<Role>,
    pub names: Vec<String>,
    pub header_line: u64,
}

impl Layout {
    /// Checks a rate-form layout: time and all six axes present exactly once, stance at
    /// most once, no increment column.
    pub(crate) fn validate(&self, path: &Path) -> Result<(), LogError> {
        self.validate_form(path, Form::Rates)
    }

    /// Checks a layout of `form`: its required quantities present exactly once, stance
    /// at most once, no column of the other form.
    pub(crate) fn validate_form(&self, path: &Path, form: Form) -> Result<(), LogError> {
        let header = Location::line(path, self.header_line, None);
        let mut seen = Vec::new();
        for (k, role) in self.roles.iter().enumerate() {
            let location = || Location::line(path, self.header_line, Some(k + 1));
            let name = || self.names.get(k).cloned().unwrap_or_default();
            if let Some(other) = role.form().filter(|f| *f != form) {
                return Err(LogError::WrongForm {
                    location: location(),
                    column_name: name(),
                    form: other.name(),
                    reader: other.reader(),
                });
            }
            let Some(key) = role.key() else { continue };
            if seen.contains(&key) {
                return Err(LogError::DuplicateColumn {
                    location: location(),
                    name: name(),
                });
            }
            seen.push(key);
        }
        for r in form.required() {
            if !seen.iter().any(|s| s == *r) {
                return Err(LogError::MissingColumn {
                    location: header.clone(),
                    name: r.to_string(),
                });
            }
        }
        Ok(())
    }

    /// The layout of the header `record` on `line`: `column(field, location)` gives
    /// each field's role and the name it is listed under (`location` is the field's).
    pub(crate) fn from_header(
        record: &StringRecord,
        line: u64,
        path: &Path,
        mut column: impl FnMut(&str, &dyn Fn() -> Location) -> Result<(Role, String), LogError>,
    ) -> Result<Self, LogError> {
        let mut roles = Vec::new();
        let mut names = Vec::new();
        for k in 0..record.len() {
            let location = || Location::line(path, line, Some(k + 1));
            let (role, name) = column(text::field(record, k), &location)?;
            roles.push(role);
            names.push(name);
        }
        Ok(Self {
            roles,
            names,
            header_line: line,
        })
    }

    fn has_stance(&self) -> bool {
        self.roles.contains(&Role::Stance)
    }

    /// The column (0-based) holding the time line: `t` (rates) or `t_end` (increments).
    fn time_column(&self) -> usize {
        self.roles
            .iter()
            .position(|r| matches!(r, Role::Time(_) | Role::IntervalEnd(_)))
            .unwrap_or(0)
    }

    fn column_of(&self, pred: impl Fn(&Role) -> bool) -> usize {
        self.roles.iter().position(pred).unwrap_or(0)
    }
}

fn axis_name(a: usize) -> &'static str {
    match a {
        0 => "x",
        1 => "y",
        _ => "z",
    }
}

/// Reads a generic IMU CSV of the rate form (see the module documentation).
pub fn read(path: impl AsRef<Path>, opts: &ReadOptions) -> Result<Recording, LogError> {
    let path = path.as_ref();
    check_options(opts, path)?;
    let (reader, record, header_line) = text::open_with_header(path, true)?;
    let layout = parse_header(&record, header_line, path, opts)?;
    layout.validate_form(path, Form::Rates)?;
    read_rows(
        reader,
        &layout,
        path,
        opts,
        "generic IMU CSV",
        format!("generic IMU CSV, {}", path.display()),
        None,
        AxisConvention::Unknown,
    )
}

fn parse_header(
    record: &StringRecord,
    line: u64,
    path: &Path,
    opts: &ReadOptions,
) -> Result<Layout, LogError> {
    Layout::from_header(record, line, path, |raw, location| {
        parse_column(raw, location, opts)
    })
}

/// The role of a generic header field `raw` and the name it is listed under.
fn parse_column(
    raw: &str,
    location: &dyn Fn() -> Location,
    opts: &ReadOptions,
) -> Result<(Role, String), LogError> {
    let (name, unit) = match (raw.find('['), raw.ends_with(']')) {
        (Some(open), true) => (raw[..open].trim(), raw[open + 1..raw.len() - 1].trim()),
        _ => return Err(missing_unit(raw, location)),
    };
    let unknown_unit = unknown_unit(name, unit, location);
    let axis = |n: &str| -> Option<(bool, usize)> {
        let (gyro, a) = match n {
            "omega_x" | "gyro_x" | "gx" => (true, 0),
            "omega_y" | "gyro_y" | "gy" => (true, 1),
            "omega_z" | "gyro_z" | "gz" => (true, 2),
            "f_x" | "acc_x" | "ax" => (false, 0),
            "f_y" | "acc_y" | "ay" => (false, 1),
            "f_z" | "acc_z" | "az" => (false, 2),
            _ => return None,
        };
        Some((gyro, a))
    };
    let time_unit = || TimeUnit::from_symbol(unit).ok_or_else(|| unknown_unit("s, ms, us"));
    let increment_axis = |n: &str| -> Option<(bool, usize)> {
        let (angle, a) = match n {
            "dtheta_x" | "delta_theta_x" => (true, 0),
            "dtheta_y" | "delta_theta_y" => (true, 1),
            "dtheta_z" | "delta_theta_z" => (true, 2),
            "dv_x" | "delta_v_x" => (false, 0),
            "dv_y" | "delta_v_y" => (false, 1),
            "dv_z" | "delta_v_z" => (false, 2),
            _ => return None,
        };
        Some((angle, a))
    };
    let role = match name {
        "t" | "time" => Role::Time(time_unit()?),
        "t_start" => Role::IntervalStart(time_unit()?),
        "t_end" => Role::IntervalEnd(time_unit()?),
        "stance" | "zv" => {
            if unit != "bool" {
                return Err(unknown_unit("bool"));
            }
            Role::Stance
        }
        other => match axis(other) {
            None => match increment_axis(other) {
                Some((true, a)) => Role::DeltaTheta(
                    a,
                    AngleUnit::from_symbol(unit).ok_or_else(|| unknown_unit("rad, deg"))?,
                ),
                Some((false, a)) => Role::DeltaV(
                    a,
                    VelocityUnit::from_symbol(unit).ok_or_else(|| unknown_unit("m/s, mm/s"))?,
                ),
                None => {
                    return Err(LogError::UnknownColumn {
                        location: location(),
                        name: name.to_string(),
                    })
                }
            },
            Some((true, a)) => Role::Gyro(
                a,
                AngularRateUnit::from_symbol(unit).ok_or_else(|| unknown_unit("rad/s, deg/s, dps"))?,
            ),
            Some((false, a)) => Role::Accel(
                a,
                SpecificForceUnit::from_symbol(unit, opts.g_m_s2)
                    .ok_or_else(|| unknown_unit("m/s^2, m/s2, g, mg"))?,
            ),
        },
    };
    Ok((role, name.to_string()))
}

/// [`LogError::MissingUnit`] for the header field `raw` at `location`.
pub(crate) fn missing_unit(raw: &str, location: &dyn Fn() -> Location) -> LogError {
    LogError::MissingUnit {
        location: location(),
        column_name: raw.to_string(),
    }
}

/// What makes [`LogError::UnknownUnit`] for column `name` with `unit` at `location`,
/// given the units the column knows.
pub(crate) fn unknown_unit<'a>(
    name: &'a str,
    unit: &'a str,
    location: &'a dyn Fn() -> Location,
) -> impl Fn(&'static str) -> LogError + 'a {
    move |known| LogError::UnknownUnit {
        location: location(),
        column_name: name.to_string(),
        unit: unit.to_string(),
        known,
    }
}

/// Field `k` of `record` on `line`, a number in the unit `symbol`, converted to SI by
/// `to_si`; a value that overflows in the conversion is [`LogError::ConversionOverflow`].
fn converted(
    record: &StringRecord,
    k: usize,
    name: &str,
    path: &Path,
    line: u64,
    symbol: &str,
    to_si: &dyn Fn(f64) -> f64,
) -> Result<f64, LogError> {
    let x = to_si(text::number(record, k, name, path, line)?);
    if x.is_finite() {
        Ok(x)
    } else {
        Err(LogError::ConversionOverflow {
            location: Location::line(path, line, Some(k + 1)),
            field: name.to_string(),
            text: text::field(record, k).to_string(),
            unit: symbol.to_string(),
        })
    }
}

/// Reads the data lines of a file whose columns `layout` describes.
#[allow(clippy::too_many_arguments)]
pub(crate) fn read_rows(
    mut reader: text::TextReader,
    layout: &Layout,
    path: &Path,
    opts: &ReadOptions,
    format: &'static str,
    source: String,
    rate_hz: Option<f64>,
    z_axis: AxisConvention,
) -> Result<Recording, LogError> {
    let mut record = StringRecord::new();
    let mut rows = Vec::new();
    let stance = layout.has_stance();
    while let Some(line) = text::next_record(&mut reader, &mut record, path)? {
        let row = text::parse_line(&mut reader, &record, |record| {
            text::check_count(record, layout.roles.len(), path, line)?;
            let mut row = Row {
                record: line,
                t: 0.0,
                values: vec![0.0; 6],
                flags: Vec::new(),
            };
            for (k, (role, name)) in layout.roles.iter().zip(&layout.names).enumerate() {
                let si = |symbol: &str, to_si: &dyn Fn(f64) -> f64| {
                    converted(record, k, name, path, line, symbol, to_si)
                };
                match *role {
                    Role::Time(u) => row.t = si(u.symbol(), &|x| u.to_si(x))?,
                    Role::Gyro(a, u) => {
                        if let Some(v) = row.values.get_mut(a) {
                            *v = si(u.symbol(), &|x| u.to_si(x))?;
                        }
                    }
                    Role::Accel(a, u) => {
                        if let Some(v) = row.values.get_mut(3 + a) {
                            *v = si(u.symbol(), &|x| u.to_si(x))?;
                        }
                    }
                    Role::Stance => row.flags.push(text::label(record, k, name, path, line)?),
                    // Not in a validated rate layout.
                    Role::Ignored
                    | Role::IntervalStart(_)
                    | Role::IntervalEnd(_)
                    | Role::DeltaTheta(..)
                    | Role::DeltaV(..) => {}
                }
            }
            Ok(row)
        })?;
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(LogError::Empty {
            location: Location::file(path),
        });
    }
    let mut report = LoadReport::new(format, vec![path.to_path_buf()], rows.len(), opts.repair);
    report.ignored_columns = layout
        .roles
        .iter()
        .zip(&layout.names)
        .filter(|(r, _)| **r == Role::Ignored)
        .map(|(_, n)| n.clone())
        .collect();
    let time_column = layout.time_column() + 1;
    let locate = |r: u64| Location::line(path, r, Some(time_column));
    let rows = check_timeline(rows, opts, &locate, path, &mut report)?;
    let samples: Vec<ImuSample> = rows
        .iter()
        .map(|r| ImuSample::new(r.t, vec3(&r.values, 0), vec3(&r.values, 3)))
        .collect();
    let labels = if stance {
        vec![StanceLabels {
            name: "stance".to_string(),
            description: format!("stance column of {}", path.display()),
            stance: flag_column(&rows, 0),
        }]
    } else {
        Vec::new()
    };
    let imu = build_log(samples, path, source, rate_hz, z_axis, TimeSource::Recorded)?;
    Ok(Recording {
        imu,
        truth: None,
        stance: labels,
        metadata: Vec::new(),
        report,
    })
}

/// A loaded increment CSV: the increments in SI units, stance labels if the file has
/// them, time that no increment covers, and the load report.
#[derive(Debug, Clone, PartialEq)]
pub struct IncrementRecording {
    /// One increment per interval, Δθ \[rad\], Δv \[m/s\], in time order (t_end
    /// strictly increasing, no overlaps).
    pub increments: Vec<ImuIncrementSample>,
    /// Stance labels, one per increment (empty without a stance column).
    pub stance: Vec<StanceLabels>,
    /// Time no increment covers: `t_before` is the end of one interval, `t_after` the
    /// start of the next, `record` its line and `index` its position in `increments`.
    pub uncovered: Vec<Gap>,
    /// What was read, repaired and noticed (gaps of the t_end time line).
    pub report: LoadReport,
}

impl IncrementRecording {
    /// The stance labels of that name.
    pub fn stance_labels(&self, name: &str) -> Option<&StanceLabels> {
        self.stance.iter().find(|s| s.name == name)
    }
}

/// Reads a generic IMU CSV of the increment form (see the module documentation).
pub fn read_increments(path: impl AsRef<Path>, opts: &ReadOptions) -> Result<IncrementRecording, LogError> {
    let path = path.as_ref();
    check_options(opts, path)?;
    let (mut reader, mut record, header_line) = text::open_with_header(path, true)?;
    let layout = parse_header(&record, header_line, path, opts)?;
    layout.validate_form(path, Form::Increments)?;
    let end_column = layout.time_column() + 1;
    let start_column = layout.column_of(|r| matches!(r, Role::IntervalStart(_))) + 1;
    let mut rows = Vec::new();
    while let Some(line) = text::next_record(&mut reader, &mut record, path)? {
        let row = text::parse_line(&mut reader, &record, |record| {
            text::check_count(record, layout.roles.len(), path, line)?;
            // values: t_start, Δθ x y z, Δv x y z (SI); t = t_end.
            let mut row = Row {
                record: line,
                t: 0.0,
                values: vec![0.0; 7],
                flags: Vec::new(),
            };
            for (k, (role, name)) in layout.roles.iter().zip(&layout.names).enumerate() {
                let si = |symbol: &str, to_si: &dyn Fn(f64) -> f64| {
                    converted(record, k, name, path, line, symbol, to_si)
                };
                match *role {
                    Role::IntervalEnd(u) => row.t = si(u.symbol(), &|x| u.to_si(x))?,
                    Role::IntervalStart(u) => {
                        if let Some(v) = row.values.get_mut(0) {
                            *v = si(u.symbol(), &|x| u.to_si(x))?;
                        }
                    }
                    Role::DeltaTheta(a, u) => {
                        if let Some(v) = row.values.get_mut(1 + a) {
                            *v = si(u.symbol(), &|x| u.to_si(x))?;
                        }
                    }
                    Role::DeltaV(a, u) => {
                        if let Some(v) = row.values.get_mut(4 + a) {
                            *v = si(u.symbol(), &|x| u.to_si(x))?;
                        }
                    }
                    Role::Stance => row.flags.push(text::label(record, k, name, path, line)?),
                    // Not in a validated increment layout.
                    Role::Ignored | Role::Time(_) | Role::Gyro(..) | Role::Accel(..) => {}
                }
            }
            Ok(row)
        })?;
        let t_start = row.values.first().copied().unwrap_or(0.0);
        if row.t <= t_start {
            return Err(LogError::EmptyInterval {
                location: Location::line(path, line, Some(end_column)),
                t_start,
                t_end: row.t,
            });
        }
        if !(row.t - t_start).is_finite() {
            return Err(LogError::InvalidValue {
                location: Location::line(path, line, Some(end_column)),
                field: layout.names.get(end_column - 1).cloned().unwrap_or_default(),
                message: format!(
                    "the interval from {t_start} s to {} s is longer than the largest finite number",
                    row.t
                ),
            });
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(LogError::Empty {
            location: Location::file(path),
        });
    }
    let mut report = LoadReport::new(
        "generic increment CSV",
        vec![path.to_path_buf()],
        rows.len(),
        opts.repair,
    );
    let locate = |r: u64| Location::line(path, r, Some(end_column));
    let rows = check_timeline(rows, opts, &locate, path, &mut report)?;
    let increments: Vec<ImuIncrementSample> = rows
        .iter()
        .map(|r| {
            let t_start = r.values.first().copied().unwrap_or(0.0);
            ImuIncrementSample::new(t_start, r.t, vec3(&r.values, 1), vec3(&r.values, 4))
        })
        .collect();
    let mut uncovered = Vec::new();
    for (k, (w, record)) in increments
        .windows(2)
        .zip(rows.iter().skip(1).map(|r| r.record))
        .enumerate()
    {
        let [prev, next] = w else { continue };
        let tolerance = 1e-6 * prev.dt();
        if next.t_start < prev.t_end - tolerance {
            return Err(LogError::OverlappingIntervals {
                location: Location::line(path, record, Some(start_column)),
                t_start: next.t_start,
                t_end_prev: prev.t_end,
            });
        }
        if next.t_start > prev.t_end + tolerance {
            uncovered.push(Gap {
                record,
                index: k + 1,
                t_before: prev.t_end,
                t_after: next.t_start,
                dt: next.t_start - prev.t_end,
            });
        }
    }
    let stance = if layout.has_stance() {
        vec![StanceLabels {
            name: "stance".to_string(),
            description: format!("stance column of {}", path.display()),
            stance: flag_column(&rows, 0),
        }]
    } else {
        Vec::new()
    };
    Ok(IncrementRecording {
        increments,
        stance,
        uncovered,
        report,
    })
}
