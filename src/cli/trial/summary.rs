//! Monte-Carlo summaries of `estim trial`: one row per configuration and filter,
//! medians and 95th percentiles over the seeds, and the across-run NEES test.
//!
//! Percentiles are nearest-rank (the ⌈p·n⌉-th smallest value); the median of an even
//! count is the mean of the two middle values. A convergence time that was never
//! reached counts as +∞: a percentile that lands on one is `null`.

use std::collections::BTreeMap;

use estim::core::consistency::MonteCarloNees;
use serde::{Deserialize, Serialize};

use super::process::{RunResult, TrialConfig};

/// The NEES test's confidence.
pub const NEES_PROBABILITY: f64 = 0.95;

/// Nearest-rank percentile `p` ∈ (0, 1] of `v` (`None` entries are +∞; `None` if the
/// percentile is one of them or `v` is empty).
pub fn percentile(v: &[Option<f64>], p: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s: Vec<f64> = v.iter().map(|x| x.unwrap_or(f64::INFINITY)).collect();
    s.sort_by(f64::total_cmp);
    let rank = ((p * s.len() as f64).ceil() as usize).clamp(1, s.len());
    let x = s[rank - 1];
    x.is_finite().then_some(x)
}

/// The median (mean of the two middle values for an even count; `None` entries are
/// +∞, and a median touching one is `None`).
pub fn median(v: &[Option<f64>]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s: Vec<f64> = v.iter().map(|x| x.unwrap_or(f64::INFINITY)).collect();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    let m = if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    };
    m.is_finite().then_some(m)
}

fn some(v: impl Iterator<Item = f64>) -> Vec<Option<f64>> {
    v.map(Some).collect()
}

/// Median and 95th percentile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Median.
    pub median: Option<f64>,
    /// 95th percentile.
    pub p95: Option<f64>,
}

impl Spread {
    fn of(v: &[Option<f64>]) -> Self {
        Self {
            median: median(v),
            p95: percentile(v, 0.95),
        }
    }
}

/// One row of the summary: a configuration and a filter over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Robustness variant (empty for the main comparison).
    pub variant: String,
    /// Configuration name.
    pub config: String,
    /// Engine name.
    pub filter: String,
    /// Number of seeds.
    pub seeds: usize,
    /// Median time until |b̂_gz − b_gz| stays below 0.05 °/s, s.
    pub zgyro_t005_s_median: Option<f64>,
    /// Its 95th percentile, s (`null`: more than 5 % of seeds never reach it).
    pub zgyro_t005_s_p95: Option<f64>,
    /// Fraction of seeds that reach 0.05 °/s and stay there.
    pub zgyro_t005_reached: f64,
    /// Median time for 0.01 °/s, s.
    pub zgyro_t001_s_median: Option<f64>,
    /// Its 95th percentile, s.
    pub zgyro_t001_s_p95: Option<f64>,
    /// Fraction of seeds reaching 0.01 °/s.
    pub zgyro_t001_reached: f64,
    /// Median |b̂_gz − b_gz| at the end, °/s.
    pub zgyro_err_end_dps_median: Option<f64>,
    /// Its 95th percentile.
    pub zgyro_err_end_dps_p95: Option<f64>,
    /// Median of the final z-gyro-bias σ over its prior σ.
    pub zgyro_sigma_ratio_median: Option<f64>,
    /// |b̂_g − b_g| at the end per axis (x, y, z), °/s.
    pub gyro_err_end_dps: [Spread; 3],
    /// |b̂_a − b_a| at the end per axis, m/s².
    pub accel_err_end: [Spread; 3],
    /// Largest |b̂_a − b_a| after the first 60 s per axis, m/s².
    pub accel_err_max_after_60s: [Spread; 3],
    /// |heading error| at the end, deg.
    pub heading_err_end_deg: Spread,
    /// Median heading drift, deg per 10 min.
    pub heading_drift_deg_per_10min_median: Option<f64>,
    /// Its 95th percentile.
    pub heading_drift_deg_per_10min_p95: Option<f64>,
    /// End position error, m.
    pub end_error_m: Spread,
    /// Median end position error, % of distance.
    pub end_error_pct_median: Option<f64>,
    /// Its 95th percentile.
    pub end_error_pct_p95: Option<f64>,
    /// Largest horizontal error over the walk, m.
    pub max_error_m: Spread,
    /// Mean over seeds of the per-run time-averaged NEES of attitude and gyro bias
    /// (6 dof).
    pub nees_mean: f64,
    /// Lower end of its 95 % band (Student-t across runs; `null` with one seed).
    pub nees_lo: Option<f64>,
    /// Upper end.
    pub nees_hi: Option<f64>,
    /// Degrees of freedom of that NEES.
    pub nees_dof: usize,
    /// Whether the mean is inside the band (`null` with one seed).
    pub nees_consistent: Option<bool>,
    /// The same test per block: gyro bias (3), attitude (3), horizontal position (2),
    /// accelerometer bias (3).
    pub nees_blocks: Vec<NeesBlock>,
    /// Median wall-clock time per run, s.
    pub runtime_s_median: Option<f64>,
    /// Median walk duration, s.
    pub duration_s: Option<f64>,
    /// Median distance walked, m.
    pub distance_m: Option<f64>,
}

/// The across-run NEES test of one block.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NeesBlock {
    /// Block name.
    pub block: String,
    /// Degrees of freedom.
    pub dof: usize,
    /// Mean of the run averages.
    pub mean: f64,
    /// Band, lower.
    pub lo: Option<f64>,
    /// Band, upper.
    pub hi: Option<f64>,
    /// Inside the band.
    pub consistent: Option<bool>,
}

fn nees_block(name: &str, dof: usize, values: &[f64]) -> NeesBlock {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let mean = finite.iter().sum::<f64>() / finite.len().max(1) as f64;
    let mut mc = MonteCarloNees::new(dof);
    for v in &finite {
        // One value per run: the run's time average (all the t-test uses).
        let _ = mc.add_run(&[*v]);
    }
    let report = mc.report(NEES_PROBABILITY).ok();
    NeesBlock {
        block: name.to_string(),
        dof,
        mean,
        lo: report.as_ref().map(|r| r.overall_bounds.lower),
        hi: report.as_ref().map(|r| r.overall_bounds.upper),
        consistent: report.as_ref().map(|r| r.overall_consistent()),
    }
}

/// The row of `runs` (one configuration and filter).
pub fn row(variant: &str, config: &str, filter: &str, runs: &[&RunResult]) -> Row {
    let abs = |f: &dyn Fn(&RunResult) -> f64| some(runs.iter().map(|r| f(r).abs()));
    let times = |i: usize| -> Vec<Option<f64>> {
        runs.iter()
            .map(|r| if i == 0 { r.zgyro_t005_s } else { r.zgyro_t001_s })
            .collect()
    };
    let reached =
        |i: usize| times(i).iter().filter(|t| t.is_some()).count() as f64 / runs.len().max(1) as f64;
    let axis = |f: &dyn Fn(&RunResult, usize) -> f64| [0, 1, 2].map(|i| Spread::of(&abs(&|r| f(r, i))));
    let zerr = abs(&|r| r.gyro_err_end_dps[2]);
    let drift = abs(&|r| r.heading_drift_deg_per_10min);
    let pct = abs(&|r| r.end_error_pct);
    let blocks = vec![
        nees_block(
            "attitude+gyro bias",
            6,
            &runs.iter().map(|r| r.nees.att_bg).collect::<Vec<_>>(),
        ),
        nees_block(
            "gyro bias",
            3,
            &runs.iter().map(|r| r.nees.bg).collect::<Vec<_>>(),
        ),
        nees_block(
            "attitude",
            3,
            &runs.iter().map(|r| r.nees.att).collect::<Vec<_>>(),
        ),
        nees_block(
            "horizontal position",
            2,
            &runs.iter().map(|r| r.nees.pos_h).collect::<Vec<_>>(),
        ),
        nees_block(
            "accel bias",
            3,
            &runs.iter().map(|r| r.nees.ba).collect::<Vec<_>>(),
        ),
    ];
    let head = blocks[0].clone();
    Row {
        variant: variant.to_string(),
        config: config.to_string(),
        filter: filter.to_string(),
        seeds: runs.len(),
        zgyro_t005_s_median: median(&times(0)),
        zgyro_t005_s_p95: percentile(&times(0), 0.95),
        zgyro_t005_reached: reached(0),
        zgyro_t001_s_median: median(&times(1)),
        zgyro_t001_s_p95: percentile(&times(1), 0.95),
        zgyro_t001_reached: reached(1),
        zgyro_err_end_dps_median: median(&zerr),
        zgyro_err_end_dps_p95: percentile(&zerr, 0.95),
        zgyro_sigma_ratio_median: median(&abs(&|r| r.gyro_sigma_end_dps[2] / r.gyro_sigma_prior_dps)),
        gyro_err_end_dps: axis(&|r, i| r.gyro_err_end_dps[i]),
        accel_err_end: axis(&|r, i| r.accel_err_end[i]),
        accel_err_max_after_60s: axis(&|r, i| r.accel_err_max_after_60s[i]),
        heading_err_end_deg: Spread::of(&abs(&|r| r.heading_err_end_deg)),
        heading_drift_deg_per_10min_median: median(&drift),
        heading_drift_deg_per_10min_p95: percentile(&drift, 0.95),
        end_error_m: Spread::of(&abs(&|r| r.end_error_m)),
        end_error_pct_median: median(&pct),
        end_error_pct_p95: percentile(&pct, 0.95),
        max_error_m: Spread::of(&abs(&|r| r.max_error_m)),
        nees_mean: head.mean,
        nees_lo: head.lo,
        nees_hi: head.hi,
        nees_dof: head.dof,
        nees_consistent: head.consistent,
        nees_blocks: blocks,
        runtime_s_median: median(&abs(&|r| r.runtime_s)),
        duration_s: median(&abs(&|r| r.duration_s)),
        distance_m: median(&abs(&|r| r.distance_m)),
    }
}

/// The rows of every (variant, configuration, filter) in `runs`, in a fixed order:
/// variant (the main comparison first), configuration, filter (`ekf`, `iekf`, `ukf`).
pub fn rows(runs: &[RunResult]) -> Vec<Row> {
    let order = |f: &str| match f {
        "ekf" => 0,
        "iekf" => 1,
        "ukf" => 2,
        _ => 3,
    };
    type Key = (String, TrialConfig, usize, String);
    let mut groups: BTreeMap<Key, Vec<&RunResult>> = BTreeMap::new();
    for r in runs {
        groups
            .entry((r.variant.clone(), r.config, order(&r.filter), r.filter.clone()))
            .or_default()
            .push(r);
    }
    groups
        .iter()
        .map(|((variant, c, _, f), v)| {
            let mut v = v.clone();
            v.sort_by_key(|r| r.seed);
            row(variant, c.name(), f, &v)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank_and_never_is_infinite() {
        let v: Vec<Option<f64>> = (1..=20).map(|i| Some(i as f64)).collect();
        assert_eq!(percentile(&v, 0.95), Some(19.0));
        assert_eq!(median(&v), Some(10.5));
        let mut w = v.clone();
        w[3] = None;
        assert_eq!(percentile(&w, 0.95), Some(20.0));
        w[4] = None;
        assert_eq!(percentile(&w, 0.95), None);
        assert_eq!(median(&[Some(1.0), None, Some(3.0)]), Some(3.0));
        assert_eq!(median(&[]), None);
        assert_eq!(percentile(&[Some(2.0)], 0.95), Some(2.0));
    }
}
