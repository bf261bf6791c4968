//! The `estim` command line: argument definitions, dispatch and error reporting.
//!
//! Degrees (and millimetres for lever arms) exist only here, at the edge: every option
//! is converted to SI units and radians before it reaches the library.

mod error;
mod meta;
pub mod observability;
pub mod plot;
mod process;
mod simulate;
pub mod trial;

use clap::{Parser, Subcommand};

pub use error::CliError;
pub use process::ProcessArgs;
pub use simulate::SimulateArgs;

/// The `estim` program.
#[derive(Debug, Parser)]
#[command(
    name = "estim",
    version,
    about = "State estimation toolkit and foot-mounted pedestrian INS",
    long_about = "State estimation toolkit and foot-mounted pedestrian INS.\n\n\
        Frames: n = local-level NED (north, east, down), b = the IMU's sensing axes. \
        Files use SI units unless a column header says otherwise; options take degrees \
        where their value name says DEG.",
    propagate_version = true
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate a foot-mounted IMU walk (optionally on a rotating platform) and write the
    /// IMU CSV, the truth CSV and a metadata file.
    Simulate(SimulateArgs),
    /// Navigate a recorded walk: trajectory CSV, effective settings, plots, and the
    /// accuracy figures (human summary or one JSON object).
    Process(ProcessArgs),
    /// Simulate the rotating-IMU paper's trial and process it with four configurations
    /// and three filters, with Monte Carlo over seeds: figures, report.md, summary JSON.
    Trial(trial::TrialArgs),
    /// Observability of the ZUPT-aided 15-state error model: rank, smallest singular
    /// values and unobservable directions, stationary and walking, per platform motion.
    Observability(observability::ObservabilityArgs),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Simulate(args) => simulate::run(&args),
        Command::Process(args) => process::run(&args),
        Command::Trial(args) => trial::run(&args),
        Command::Observability(args) => observability::run(&args),
    }
}

/// An error and its chain of causes on one line, without repeating a cause that the
/// message above it already quotes.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let text = s.to_string();
        if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
        source = s.source();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn command_line_definition_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn error_chain_does_not_repeat_quoted_causes() {
        let io = std::io::Error::other("disk full");
        let e = CliError::Write {
            path: "x/imu.csv".into(),
            source: io,
        };
        let line = error_chain(&e);
        assert_eq!(line.matches("disk full").count(), 1, "{line}");
        assert!(line.contains("x/imu.csv"), "{line}");
    }
}
