//! Time-stamp checks shared by every reader that has time stamps: strict monotonicity,
//! duplicate handling (error, or the opt-in repair) and gap detection.

use core::cmp::Ordering;

use super::error::{Location, LogError};
use super::{Gap, MergedRun, ReadOptions, Repair};

/// One record of a time-stamped file before it becomes a sample: its record number (text
/// line, or 1-based MAT row), time \[s\], numeric payload and boolean labels.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Row {
    pub record: u64,
    pub t: f64,
    pub values: Vec<f64>,
    pub flags: Vec<bool>,
}

/// What the timeline check did.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct TimelineSummary {
    pub dropped: Vec<u64>,
    pub merged: Vec<MergedRun>,
    pub gaps: Vec<Gap>,
    pub gap_threshold_s: Option<f64>,
}

/// Checks and (if asked) repairs the time line.
///
/// - t_k < t_{k−1}: always [`LogError::NonMonotonic`].
/// - t_k = t_{k−1}: [`LogError::DuplicateTimestamp`] under [`Repair::Strict`]; under
///   [`Repair::DropDuplicateTimestamps`] a row identical (time, values and labels) to one
///   already kept at that time is dropped, and distinct rows sharing a time are merged
///   into one: values averaged, labels AND-ed (stance only where all rows say stance).
/// - Gaps: intervals longer than `gap_factor` × median interval are reported; longer than
///   `max_gap_s` (if set) are an error.
pub(crate) fn check(
    rows: Vec<Row>,
    opts: &ReadOptions,
    locate: &dyn Fn(u64) -> Location,
    file: &Location,
) -> Result<(Vec<Row>, TimelineSummary), LogError> {
    if !(opts.gap_factor.is_finite() && opts.gap_factor >= 1.0) {
        return Err(LogError::InvalidArgument {
            location: file.clone(),
            message: format!("gap_factor must be finite and >= 1, got {}", opts.gap_factor),
        });
    }
    if let Some(limit) = opts.max_gap_s {
        if !(limit.is_finite() && limit > 0.0) {
            return Err(LogError::InvalidArgument {
                location: file.clone(),
                message: format!("max_gap_s must be finite and > 0, got {limit}"),
            });
        }
    }
    let mut summary = TimelineSummary::default();
    // Compacted in place: rows[..kept] is the output so far (a group of rows sharing a
    // time stamp becomes at most as many rows), so no second copy of the rows is held.
    let mut rows = rows;
    let n = rows.len();
    let mut kept = 0usize;
    let mut i = 0usize;
    while i < n {
        let Some(t0) = rows.get(i).map(|r| r.t) else { break };
        let mut j = i + 1;
        while rows.get(j).is_some_and(|r| r.t == t0) {
            j += 1;
        }
        if j > i + 1 && opts.repair == Repair::Strict {
            let record = rows.get(i + 1).map_or(0, |r| r.record);
            return Err(LogError::DuplicateTimestamp {
                location: locate(record),
                t: t0,
            });
        }
        if let Some(next) = rows.get(j) {
            // Times are finite: `<` or `>` (equal rows belong to the group).
            if next.t < t0 {
                return Err(LogError::NonMonotonic {
                    location: locate(next.record),
                    t: next.t,
                    t_prev: t0,
                });
            }
        }
        let group = rows.get(i..j).unwrap_or(&[]);
        let merged = if group.len() == 1 {
            None
        } else {
            Some(merge(group, &mut summary))
        };
        match merged {
            Some(row) => {
                if let Some(slot) = rows.get_mut(kept) {
                    *slot = row;
                }
            }
            None => rows.swap(kept, i),
        }
        kept += 1;
        i = j;
    }
    rows.truncate(kept);
    find_gaps(&rows, opts, locate, &mut summary)?;
    Ok((rows, summary))
}

/// The bit pattern a row is compared by for exact duplicates (−0 and 0 alike).
fn key(row: &Row) -> (Vec<u64>, Vec<bool>) {
    (
        row.values.iter().map(|x| (x + 0.0).to_bits()).collect(),
        row.flags.clone(),
    )
}

/// One row for a group of rows sharing a time stamp: rows identical to an earlier one
/// are listed as dropped; the distinct ones are merged (values averaged, labels AND-ed).
fn merge(group: &[Row], summary: &mut TimelineSummary) -> Row {
    let mut seen = std::collections::HashSet::new();
    let mut distinct: Vec<&Row> = Vec::new();
    for row in group {
        if seen.insert(key(row)) {
            distinct.push(row);
        } else {
            summary.dropped.push(row.record);
        }
    }
    let Some(first) = distinct.first().copied() else {
        return group.first().cloned().unwrap_or(Row {
            record: 0,
            t: 0.0,
            values: Vec::new(),
            flags: Vec::new(),
        });
    };
    if distinct.len() == 1 {
        return first.clone();
    }
    let mut merged = first.clone();
    for (k, v) in merged.values.iter_mut().enumerate() {
        *v = mean(distinct.iter().map(|r| r.values.get(k).copied().unwrap_or(0.0)));
    }
    for (k, f) in merged.flags.iter_mut().enumerate() {
        *f = distinct.iter().all(|r| r.flags.get(k).copied().unwrap_or(false));
    }
    summary.merged.push(MergedRun {
        t: first.t,
        records: distinct.iter().map(|r| r.record).collect(),
    });
    merged
}

/// The mean of finite values, finite itself: Σ xᵢ/n cannot overflow (each term is at
/// most max/n), and the result is kept inside [min, max], where the mean lies, against
/// rounding at the edge of the range.
fn mean(values: impl Iterator<Item = f64> + Clone) -> f64 {
    let n = values.clone().count().max(1) as f64;
    let (lo, hi) = values
        .clone()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(x), hi.max(x))
        });
    let m = values.map(|x| x / n).sum::<f64>();
    if lo <= hi {
        m.clamp(lo, hi)
    } else {
        m
    }
}

fn find_gaps(
    rows: &[Row],
    opts: &ReadOptions,
    locate: &dyn Fn(u64) -> Location,
    summary: &mut TimelineSummary,
) -> Result<(), LogError> {
    let pairs: Vec<(&Row, &Row)> = rows
        .windows(2)
        .filter_map(|w| match w {
            [a, b] => Some((a, b)),
            _ => None,
        })
        .collect();
    let mut sorted: Vec<f64> = pairs.iter().map(|(a, b)| b.t - a.t).collect();
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap_or(Ordering::Equal));
    let n = sorted.len();
    let median = match (sorted.get(n / 2), n % 2) {
        (Some(&hi), 1) => hi,
        (Some(&hi), _) => 0.5 * (hi + sorted.get(n / 2 - 1).copied().unwrap_or(hi)),
        (None, _) => return Ok(()),
    };
    let threshold = opts.gap_factor * median;
    summary.gap_threshold_s = Some(threshold);
    for (k, (a, b)) in pairs.iter().enumerate() {
        let dt = b.t - a.t;
        if !dt.is_finite() {
            return Err(LogError::InvalidValue {
                location: locate(b.record),
                field: "time".to_string(),
                message: format!(
                    "the interval from the previous sample's {} s to {} s overflows",
                    a.t, b.t
                ),
            });
        }
        if let Some(limit) = opts.max_gap_s {
            if dt > limit {
                return Err(LogError::Gap {
                    location: locate(b.record),
                    dt,
                    limit,
                });
            }
        }
        if dt > threshold {
            summary.gaps.push(Gap {
                record: b.record,
                index: k + 1,
                t_before: a.t,
                t_after: b.t,
                dt,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn row(record: u64, t: f64, v: f64, flag: bool) -> Row {
        Row {
            record,
            t,
            values: vec![v],
            flags: vec![flag],
        }
    }

    fn locate(r: u64) -> Location {
        Location::line(Path::new("f.csv"), r, None)
    }

    fn run(rows: Vec<Row>, repair: Repair) -> Result<(Vec<Row>, TimelineSummary), LogError> {
        let opts = ReadOptions {
            repair,
            ..ReadOptions::default()
        };
        check(rows, &opts, &locate, &Location::file(Path::new("f.csv")))
    }

    #[test]
    fn strict_rejects_duplicates_and_always_rejects_reversal() {
        let dup = vec![
            row(2, 0.0, 1.0, true),
            row(3, 0.01, 2.0, true),
            row(4, 0.01, 2.0, true),
        ];
        match run(dup.clone(), Repair::Strict) {
            Err(LogError::DuplicateTimestamp { location, .. }) => assert_eq!(location.line_number(), Some(4)),
            other => panic!("{other:?}"),
        }
        let rev = vec![
            row(2, 0.0, 1.0, true),
            row(3, 0.02, 2.0, true),
            row(4, 0.01, 2.0, true),
        ];
        for repair in [Repair::Strict, Repair::DropDuplicateTimestamps] {
            match run(rev.clone(), repair) {
                Err(LogError::NonMonotonic { location, t, t_prev }) => {
                    assert_eq!(location.line_number(), Some(4));
                    assert_eq!((t, t_prev), (0.01, 0.02));
                }
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn repair_drops_identical_and_averages_conflicting_rows() {
        let rows = vec![
            row(2, 0.00, 1.0, true),
            row(3, 0.00, 1.0, true), // identical: dropped
            row(4, 0.01, 2.0, true),
            row(5, 0.01, 4.0, false), // conflicting: merged with line 4
            row(6, 0.01, 2.0, true),  // identical to line 4: dropped
            row(7, 0.02, 5.0, true),
        ];
        let (out, s) = run(rows, Repair::DropDuplicateTimestamps).unwrap();
        assert_eq!(out.len(), 3);
        assert_eq!(s.dropped, vec![3, 6]);
        assert_eq!(
            s.merged,
            vec![MergedRun {
                t: 0.01,
                records: vec![4, 5]
            }]
        );
        assert_eq!(out[1].values, vec![3.0]);
        assert_eq!(out[1].flags, vec![false]);
        assert_eq!(out[1].record, 4);
    }

    #[test]
    fn gaps_are_reported_and_optionally_fatal() {
        let ts = [0.0, 0.01, 0.02, 0.03, 0.06, 0.07];
        let rows: Vec<Row> = ts
            .iter()
            .enumerate()
            .map(|(i, &t)| row(i as u64 + 1, t, 0.0, false))
            .collect();
        let (_, s) = run(rows.clone(), Repair::Strict).unwrap();
        assert_eq!(s.gaps.len(), 1);
        assert_eq!(s.gaps[0].record, 5);
        assert_eq!(s.gaps[0].index, 4);
        assert!((s.gaps[0].dt - 0.03).abs() < 1e-12);
        assert!((s.gap_threshold_s.unwrap() - 0.02).abs() < 1e-12);
        let opts = ReadOptions {
            max_gap_s: Some(0.025),
            ..ReadOptions::default()
        };
        let r = check(rows, &opts, &locate, &Location::file(Path::new("f.csv")));
        assert!(matches!(r, Err(LogError::Gap { ref location, .. }) if location.line_number() == Some(5)));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

        /// Repair never loses a row silently: every input record is kept, listed as
        /// dropped, or listed in a merged run; the output time line increases strictly.
        #[test]
        fn repair_accounts_for_every_row(
            steps in proptest::collection::vec((0u8..3, 0u8..2, proptest::bool::ANY), 1..60),
        ) {
            let mut t = 0.0;
            let rows: Vec<Row> = steps
                .iter()
                .enumerate()
                .map(|(i, &(dt, v, f))| {
                    t += f64::from(dt) * 0.01;
                    row(i as u64 + 1, t, f64::from(v), f)
                })
                .collect();
            let (out, s) = run(rows.clone(), Repair::DropDuplicateTimestamps).unwrap();
            for w in out.windows(2) {
                proptest::prop_assert!(w[1].t > w[0].t);
            }
            let mut seen: Vec<u64> = out.iter().map(|r| r.record).collect();
            seen.extend(&s.dropped);
            for m in &s.merged {
                seen.extend(m.records.iter().skip(1));
            }
            seen.sort_unstable();
            let all: Vec<u64> = rows.iter().map(|r| r.record).collect();
            proptest::prop_assert_eq!(seen, all);
            // Strict mode accepts exactly the inputs without equal neighbours.
            let has_dup = rows.windows(2).any(|w| w[1].t == w[0].t);
            proptest::prop_assert_eq!(run(rows, Repair::Strict).is_err(), has_dup);
        }
    }

    #[test]
    fn invalid_options_are_an_error() {
        let opts = ReadOptions {
            gap_factor: f64::NAN,
            ..ReadOptions::default()
        };
        let r = check(vec![], &opts, &locate, &Location::file(Path::new("f.csv")));
        assert!(matches!(r, Err(LogError::InvalidArgument { .. })));
    }
}
