//! OpenShoe CSV: the sample walk shipped with OpenShoe (ADIS16367, 820 Hz).
//!
//! Plain text, no header, no time column, one sample per line, six fields:
//! `f_x, f_y, f_z` specific force [m/s²] then `w_x, w_y, w_z` angular rate [rad/s], IMU
//! body frame. Sampling is uniform at [`RATE_HZ`] = 820 Hz (OpenShoe's `settings.m`
//! `Ts = 1/820`), so t = i / 820 s is synthesised ([`TimeSource::Synthesised`]).
//!
//! Axes: z points up out of the sole, f_z ≈ +9.77 m/s² at rest
//! ([`AxisConvention::ZUp`]); OpenShoe's own initialisation `roll = atan2(−f_y, −f_z)`
//! therefore starts at roll ≈ 180° in its NED frame. The reader keeps the sensor axes;
//! see [`ImuLog::z_up_to_z_down`](crate::imu::ImuLog::z_up_to_z_down).
//!
//! Source: `vdouet/OpenShoe_C`, `OpenShoeDataSet.txt` (../shared/data/openshoe-adis16367-820hz/SOURCE.md).

use std::path::Path;

use crate::imu::{AxisConvention, ImuSample, TimeSource};

use super::error::{Location, LogError};
use super::{build_log, text, LoadReport, ReadOptions, Recording};

/// OpenShoe's sample rate for this file \[Hz\].
pub const RATE_HZ: f64 = 820.0;

const FIELDS: [&str; 6] = ["f_x", "f_y", "f_z", "w_x", "w_y", "w_z"];

/// Reads an OpenShoe CSV at [`RATE_HZ`].
pub fn read(path: impl AsRef<Path>, opts: &ReadOptions) -> Result<Recording, LogError> {
    read_with_rate(path, RATE_HZ, opts)
}

/// Reads an OpenShoe-layout CSV sampled at `rate_hz` (t = i / rate_hz).
///
/// `opts` matters little here: without time stamps there are no duplicates or gaps to
/// find; it is taken for a uniform reader signature.
pub fn read_with_rate(
    path: impl AsRef<Path>,
    rate_hz: f64,
    opts: &ReadOptions,
) -> Result<Recording, LogError> {
    let path = path.as_ref();
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(LogError::InvalidArgument {
            location: Location::file(path),
            message: format!("rate must be finite and > 0 Hz, got {rate_hz}"),
        });
    }
    let mut reader = text::open(path, false)?;
    let mut record = csv::StringRecord::new();
    let mut samples = Vec::new();
    let mut t_prev: Option<f64> = None;
    while let Some(line) = text::next_record(&mut reader, &mut record, path)? {
        let v = text::parse_line(&mut reader, &record, |record| {
            text::check_count(record, FIELDS.len(), path, line)?;
            let mut v = [0.0; 6];
            for (k, (slot, name)) in v.iter_mut().zip(FIELDS).enumerate() {
                *slot = text::number(record, k, name, path, line)?;
            }
            Ok(v)
        })?;
        let [fx, fy, fz, wx, wy, wz] = v;
        let t = samples.len() as f64 / rate_hz;
        // Only an extreme rate makes the synthesised time overflow or stand still.
        if !t.is_finite() || t_prev.is_some_and(|p| t <= p) {
            return Err(LogError::InvalidArgument {
                location: Location::line(path, line, None),
                message: format!(
                    "sample {} at {rate_hz} Hz has time {t} s, not finite and after the previous sample",
                    samples.len()
                ),
            });
        }
        t_prev = Some(t);
        samples.push(ImuSample::new(t, [wx, wy, wz].into(), [fx, fy, fz].into()));
    }
    if samples.is_empty() {
        return Err(LogError::Empty {
            location: Location::file(path),
        });
    }
    let mut report = LoadReport::new(
        "OpenShoe CSV",
        vec![path.to_path_buf()],
        samples.len(),
        opts.repair,
    );
    report.samples = samples.len();
    let imu = build_log(
        samples,
        path,
        format!("OpenShoe CSV (ADIS16367), {}", path.display()),
        Some(rate_hz),
        AxisConvention::ZUp,
        TimeSource::Synthesised,
    )?;
    Ok(Recording {
        imu,
        truth: None,
        stance: Vec::new(),
        metadata: Vec::new(),
        report,
    })
}
