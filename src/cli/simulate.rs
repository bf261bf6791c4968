//! `estim simulate`: a simulated foot-mounted IMU walk written to a directory.
//!
//! The scenario comes from estim-sensors' simulator (`Scenario::paper_trial_laps`,
//! `Scenario::square_walk_laps`), the error-free IMU output — rate samples, or with
//! `--imu-output increments` the exact Δθ, Δv of an integrating IMU
//! (`Scenario::imu_increments`) — is corrupted by a preset's `ImuErrorSimulator`
//! (`apply` / `apply_increment`, unless `--no-errors`), and three files are written:
//! `imu.csv` (the generic IMU CSV in its rate or increment form, SI units, with truth
//! stance labels), `truth.csv` (estim-sensors' `logs::truth` format) and `meta.json`
//! (see [`super::meta`]).
//!
//! Seeds: `--seed` seeds both the IMU error model and the platform jitter; they draw
//! from separate ChaCha streams of it (estim-sensors' `seeds` module).
//!
//! Truth rows with increments: row k carries the bias and saturation flag of the
//! interval [t_k, t_{k+1}] (the bias b_k, the same as row k of a rate run with the same
//! seed); the last row carries the bias the next interval would have, and 0 for
//! saturation.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Args, ValueEnum};
use estim::sensors::logs::truth::{TruthCsvWriter, TruthRow};
use estim::sensors::logs::writer::{write_imu_csv_file, write_increment_csv_file};
use estim::sensors::simulator::{RotationScheme, Scenario, ScenarioBuilder, TruthSample};
use estim::sensors::{seeds, ImuBias, ImuErrorModel, ImuIncrementSample, ImuLog, ImuPreset, ImuSample};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Vector3;

use super::meta::{self, Metadata};
use super::CliError;

/// File names inside `--out`.
pub const IMU_FILE: &str = "imu.csv";
/// Truth file name.
pub const TRUTH_FILE: &str = "truth.csv";
/// Metadata file name.
pub const META_FILE: &str = "meta.json";

const OUTPUT_HELP: &str = "\
Output (in --out DIR; existing files of these names are replaced once all three are
complete; a run that fails leaves no partial file):
  imu.csv    generic IMU CSV, readable by estim-sensors' generic readers; '#' lines
             hold the provenance. With --imu-output rates (generic::read):
             t[s], omega_x..z[rad/s] (gyro, omega_ib^b), f_x..z[m/s^2] (specific force
             f_ib^b), stance[bool] (truth labels). With --imu-output increments
             (generic::read_increments), one row per sample interval:
             t_start[s], t_end[s], dtheta_x..z[rad] (attitude increment), dv_x..z[m/s]
             (velocity increment), stance[bool] (foot still at both ends).
  truth.csv  one row per IMU sample time: t[s], position p_n/p_e/p_d[m] and velocity
             v_n/v_e/v_d[m/s] of the sensing point in local NED, attitude quaternion
             q_w..q_z of C_b^n and roll/pitch/yaw[deg], stance[bool], platform_angle[deg],
             platform_rate[deg/s], the additive IMU biases bias_gyro_*[rad/s] and
             bias_accel_*[m/s^2], saturated[bool] (readable by logs::truth).
  meta.json  scenario, seeds, preset, every option, derived figures and the estim
             version: enough to reproduce the run.

Frames: n = local-level NED with its origin on the floor at the start; b = the IMU's
sensing axes (x toe, y right, z down through the sole when the platform angle is 0).

Examples:
  estim simulate --scenario paper-trial --out runs/paper
  estim simulate --scenario square-walk --out runs/sq --rotation continuous \\
      --rotation-rate 90 --lever-arm-mm 0,0,10 --seed 7
  estim simulate --scenario square-walk --out runs/inc --imu-output increments";

/// Options of `estim simulate`.
#[derive(Debug, Clone, Args)]
#[command(after_long_help = OUTPUT_HELP)]
pub struct SimulateArgs {
    /// The walk: `paper-trial` = the paper's protocol (2 s still, 20 laps of a 26.6 m × 14 m
    /// rectangle, about 1300 s; platform spinning for the first half of the laps),
    /// `square-walk` = one lap of an 18.2 m square (about 60 s, no rotation by default).
    #[arg(long, value_enum)]
    pub scenario: ScenarioName,

    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,

    /// Seed of the IMU errors and of the platform jitter (same seed, same files; the two
    /// draw from separate random streams of it).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,

    /// IMU sample rate, Hz (1 to 10000; a run holds at most 10 million samples).
    #[arg(
        long,
        value_name = "HZ",
        default_value_t = 100.0,
        allow_negative_numbers = true
    )]
    pub rate: f64,

    /// IMU error preset.
    #[arg(
        long,
        value_name = "NAME",
        default_value = "gx3-25",
        value_parser = PossibleValuesParser::new(ImuPreset::NAMES).try_map(|s| s.parse::<ImuPreset>())
    )]
    pub preset: ImuPreset,

    /// What the IMU outputs: `rates` = angular rate and specific force samples;
    /// `increments` = the attitude and velocity increments (delta-theta, delta-v) of an
    /// integrating IMU over each sample interval.
    #[arg(long, value_enum, value_name = "FORM", default_value_t = ImuOutput::Rates)]
    pub imu_output: ImuOutput,

    /// Write the error-free IMU output (no bias, noise, scale factor, quantisation or
    /// clipping); the preset is then unused.
    #[arg(long)]
    pub no_errors: bool,

    /// Scale-factor and misalignment errors of the preset [default: off for paper-trial,
    /// as in the paper-reproduction case; on for square-walk].
    #[arg(long, value_enum, value_name = "ON|OFF")]
    pub scale_misalignment: Option<Switch>,

    /// Number of laps, 1 to 1000 [default: 20 for paper-trial, 1 for square-walk]. For paper-trial
    /// the 3 s stop and the end of the `paper` rotation come after lap N/2.
    #[arg(long, value_name = "N")]
    pub laps: Option<usize>,

    /// Platform rotation scheme: `off`; `continuous` at --rotation-rate for the whole
    /// walk; `paper` at --rotation-rate for the first half of the laps, then stopped;
    /// `reversing` at ±--rotation-rate, reversing every --reverse-every seconds;
    /// `indexing` = flips of --index-step with dwells [default: paper for paper-trial,
    /// off for square-walk].
    #[arg(long, value_enum, value_name = "SCHEME")]
    pub rotation: Option<RotationName>,

    /// Platform rate, deg/s (negative turns the other way; -3600 to 3600).
    #[arg(
        long,
        value_name = "DEG_S",
        default_value_t = 36.0,
        allow_negative_numbers = true
    )]
    pub rotation_rate: f64,

    /// Platform axis, in the IMU's body axes.
    #[arg(long, value_enum, value_name = "AXIS", default_value_t = Axis::Y)]
    pub rotation_axis: Axis,

    /// Relative RMS rate jitter of a continuously turning platform, % of the rate (0 to 100).
    #[arg(
        long,
        value_name = "PERCENT",
        default_value_t = 1.0,
        allow_negative_numbers = true
    )]
    pub jitter: f64,

    /// Lever arm from the platform axis to the IMU's sensing point, body axes, mm
    /// (e.g. `--lever-arm-mm=-5,0,10`; each -1000 to 1000).
    #[arg(
        long,
        value_name = "X,Y,Z",
        default_value = "0,0,0",
        allow_hyphen_values = true,
        value_parser = parse_lever_arm_mm
    )]
    pub lever_arm_mm: LeverArmMm,

    /// Time between reversals of the `reversing` scheme, s (0.01 to 100000).
    #[arg(long, value_name = "S", default_value_t = 10.0, allow_negative_numbers = true)]
    pub reverse_every: f64,

    /// Flip angle of the `indexing` scheme, deg (non-zero, -360 to 360).
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 180.0,
        allow_negative_numbers = true
    )]
    pub index_step: f64,

    /// Duration of one flip of the `indexing` scheme, s (0.01 to 3600).
    #[arg(long, value_name = "S", default_value_t = 1.0, allow_negative_numbers = true)]
    pub index_flip: f64,

    /// Still time between flips of the `indexing` scheme, s (0 to 3600).
    #[arg(long, value_name = "S", default_value_t = 10.0, allow_negative_numbers = true)]
    pub index_dwell: f64,

    /// Let `indexing` flips accumulate (0, step, 2·step, …) instead of going back and forth.
    #[arg(long)]
    pub index_accumulate: bool,

    /// Include the Earth rate in the gyros and the Coriolis term in the accelerometers.
    #[arg(long)]
    pub earth_rate: bool,

    /// No progress bar and no summary line.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The named scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ScenarioName {
    /// The paper's 20-lap protocol.
    PaperTrial,
    /// One lap of an 18.2 m square.
    SquareWalk,
}

impl ScenarioName {
    /// The name as typed.
    pub fn name(self) -> &'static str {
        match self {
            Self::PaperTrial => "paper-trial",
            Self::SquareWalk => "square-walk",
        }
    }

    fn default_laps(self) -> usize {
        match self {
            Self::PaperTrial => Scenario::PAPER_TRIAL_LAPS,
            Self::SquareWalk => Scenario::SQUARE_WALK_LAPS,
        }
    }

    /// The library's scenario with `laps` laps (for paper-trial the stop after lap N/2).
    fn builder(self, laps: usize) -> ScenarioBuilder {
        match self {
            Self::PaperTrial => Scenario::paper_trial_laps(laps),
            Self::SquareWalk => Scenario::square_walk_laps(laps),
        }
    }
}

/// The IMU output forms of the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ImuOutput {
    /// Angular rate and specific force samples.
    Rates,
    /// Attitude and velocity increments over each sample interval.
    Increments,
}

impl ImuOutput {
    /// The name as typed.
    pub fn name(self) -> &'static str {
        match self {
            Self::Rates => "rates",
            Self::Increments => "increments",
        }
    }
}

/// The rotation schemes of the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RotationName {
    /// No rotation.
    Off,
    /// Constant rate for the whole walk.
    Continuous,
    /// Rate for the first half of the laps, then off (the paper's protocol).
    Paper,
    /// Indexing flips with dwells.
    Indexing,
    /// Rate reversing periodically.
    Reversing,
}

impl RotationName {
    /// The name as typed.
    pub fn name(self) -> &'static str {
        match self {
            Self::Off => "off",
            Self::Continuous => "continuous",
            Self::Paper => "paper",
            Self::Indexing => "indexing",
            Self::Reversing => "reversing",
        }
    }
}

/// A body axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Axis {
    /// Body x.
    X,
    /// Body y.
    Y,
    /// Body z.
    Z,
}

impl Axis {
    /// The axis name (`x`, `y`, `z`).
    pub fn name(self) -> &'static str {
        match self {
            Self::X => "x",
            Self::Y => "y",
            Self::Z => "z",
        }
    }

    /// The unit vector.
    pub fn unit(self) -> Vector3<f64> {
        match self {
            Self::X => Vector3::x(),
            Self::Y => Vector3::y(),
            Self::Z => Vector3::z(),
        }
    }
}

/// On or off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Switch {
    /// On.
    On,
    /// Off.
    Off,
}

/// A lever arm as typed, in millimetres (body axes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeverArmMm(pub [f64; 3]);

/// Parses `X,Y,Z` in millimetres (the `--lever-arm-mm` value).
pub fn parse_lever_arm_mm(s: &str) -> Result<LeverArmMm, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [x, y, z] = parts.as_slice() else {
        return Err(format!(
            "expected three comma-separated numbers X,Y,Z in mm, got `{s}`"
        ));
    };
    let mut v = [0.0; 3];
    for (slot, (text, axis)) in v.iter_mut().zip([(x, "X"), (y, "Y"), (z, "Z")]) {
        *slot = text
            .parse::<f64>()
            .map_err(|_| format!("{axis} = `{text}` is not a number (mm)"))?;
        if !slot.is_finite() {
            return Err(format!("{axis} = `{text}` must be finite"));
        }
    }
    Ok(LeverArmMm(v))
}

/// `--rate` range \[Hz\]: from a slow logger to well above any foot-mounted IMU.
pub const RATE_HZ: (f64, f64) = (1.0, 10_000.0);
/// `--laps` at most (the paper walks 20; 1000 paper laps last about 18 hours).
pub const MAX_LAPS: usize = 1000;
/// Samples a run may hold (memory: about 60 bytes a sample are kept until the IMU CSV
/// is written, so at most about 0.6 GB; the truth CSV alone is about 4 GB then).
pub const MAX_SAMPLES: usize = 10_000_000;
/// `--rotation-rate` range \[deg/s\] (10 turns a second; the paper's unit clips at
/// 1200 °/s).
pub const ROTATION_RATE_DEG_S: (f64, f64) = (-3600.0, 3600.0);
/// `--jitter` range \[% of the rate\].
pub const JITTER_PERCENT: (f64, f64) = (0.0, 100.0);
/// Range of each `--lever-arm-mm` component \[mm\].
pub const LEVER_ARM_MM: (f64, f64) = (-1000.0, 1000.0);
/// `--reverse-every` range \[s\].
pub const REVERSE_EVERY_S: (f64, f64) = (0.01, 100_000.0);
/// `--index-flip` range \[s\].
pub const INDEX_FLIP_S: (f64, f64) = (0.01, 3600.0);
/// `--index-dwell` range \[s\].
pub const INDEX_DWELL_S: (f64, f64) = (0.0, 3600.0);

/// A number as typed back in a message: plain, or in exponent form when very large or
/// very small (so `1e300` is not shown with 300 digits).
fn shown(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-3..1e6).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// `value` of `option` inside `range` (inclusive; NaN is outside), else an error naming
/// the option and the range.
fn in_range(option: &'static str, value: f64, range: (f64, f64), unit: &str) -> Result<(), CliError> {
    if (range.0..=range.1).contains(&value) {
        Ok(())
    } else {
        Err(invalid(
            option,
            format!(
                "must be between {} and {} {unit}, got {}",
                range.0,
                range.1,
                shown(value)
            ),
        ))
    }
}

fn too_many_samples(args: &SimulateArgs, duration: f64, samples: f64) -> CliError {
    invalid(
        "--rate",
        format!(
            "{} Hz over the {duration:.0} s walk gives {samples:.0} samples, more than the \
             {MAX_SAMPLES} allowed; lower --rate or --laps",
            args.rate
        ),
    )
}

/// Refuses, before the scenario is built, a run that would clearly exceed
/// [`MAX_SAMPLES`]: the walk's duration is extrapolated from one and two laps (a long
/// walk takes a while to build only to be refused).
fn check_estimated_sample_count(args: &SimulateArgs, laps: usize) -> Result<(), CliError> {
    let duration = |laps: usize| {
        args.scenario
            .builder(laps)
            .rotation(RotationScheme::Off)
            .build()
            .map(|s| s.duration())
    };
    let (one, two) = (duration(1)?, duration(2)?);
    let estimate = one + (two - one).max(0.0) * (laps.saturating_sub(1)) as f64;
    let samples = estimate * args.rate;
    // Margin: the exact count is checked once the scenario is built.
    if samples > 1.05 * MAX_SAMPLES as f64 {
        return Err(too_many_samples(args, estimate, samples));
    }
    Ok(())
}

/// Refuses a run whose sample count (rate × duration) exceeds [`MAX_SAMPLES`] (or is
/// below 2), before anything is allocated or written.
fn check_sample_count(args: &SimulateArgs, scenario: &Scenario) -> Result<usize, CliError> {
    let duration = scenario.duration();
    let samples = duration * args.rate;
    if !(samples.is_finite() && samples < MAX_SAMPLES as f64) {
        return Err(too_many_samples(args, duration, samples));
    }
    let n = scenario.sample_count();
    if !(2..=MAX_SAMPLES).contains(&n) {
        return Err(invalid(
            "--rate",
            format!("gives {n} samples; between 2 and {MAX_SAMPLES} are needed"),
        ));
    }
    Ok(n)
}

/// The output files, written under temporary names in the output directory and renamed
/// into place only once all are complete: a failed run leaves no partial file (and the
/// files of an earlier run stay as they were). Dropped before [`commit`](Self::commit),
/// it removes the temporary files.
struct Staged {
    /// (temporary, final) paths.
    files: Vec<(PathBuf, PathBuf)>,
    committed: bool,
}

impl Staged {
    fn new(dir: &Path, names: &[&str]) -> Self {
        let pid = std::process::id();
        Self {
            files: names
                .iter()
                .map(|name| (dir.join(format!(".{name}.{pid}.partial")), dir.join(name)))
                .collect(),
            committed: false,
        }
    }

    /// The temporary path of file `k`.
    fn tmp(&self, k: usize) -> PathBuf {
        self.files.get(k).map(|(t, _)| t.clone()).unwrap_or_default()
    }

    fn commit(mut self) -> Result<(), CliError> {
        for (tmp, path) in &self.files {
            fs::rename(tmp, path).map_err(|source| CliError::Write {
                path: path.clone(),
                source,
            })?;
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            for (tmp, _) in &self.files {
                // Absent if never created or already renamed: nothing to do then.
                let _ = fs::remove_file(tmp);
            }
        }
    }
}

fn invalid(option: &'static str, reason: impl Into<String>) -> CliError {
    CliError::InvalidOption {
        option,
        reason: reason.into(),
    }
}

/// The options resolved against the scenario's defaults, SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    /// Laps walked.
    pub laps: usize,
    /// The rotation scheme chosen.
    pub rotation_name: RotationName,
    /// The simulator's rotation scheme (rad/s, rad, s).
    pub rotation: RotationScheme,
    /// Whether scale factor and misalignment are on.
    pub scale_misalignment: bool,
    /// The error model applied (`None` with `--no-errors`).
    pub error_model: Option<ImuErrorModel>,
}

impl SimulateArgs {
    /// Checks the options and resolves the defaults that depend on the scenario.
    pub fn resolve(&self) -> Result<Resolved, CliError> {
        in_range("--rate", self.rate, RATE_HZ, "Hz")?;
        in_range(
            "--rotation-rate",
            self.rotation_rate,
            ROTATION_RATE_DEG_S,
            "deg/s",
        )?;
        in_range("--jitter", self.jitter, JITTER_PERCENT, "%")?;
        for (axis, x) in ["X", "Y", "Z"].iter().zip(self.lever_arm_mm.0) {
            if !(LEVER_ARM_MM.0..=LEVER_ARM_MM.1).contains(&x) {
                return Err(invalid(
                    "--lever-arm-mm",
                    format!(
                        "each component must be between {} and {} mm, got {axis} = {x}",
                        LEVER_ARM_MM.0, LEVER_ARM_MM.1
                    ),
                ));
            }
        }
        in_range("--reverse-every", self.reverse_every, REVERSE_EVERY_S, "s")?;
        if !(self.index_step.is_finite() && self.index_step != 0.0 && self.index_step.abs() <= 360.0) {
            return Err(invalid(
                "--index-step",
                format!(
                    "must be a non-zero angle between -360 and 360 deg, got {}",
                    self.index_step
                ),
            ));
        }
        in_range("--index-flip", self.index_flip, INDEX_FLIP_S, "s")?;
        in_range("--index-dwell", self.index_dwell, INDEX_DWELL_S, "s")?;
        let laps = self.laps.unwrap_or(self.scenario.default_laps());
        if !(1..=MAX_LAPS).contains(&laps) {
            return Err(invalid(
                "--laps",
                format!("must be between 1 and {MAX_LAPS}, got {laps}"),
            ));
        }
        let rotation_name = self.rotation.unwrap_or(match self.scenario {
            ScenarioName::PaperTrial => RotationName::Paper,
            ScenarioName::SquareWalk => RotationName::Off,
        });
        let rate = self.rotation_rate.to_radians();
        let rotation = match rotation_name {
            RotationName::Off => RotationScheme::Off,
            RotationName::Continuous => RotationScheme::Constant { rate },
            RotationName::Paper => {
                if laps < 2 {
                    return Err(invalid(
                        "--rotation",
                        format!(
                            "`paper` spins for the first half of the laps and needs --laps >= 2, got {laps}"
                        ),
                    ));
                }
                RotationScheme::OnForLaps { rate, laps: laps / 2 }
            }
            RotationName::Reversing => RotationScheme::Reversing {
                rate,
                half_period: self.reverse_every,
            },
            RotationName::Indexing => RotationScheme::Indexing {
                step: self.index_step.to_radians(),
                flip_duration: self.index_flip,
                dwell: self.index_dwell,
                alternate: !self.index_accumulate,
            },
        };
        let scale_misalignment = match self.scale_misalignment {
            Some(s) => s == Switch::On,
            None => self.scenario == ScenarioName::SquareWalk,
        };
        let error_model = (!self.no_errors).then(|| {
            let full = self.preset.error_model::<f64>();
            if scale_misalignment {
                full
            } else {
                full.without_scale_and_misalignment()
            }
        });
        Ok(Resolved {
            laps,
            rotation_name,
            rotation,
            scale_misalignment,
            error_model,
        })
    }

    /// The scenario builder for these options.
    pub fn builder(&self, resolved: &Resolved) -> ScenarioBuilder {
        let [x, y, z] = self.lever_arm_mm.0;
        self.scenario
            .builder(resolved.laps)
            .rate_hz(self.rate)
            .seed(self.seed)
            .rotation(resolved.rotation.clone())
            .platform_axis(self.rotation_axis.unit())
            .lever_arm(Vector3::new(x, y, z) * 1e-3)
            .jitter(self.jitter / 100.0)
            .earth_rate(self.earth_rate)
    }

    /// The rotation options as recorded in the metadata.
    fn rotation_meta(&self, resolved: &Resolved) -> meta::Rotation {
        let rate_deg_s = self.rotation_rate;
        let scheme = match resolved.rotation {
            RotationScheme::OnForLaps { laps, .. } => meta::RotationScheme::Paper {
                rate_deg_s,
                laps_on: laps,
            },
            RotationScheme::Constant { .. } => meta::RotationScheme::Continuous { rate_deg_s },
            RotationScheme::Reversing { half_period, .. } => meta::RotationScheme::Reversing {
                rate_deg_s,
                reverse_every_s: half_period,
            },
            RotationScheme::Indexing {
                flip_duration,
                dwell,
                alternate,
                ..
            } => meta::RotationScheme::Indexing {
                step_deg: self.index_step,
                flip_s: flip_duration,
                dwell_s: dwell,
                alternate,
            },
            _ => meta::RotationScheme::Off,
        };
        let rotating = !matches!(scheme, meta::RotationScheme::Off);
        meta::Rotation {
            scheme,
            axis: self.rotation_axis.name(),
            jitter_percent: if rotating && !matches!(resolved.rotation, RotationScheme::Indexing { .. }) {
                self.jitter
            } else {
                0.0
            },
        }
    }
}

fn progress_bar(len: usize, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    // Draws on stderr only when it is a terminal; nothing in pipes and logs.
    let bar = ProgressBar::new(len as u64);
    if let Ok(style) = ProgressStyle::with_template("{msg:10} [{bar:30}] {percent:>3}% eta {eta}") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

fn create_dir(path: &Path) -> Result<(), CliError> {
    fs::create_dir_all(path).map_err(|source| CliError::CreateDir {
        path: path.to_path_buf(),
        source,
    })
}

/// The measured IMU output of a run, in the form asked for, with one stance label per
/// row.
enum Measured {
    Rates(Vec<ImuSample>),
    Increments(Vec<ImuIncrementSample>),
}

/// Runs `estim simulate`. Every option is range-checked and the sample count bounded
/// before anything is written; the files appear only when all three are complete, and
/// an output directory this run created is removed again if the run fails.
pub fn run(args: &SimulateArgs) -> Result<(), CliError> {
    let resolved = args.resolve()?;
    check_estimated_sample_count(args, resolved.laps)?;
    let scenario = args.builder(&resolved).build()?;
    let n = check_sample_count(args, &scenario)?;
    let errors = match resolved.error_model {
        Some(model) => Some(model.simulator(args.rate, args.seed)?),
        None => None,
    };
    let created = !args.out.exists();
    create_dir(&args.out)?;
    let result = simulate_into(args, &resolved, &scenario, n, errors);
    if result.is_err() && created {
        // Only succeeds if the directory is empty: nothing else is touched.
        let _ = fs::remove_dir(&args.out);
    }
    result
}

fn simulate_into(
    args: &SimulateArgs,
    resolved: &Resolved,
    scenario: &Scenario,
    n: usize,
    mut errors: Option<estim::sensors::ImuErrorSimulator>,
) -> Result<(), CliError> {
    for name in [IMU_FILE, TRUTH_FILE, META_FILE] {
        let path = args.out.join(name);
        if path.is_dir() {
            return Err(CliError::Write {
                path,
                source: std::io::Error::other("a directory of that name is in the way"),
            });
        }
    }
    let staged = Staged::new(&args.out, &[IMU_FILE, TRUTH_FILE, META_FILE]);
    let (imu_path, truth_path, meta_path) = (staged.tmp(0), staged.tmp(1), staged.tmp(2));

    let preset = if args.no_errors {
        "none (--no-errors)".to_string()
    } else {
        args.preset.to_string()
    };
    let provenance = vec![
        format!(
            "estim {} simulate: scenario {}, laps {}",
            env!("CARGO_PKG_VERSION"),
            args.scenario.name(),
            resolved.laps
        ),
        format!(
            "seed {}, rate {} Hz, IMU preset {preset}, IMU output {}, details in {META_FILE}",
            args.seed,
            args.rate,
            args.imu_output.name()
        ),
    ];
    let mut truth_comments = provenance.clone();
    truth_comments.push(
        "truth of the IMU sensing point: p, v in local NED [m, m/s]; q = C_b^n (scalar first); \
         ZYX Euler angles of C_b^n [deg]; additive IMU biases in the IMU CSV's units"
            .to_string(),
    );
    if args.imu_output == ImuOutput::Increments {
        truth_comments.push(
            "with increments, row k holds the bias and saturation of the interval [t_k, t_k+1]".to_string(),
        );
    }
    let mut imu_comments = provenance;
    imu_comments.push(match args.imu_output {
        ImuOutput::Rates => format!(
            "body axes: x toe, y right, z down (at platform angle 0); stance = truth labels; truth in {TRUTH_FILE}"
        ),
        ImuOutput::Increments => format!(
            "integrating IMU: one row per sample interval; body axes: x toe, y right, z down (at platform \
             angle 0); stance = foot still at both ends of the interval; truth in {TRUTH_FILE}"
        ),
    });
    let truth_refs: Vec<&str> = truth_comments.iter().map(String::as_str).collect();

    let bar = progress_bar(n, args.quiet);
    bar.set_message("simulating");
    let mut truth = TruthCsvWriter::create(&truth_path, &truth_refs)?;
    let mut measured = match args.imu_output {
        ImuOutput::Rates => Measured::Rates(Vec::with_capacity(n)),
        ImuOutput::Increments => Measured::Increments(Vec::with_capacity(n)),
    };
    let mut stance = Vec::with_capacity(n);
    let mut saturated_rows = 0usize;
    let mut stance_samples = 0usize;
    let zero = ImuBias {
        gyro: Vector3::zeros(),
        accel: Vector3::zeros(),
    };
    let turn_on = errors.as_ref().map(|e| e.turn_on_bias()).unwrap_or(zero);
    let mut prev: Option<TruthSample> = None;
    for (k, s) in scenario.samples().enumerate() {
        stance_samples += usize::from(s.stance);
        match &mut measured {
            Measured::Rates(out) => {
                let (sample, bias, saturated) = match errors.as_mut() {
                    Some(sim) => {
                        let c = sim.apply(&s.imu())?;
                        (c.sample, c.bias, c.saturation.any())
                    }
                    None => (s.imu(), zero, false),
                };
                truth.write_row(&TruthRow::from_sample(&s, &bias, saturated))?;
                saturated_rows += usize::from(saturated);
                out.push(sample);
                stance.push(s.stance);
            }
            Measured::Increments(out) => {
                if let Some(a) = prev.take() {
                    let exact = scenario.increment_between(&a, &s);
                    let (inc, bias, saturated) = match errors.as_mut() {
                        Some(sim) => {
                            let c = sim.apply_increment(&exact)?;
                            (c.sample, c.bias, c.saturation.any())
                        }
                        None => (exact, zero, false),
                    };
                    truth.write_row(&TruthRow::from_sample(&a, &bias, saturated))?;
                    saturated_rows += usize::from(saturated);
                    out.push(inc);
                    stance.push(a.stance && s.stance);
                }
                prev = Some(s);
            }
        }
        if k % 1024 == 1023 {
            bar.inc(1024);
        }
    }
    if let Some(last) = prev {
        // No interval starts at the last sample: the bias the next one would carry.
        let bias = errors.as_ref().map(|e| e.current_bias()).unwrap_or(zero);
        truth.write_row(&TruthRow::from_sample(&last, &bias, false))?;
    }
    let truth_rows = truth.rows();
    truth.finish()?;
    bar.set_position(n as u64);
    bar.set_message("writing");
    let comment_refs: Vec<&str> = imu_comments.iter().map(String::as_str).collect();
    let imu_rows = match measured {
        Measured::Rates(samples) => {
            let log = ImuLog::new(
                samples,
                format!("estim simulate --scenario {}", args.scenario.name()),
            )?
            .with_nominal_rate_hz(args.rate)?;
            write_imu_csv_file(&imu_path, &log, Some(&stance), &comment_refs)?;
            log.len()
        }
        Measured::Increments(incs) => {
            write_increment_csv_file(&imu_path, &incs, Some(&stance), &comment_refs)?;
            incs.len()
        }
    };
    bar.finish_and_clear();

    let origin = scenario.origin();
    let gait = scenario.trajectory().gait();
    let metadata = Metadata {
        estim_version: env!("CARGO_PKG_VERSION"),
        command: std::env::args_os()
            .map(|a| a.to_string_lossy().into_owned())
            .collect(),
        scenario: args.scenario.name(),
        laps: resolved.laps,
        seed: args.seed,
        random_streams: meta::RandomStreams {
            imu_errors: vec![
                seeds::IMU_TURN_ON,
                seeds::IMU_GYRO_WHITE,
                seeds::IMU_ACCEL_WHITE,
                seeds::IMU_GYRO_GAUSS_MARKOV,
                seeds::IMU_ACCEL_GAUSS_MARKOV,
                seeds::IMU_GYRO_RANDOM_WALK,
                seeds::IMU_ACCEL_RANDOM_WALK,
            ],
            platform_jitter: seeds::PLATFORM_JITTER,
        },
        rate_hz: args.rate,
        imu_output: args.imu_output.name(),
        samples: truth_rows,
        imu_rows,
        duration_s: scenario.duration(),
        stance_fraction: stance_samples as f64 / truth_rows.max(1) as f64,
        saturated_rows,
        imu: meta::Imu {
            errors: !args.no_errors,
            preset: (!args.no_errors).then(|| args.preset.name()),
            preset_description: (!args.no_errors).then(|| args.preset.description()),
            scale_and_misalignment: !args.no_errors && resolved.scale_misalignment,
            turn_on_bias_gyro_rad_s: turn_on.gyro.into(),
            turn_on_bias_accel_m_s2: turn_on.accel.into(),
        },
        rotation: args.rotation_meta(resolved),
        lever_arm_mm: args.lever_arm_mm.0,
        earth_rate: args.earth_rate,
        gravity_n_m_s2: scenario.gravity_n().into(),
        origin: meta::Origin {
            lat_deg: origin.lat.to_degrees(),
            lon_deg: origin.lon.to_degrees(),
            h_m: origin.h,
        },
        gait: meta::Gait {
            stride_length_m: gait.stride_length,
            period_s: gait.period,
            foot_flat_s: gait.foot_flat,
            peak_pitch_rate_deg_s: scenario
                .trajectory()
                .stride_profile()
                .peak_pitch_rate()
                .to_degrees(),
            heel_height_m: gait.heel_height,
        },
        strides: scenario.trajectory().stride_count(),
        files: meta::Files {
            imu: IMU_FILE,
            truth: TRUTH_FILE,
        },
    };
    metadata.write(&meta_path)?;
    staged.commit()?;

    if !args.quiet {
        let mut out = std::io::stdout().lock();
        let rows = match args.imu_output {
            ImuOutput::Rates => "samples",
            ImuOutput::Increments => "increments",
        };
        let what = format!("{imu_rows} {rows}");
        let saturated = if saturated_rows > 0 {
            format!(" ({saturated_rows} {rows} saturated)")
        } else {
            String::new()
        };
        // A closed stdout (e.g. `| head`) is not an error of the simulation.
        let _ = writeln!(
            out,
            "estim simulate: {} (laps {}, {:.1} s, {what} at {} Hz, preset {preset}, rotation {}) -> {}: {IMU_FILE}, {TRUTH_FILE}, {META_FILE}{}",
            args.scenario.name(),
            resolved.laps,
            scenario.duration(),
            args.rate,
            resolved.rotation_name.name(),
            args.out.display(),
            saturated,
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    fn parse(extra: &[&str]) -> Result<SimulateArgs, clap::Error> {
        let mut argv = vec!["estim", "simulate", "--out", "/tmp/unused"];
        argv.extend_from_slice(extra);
        let cli = super::super::Cli::try_parse_from(argv)?;
        match cli.command {
            super::super::Command::Simulate(a) => Ok(a),
            other => panic!("not simulate: {other:?}"),
        }
    }

    #[test]
    fn defaults_reproduce_the_library_scenarios() {
        for (name, lib) in [
            ("paper-trial", Scenario::paper_trial()),
            ("square-walk", Scenario::square_walk()),
        ] {
            let args = parse(&["--scenario", name]).unwrap();
            let r = args.resolve().unwrap();
            assert_eq!(args.builder(&r), lib, "{name}");
            assert_eq!(args.imu_output, ImuOutput::Rates);
        }
    }

    #[test]
    fn laps_use_the_library_lap_constructors() {
        for (name, laps, lib) in [
            ("paper-trial", "6", Scenario::paper_trial_laps(6)),
            ("paper-trial", "20", Scenario::paper_trial()),
            ("square-walk", "3", Scenario::square_walk_laps(3)),
        ] {
            let args = parse(&["--scenario", name, "--laps", laps]).unwrap();
            assert_eq!(args.builder(&args.resolve().unwrap()), lib, "{name} {laps}");
        }
        // With another scheme the route keeps the stop after lap N/2, the rotation
        // follows the option.
        let args = parse(&["--scenario", "paper-trial", "--laps", "4", "--rotation", "off"]).unwrap();
        assert_eq!(
            args.builder(&args.resolve().unwrap()),
            Scenario::paper_trial_laps(4).rotation(RotationScheme::Off)
        );
    }

    #[test]
    fn imu_output_form_is_parsed() {
        let args = parse(&["--scenario", "square-walk", "--imu-output", "increments"]).unwrap();
        assert_eq!(args.imu_output, ImuOutput::Increments);
        assert_eq!(args.imu_output.name(), "increments");
        assert!(parse(&["--scenario", "square-walk", "--imu-output", "deltas"]).is_err());
    }

    #[test]
    fn paper_scheme_spins_for_half_the_laps() {
        let args = parse(&[
            "--scenario",
            "paper-trial",
            "--laps",
            "6",
            "--rotation-rate",
            "90",
        ])
        .unwrap();
        let r = args.resolve().unwrap();
        assert_eq!(
            r.rotation,
            RotationScheme::OnForLaps {
                rate: 90f64.to_radians(),
                laps: 3
            }
        );
        let sc = args.builder(&r).build().unwrap();
        let short = Scenario::paper_trial().build().unwrap();
        assert!(
            sc.duration() < 0.4 * short.duration(),
            "{} vs {}",
            sc.duration(),
            short.duration()
        );
        let err = parse(&["--scenario", "paper-trial", "--laps", "1"])
            .unwrap()
            .resolve()
            .unwrap_err();
        assert!(err.to_string().contains("--laps >= 2"), "{err}");
    }

    #[test]
    fn degrees_and_millimetres_become_si() {
        let args = parse(&[
            "--scenario",
            "square-walk",
            "--rotation",
            "indexing",
            "--index-step",
            "-90",
            "--rotation-axis",
            "z",
            "--lever-arm-mm=-5,0,10",
        ])
        .unwrap();
        let r = args.resolve().unwrap();
        match r.rotation {
            RotationScheme::Indexing { step, alternate, .. } => {
                assert!((step + core::f64::consts::FRAC_PI_2).abs() < 1e-15);
                assert!(alternate);
            }
            other => panic!("unexpected {other:?}"),
        }
        let sc = args.builder(&r).build().unwrap();
        assert_eq!(sc.platform().lever_arm_b, Vector3::new(-5e-3, 0.0, 10e-3));
        assert_eq!(sc.platform().axis.into_inner(), Vector3::z());
    }

    #[test]
    fn scale_and_misalignment_default_per_scenario() {
        let paper = parse(&["--scenario", "paper-trial"]).unwrap().resolve().unwrap();
        assert!(!paper.scale_misalignment);
        let model = paper.error_model.unwrap();
        assert_eq!(
            model,
            ImuPreset::Gx3_25
                .error_model::<f64>()
                .without_scale_and_misalignment()
        );
        let square = parse(&["--scenario", "square-walk", "--preset", "tactical"])
            .unwrap()
            .resolve()
            .unwrap();
        assert!(square.scale_misalignment);
        assert_eq!(
            square.error_model.unwrap(),
            ImuPreset::Tactical.error_model::<f64>()
        );
        let forced = parse(&["--scenario", "square-walk", "--scale-misalignment", "off"]).unwrap();
        assert!(!forced.resolve().unwrap().scale_misalignment);
        assert!(parse(&["--scenario", "square-walk", "--no-errors"])
            .unwrap()
            .resolve()
            .unwrap()
            .error_model
            .is_none());
    }

    #[test]
    fn bad_values_are_refused_with_the_option_name() {
        assert!(parse(&["--scenario", "square-walk", "--preset", "hg9900"]).is_err());
        assert!(parse(&["--scenario", "square-walk", "--lever-arm-mm", "1,2"]).is_err());
        assert!(parse(&["--scenario", "square-walk", "--lever-arm-mm", "1,x,2"]).is_err());
        assert!(parse(&["--scenario", "circle"]).is_err());
        let cases: [(&[&str], &str); 6] = [
            (&["--rate", "0"], "--rate"),
            (&["--rate", "NaN"], "--rate"),
            (&["--jitter", "-1"], "--jitter"),
            (&["--laps", "0"], "--laps"),
            (
                &["--rotation", "reversing", "--reverse-every", "0"],
                "--reverse-every",
            ),
            (&["--rotation", "indexing", "--index-flip", "0"], "--index-flip"),
        ];
        for (extra, option) in cases {
            let mut argv = vec!["--scenario", "square-walk"];
            argv.extend_from_slice(extra);
            let err = parse(&argv).unwrap().resolve().unwrap_err();
            assert!(err.to_string().contains(option), "{err}");
        }
    }

    #[test]
    fn every_numeric_option_is_range_checked_naming_option_and_range() {
        let cases: [(&[&str], &str, &str); 16] = [
            (&["--rate", "1e7"], "--rate", "between 1 and 10000 Hz, got 1e7"),
            (
                &["--rate", "1e300"],
                "--rate",
                "between 1 and 10000 Hz, got 1e300",
            ),
            (&["--rate", "0.5"], "--rate", "got 0.5"),
            (&["--rate", "-100"], "--rate", "got -100"),
            (&["--rate", "inf"], "--rate", "got inf"),
            (
                &["--laps", "4294967297"],
                "--laps",
                "between 1 and 1000, got 4294967297",
            ),
            (&["--laps", "1001"], "--laps", "between 1 and 1000"),
            (
                &["--rotation-rate", "1e6"],
                "--rotation-rate",
                "between -3600 and 3600 deg/s",
            ),
            (&["--jitter", "101"], "--jitter", "between 0 and 100 %"),
            (&["--lever-arm-mm", "0,0,5000"], "--lever-arm-mm", "got Z = 5000"),
            (
                &["--reverse-every", "1e9"],
                "--reverse-every",
                "between 0.01 and 100000 s",
            ),
            (
                &["--index-step", "720"],
                "--index-step",
                "between -360 and 360 deg",
            ),
            (&["--index-step", "0"], "--index-step", "non-zero"),
            (&["--index-flip", "0"], "--index-flip", "between 0.01 and 3600 s"),
            (&["--index-dwell", "-1"], "--index-dwell", "between 0 and 3600 s"),
            (&["--index-dwell", "NaN"], "--index-dwell", "got NaN"),
        ];
        for (extra, option, range) in cases {
            let mut argv = vec!["--scenario", "square-walk"];
            argv.extend_from_slice(extra);
            let err = parse(&argv).unwrap().resolve().unwrap_err();
            let msg = err.to_string();
            assert!(msg.starts_with(&format!("invalid value for {option}: ")), "{msg}");
            assert!(msg.contains(range), "{extra:?}: {msg}");
        }
        // The bounds themselves are allowed.
        for extra in [
            &["--rate", "1"][..],
            &["--rate", "10000"],
            &["--laps", "1000"],
            &["--rotation-rate", "-3600"],
            &["--lever-arm-mm=-1000,0,1000"],
            &["--index-dwell", "0"],
        ] {
            let mut argv = vec!["--scenario", "square-walk"];
            argv.extend_from_slice(extra);
            assert!(parse(&argv).unwrap().resolve().is_ok(), "{extra:?}");
        }
    }

    #[test]
    fn the_sample_count_is_bounded_before_building_and_after() {
        let args = parse(&["--scenario", "square-walk", "--laps", "1000", "--rate", "10000"]).unwrap();
        let r = args.resolve().unwrap();
        let err = check_estimated_sample_count(&args, r.laps).unwrap_err();
        assert!(
            err.to_string().contains("more than the 10000000 allowed"),
            "{err}"
        );
        // Just over the cap: the estimate (with its margin) lets it pass, the exact
        // count of the built scenario refuses it.
        let sc = Scenario::square_walk_laps(20).build().unwrap();
        let rate = (1.01 * MAX_SAMPLES as f64 / sc.duration()).round().to_string();
        let args = parse(&["--scenario", "square-walk", "--laps", "20", "--rate", &rate]).unwrap();
        let r = args.resolve().unwrap();
        assert!(check_estimated_sample_count(&args, r.laps).is_ok());
        let built = args.builder(&r).build().unwrap();
        assert!(check_sample_count(&args, &built).is_err());
        let args = parse(&["--scenario", "square-walk", "--rate", "100"]).unwrap();
        let r = args.resolve().unwrap();
        let built = args.builder(&r).build().unwrap();
        assert_eq!(check_sample_count(&args, &built).unwrap(), built.sample_count());
    }

    #[test]
    fn staged_files_vanish_unless_committed() {
        let dir = std::env::temp_dir().join(format!("estim-staged-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        {
            let staged = Staged::new(&dir, &["a.csv", "b.csv"]);
            fs::write(staged.tmp(0), "partial").unwrap();
        }
        assert_eq!(
            fs::read_dir(&dir).unwrap().count(),
            0,
            "a dropped stage leaves nothing"
        );
        let staged = Staged::new(&dir, &["a.csv", "b.csv"]);
        fs::write(staged.tmp(0), "a").unwrap();
        fs::write(staged.tmp(1), "b").unwrap();
        staged.commit().unwrap();
        assert_eq!(fs::read_to_string(dir.join("a.csv")).unwrap(), "a");
        assert_eq!(fs::read_to_string(dir.join("b.csv")).unwrap(), "b");
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 2);
        fs::remove_dir_all(&dir).unwrap();
    }
}
