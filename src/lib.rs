//! # estim
//!
//! State estimation with pluggable models, and the foot-mounted pedestrian inertial
//! navigation system built on it. This crate is the facade: it re-exports the workspace
//! crates under short names, and ships the `estim` command-line program.
//!
//! - [`core`] (`estim-core`): states on manifolds (⊞/⊟ with a stated perturbation side),
//!   process and measurement model traits, the error-state EKF, iterated EKF and UKF
//!   engines, χ² gating, RTS smoothing, NEES/NIS consistency checks and observability
//!   analysis. It knows nothing about navigation.
//! - [`models`] (`estim-models`): strapdown mechanization, gravity and Earth models,
//!   attitude maths and the inertial error models.
//! - [`sensors`] (`estim-sensors`): IMU samples and logs, the IMU error model and named
//!   presets, the foot-gait / rotating-platform simulator, readers for the recorded data
//!   sets, CSV writers and Allan deviation.
//! - [`aiding`] (`estim-aiding`): zero-velocity detection, ZUPT/ZARU, heading aiding and
//!   the pedestrian navigator.
//!
//! Conventions throughout: NED navigation frame n, body frame b = the IMU's sensing
//! axes, SI units inside (m, m/s, m/s², rad, rad/s, s); degrees only at the edges (the
//! command line and files that say so in their headers).
//!
//! ## Command line
//! ```text
//! estim simulate --scenario paper-trial --out DIR [--seed N] [--rate HZ] [--preset NAME]
//!                [--imu-output rates|increments] …
//! ```
//! writes a simulated walk — the IMU CSV in the generic format of
//! [`sensors::logs::generic`] (rate samples, or the Δθ/Δv increments of an integrating
//! IMU), a truth CSV ([`sensors::logs::truth`]) and a JSON metadata file that records
//! every option.
//!
//! ```text
//! estim process --format <openshoe|xio|pyshoe-mat|dualfoot|csv|csv-increments> FILE
//!               [--truth FILE] [--foot left|right] [--filter ekf|iekf|ukf] [--aid NAME…]
//!               [--smooth] [--config FILE] [--out DIR] [--json]
//! ```
//! navigates a recorded walk with the committed settings of its sensor
//! ([`aiding::settings`]) and writes the trajectory CSV, the effective settings and PNG
//! plots, with the accuracy figures of [`aiding::metrics`] on stdout (a summary, or one
//! JSON object). `estim --help`, `estim simulate --help` and `estim process --help` list
//! the options.

pub use estim_aiding as aiding;
pub use estim_core as core;
pub use estim_models as models;
pub use estim_sensors as sensors;
