//! Errors of the command line after argument parsing (clap reports usage errors).

use std::io;
use std::path::PathBuf;

use estim::aiding::metrics::MetricsError;
use estim::aiding::settings::SettingsError;
use estim::aiding::NavigatorError;
use estim::sensors::logs::LogError;
use estim::sensors::simulator::SimError;
use estim::sensors::{ErrorModelError, ImuLogError};
use thiserror::Error;

use super::plot::PlotError;
use super::trial::TrialError;

/// Why a command failed; printed as one line, then the program exits with status 1.
#[derive(Debug, Error)]
pub enum CliError {
    /// The output directory could not be created.
    #[error("cannot create the output directory {}: {source}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// The cause.
        source: io::Error,
    },
    /// An option has a value outside its domain (caught before simulating).
    #[error("invalid value for {option}: {reason}")]
    InvalidOption {
        /// The option, as typed (`--rate`).
        option: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The simulator refused the scenario.
    #[error("invalid scenario: {0}")]
    Scenario(#[from] SimError),
    /// The IMU error model refused its parameters or a sample.
    #[error("IMU error model: {0}")]
    ErrorModel(#[from] ErrorModelError),
    /// The simulated samples did not form a valid log.
    #[error("simulated IMU log: {0}")]
    ImuLog(#[from] ImuLogError),
    /// Writing the IMU CSV failed (the message names the file). Boxed: the error is
    /// large and rare.
    #[error(transparent)]
    Log(Box<LogError>),
    /// Writing a file failed.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: io::Error,
    },
    /// A file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: io::Error,
    },
    /// The settings could not be loaded or mapped (the message names file and line).
    #[error(transparent)]
    Settings(Box<SettingsError>),
    /// The navigator could not be built or run on the recording `path`.
    #[error("{}: navigator: {source}", path.display())]
    Navigator {
        /// The recording.
        path: PathBuf,
        /// The cause.
        source: NavigatorError,
    },
    /// The truth could not be paired with the trajectory.
    #[error("truth {}: {message}", path.display())]
    Truth {
        /// The truth file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The accuracy figures could not be computed.
    #[error("metrics: {0}")]
    Metrics(#[from] MetricsError),
    /// A broken invariant of the command (a bug), reported instead of a panic.
    #[error("internal error: {0}")]
    Internal(&'static str),
    /// A trial could not be set up, run or merged.
    #[error(transparent)]
    Trial(Box<TrialError>),
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(Box<PlotError>),
    /// Serialising the metadata failed.
    #[error("cannot write {}: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: serde_json::Error,
    },
}

impl From<SettingsError> for CliError {
    fn from(e: SettingsError) -> Self {
        CliError::Settings(Box::new(e))
    }
}

impl From<TrialError> for CliError {
    fn from(e: TrialError) -> Self {
        CliError::Trial(Box::new(e))
    }
}

impl From<PlotError> for CliError {
    fn from(e: PlotError) -> Self {
        CliError::Plot(Box::new(e))
    }
}

impl From<LogError> for CliError {
    fn from(e: LogError) -> Self {
        CliError::Log(Box::new(e))
    }
}
