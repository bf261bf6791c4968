//! `estim trial merge DIR…`: one report from the per-seed results of several output
//! folders (the same settings, disjoint seeds), e.g. a sweep split across machines.
//!
//! The merged report is built exactly as a single run's is (from `results/seed-N.json`
//! and the series of the lowest seed found), so merging `0..25` and `25..50` gives the
//! rows of one run over `0..50` (the wall-clock fields aside: run times are measured).

use std::collections::BTreeMap;
use std::fs;
use std::path::PathBuf;

use clap::Args;

use super::super::CliError;
use super::report::{self, Provenance};
use super::{
    read_json, SeedResults, SeedSeries, TrialError, TrialSettings, RESULTS_DIR, SERIES_DIR, SETTINGS_FILE,
};

/// Options of `estim trial merge`.
#[derive(Debug, Clone, Args)]
pub struct MergeArgs {
    /// Output folders of `estim trial` runs.
    #[arg(value_name = "DIR", required = true, num_args = 1..)]
    pub dirs: Vec<PathBuf>,
    /// Where the merged report goes (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Skip the figures.
    #[arg(long)]
    pub no_plots: bool,
    /// Print the summary JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// No summary line.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The settings, per-seed results and the lowest seed's series of `dirs`.
///
/// # Errors
/// [`TrialError::Merge`] for differing settings or a seed found twice;
/// [`TrialError::Read`] for unreadable files.
pub fn collect(
    dirs: &[PathBuf],
) -> Result<(TrialSettings, Vec<SeedResults>, Option<SeedSeries>), TrialError> {
    let mut settings: Option<TrialSettings> = None;
    let mut results: BTreeMap<u64, SeedResults> = BTreeMap::new();
    let mut series: Option<SeedSeries> = None;
    for dir in dirs {
        let s: TrialSettings = read_json(&dir.join(SETTINGS_FILE))?;
        match &settings {
            Some(first) if *first != s => {
                return Err(TrialError::Merge(format!(
                    "{} was run with other settings than {}",
                    dir.display(),
                    dirs[0].display()
                )))
            }
            Some(_) => {}
            None => settings = Some(s),
        }
        let entries = fs::read_dir(dir.join(RESULTS_DIR)).map_err(|e| TrialError::Read {
            path: dir.join(RESULTS_DIR),
            reason: e.to_string(),
        })?;
        let mut paths: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        paths.sort();
        for p in paths {
            let r: SeedResults = read_json(&p)?;
            if results.contains_key(&r.seed) {
                return Err(TrialError::Merge(format!(
                    "seed {} appears twice (again in {})",
                    r.seed,
                    p.display()
                )));
            }
            results.insert(r.seed, r);
        }
        if let Ok(entries) = fs::read_dir(dir.join(SERIES_DIR)) {
            for p in entries.filter_map(|e| e.ok().map(|e| e.path())) {
                if p.extension().is_some_and(|x| x == "json") {
                    let s: SeedSeries = read_json(&p)?;
                    if series.as_ref().is_none_or(|b| s.seed < b.seed) {
                        series = Some(s);
                    }
                }
            }
        }
    }
    let settings = settings.ok_or_else(|| TrialError::Merge("no folders given".into()))?;
    if results.is_empty() {
        return Err(TrialError::Merge("no per-seed results found".into()));
    }
    Ok((settings, results.into_values().collect(), series))
}

/// Runs `estim trial merge`.
///
/// # Errors
/// As [`collect`]; unwritable output.
pub fn run(args: &MergeArgs) -> Result<(), CliError> {
    let (settings, results, series) = collect(&args.dirs)?;
    fs::create_dir_all(&args.out).map_err(|source| CliError::CreateDir {
        path: args.out.clone(),
        source,
    })?;
    super::write_json(&args.out.join(SETTINGS_FILE), &settings)?;
    let command: Vec<String> = std::env::args_os()
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    report::write_all(
        &args.out,
        &settings,
        &results,
        series.as_ref(),
        &Provenance {
            command: command.join(" "),
            wall_s: None,
            sources: args.dirs.iter().map(|d| d.display().to_string()).collect(),
        },
        !args.no_plots,
        args.json,
        args.quiet,
    )
}
