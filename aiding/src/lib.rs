//! # estim-aiding
//!
//! Aiding for the foot-mounted pedestrian INS of estim (DESIGN §2.2): what tells the
//! filter that the foot is still, and — in later modules — the pseudo-measurements
//! built on that.
//!
//! - [`detector`]: zero-velocity (stance) detectors after Skog et al. 2010 — SHOE/GLRT,
//!   ARE, MV, MAG — as [`WindowStatistic`]s run by a
//!   streaming [`SlidingDetector`] (latency ⌊W/2⌋ samples),
//!   with the platform rate of a rotating IMU removed as an explicit configuration, a
//!   batch helper over an [`ImuLog`](estim_sensors::ImuLog), PyShoe-style block
//!   evaluation, and an optional, reporting [`StanceFilter`].
//! - [`zupt`]: the zero-velocity update [`Zupt`] on the 15-state INS state, plain or with
//!   the known lever arm of a rotating platform (h = v_n − Ĉ((ω̃ − b̂_g) × r_b)).
//! - [`zaru`]: the zero-angular-rate update [`Zaru`], on all three gyro axes or only on
//!   the axes perpendicular to a platform's rotation axis.
//! - [`navigator`]: the [`PedestrianNavigator`] that composes them (DESIGN §2.2): coarse
//!   alignment on a still start, SHOE stance detection with the filter delayed by the
//!   detector latency, low-cost phi-angle predict on any estim-core engine (EKF by
//!   default), gated ZUPT (lever-arm ZUPT on a platform) and optional ZARU on stance,
//!   per-sample state, σ, stance flag and update events; [`PedestrianNavigator::run_log`]
//!   for a whole [`ImuLog`](estim_sensors::ImuLog).
//! - [`settings`]: the TOML settings of a sensor (one committed file per sensor in
//!   `aiding/settings/`) mapped to the navigator's configuration, and the detector and
//!   aid registries (name → factory) through which a settings file names its detector
//!   and aids.
//!
//! Frames and units as in the rest of estim: body frame b = the IMU's sensing axes,
//! navigation frame n = local-level NED, SI units inside.

#![warn(missing_docs)]

pub mod aid;
pub mod aids;
pub mod alignment;
pub mod detector;
pub mod lift;
pub mod metrics;
pub mod navigator;
pub mod settings;
pub mod setups;
pub mod zaru;
pub mod zupt;

pub use aid::{Aid, AidInput, NavEvent};
pub use detector::{
    detect, detect_log, Decision, Detection, DetectorError, SlidingDetector, StanceFilter, WindowStatistic,
    ZeroVelocityDetector,
};
pub use navigator::{
    AlignmentConfig, AlignmentError, DefaultNavigator, Epoch, ImuInput, IncrementInput, IncrementNavigator,
    InitialUncertainty, NavigatorConfig, NavigatorError, PedestrianNavigator, RateInput, SmoothingNavigator,
    Trajectory,
};
pub use zaru::{Zaru, ZaruAllAxes, ZaruPerpendicular};
pub use zupt::{StanceUpdateError, Zupt, DEFAULT_ZUPT_SIGMA};
