//! Accuracy of a horizontal track against truth, with the alignments stated.
//!
//! An inertial track starts at an arbitrary origin and heading, so before it is compared
//! with truth it is aligned — and how it is aligned decides what the figure means:
//!
//! - [`rmse_start_aligned`] (`rmse_m`) aligns **only the start**: the estimate is
//!   translated so its first sample sits on the truth's first sample, then rotated about
//!   that point by the least-squares angle over the samples up to the one at which the
//!   truth's cumulative horizontal path first reaches `fit_path_m` (2 m by convention).
//!   No scale and no reflection. Later heading drift and position error are all counted.
//! - [`rmse_rigid_fit`] (`rmse_fit_m`) applies the best 2-D rotation and translation over
//!   the whole track (the 2-D Kabsch / Procrustes solution without scale), which hides
//!   a constant heading offset and leaves the shape error.
//!
//! For two point sets a_i, b_i (relative to a common pivot), the angle minimising
//! Σ |R(θ) a_i − b_i|² is θ = atan2(Σ a_i × b_i, Σ a_i · b_i), with a × b = a_x b_y − a_y b_x
//! (the rotation of Umeyama 1991, IEEE TPAMI 13(4), specialised to two dimensions).
//!
//! Positions are horizontal `[north, east]` pairs in metres; an estimate and its truth
//! are given at the same instants, one pair per sample.

/// Horizontal position `[north, east]`, m.
pub type Horizontal = [f64; 2];

/// A track cannot be scored.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// The estimate and the truth have different numbers of samples.
    #[error("the estimate has {estimate} samples and the truth {truth}: they must be paired")]
    LengthMismatch {
        /// Estimate samples.
        estimate: usize,
        /// Truth samples.
        truth: usize,
    },
    /// There is nothing to score.
    #[error("the track is empty")]
    Empty,
    /// A position is NaN or infinite.
    #[error("the {which} position at sample {index} is not finite")]
    NonFinite {
        /// "estimate" or "truth".
        which: &'static str,
        /// Sample index.
        index: usize,
    },
    /// The fit distance is not a positive finite number.
    #[error("the fit path length must be positive and finite, got {0} m")]
    BadFitPath(f64),
}

/// The horizontal path length Σ |p_{k+1} − p_k|, m.
pub fn horizontal_path(track: &[Horizontal]) -> f64 {
    track.windows(2).map(|w| distance(w[0], w[1])).sum()
}

/// The distance between the first and the last sample, m — the closure error of a walk
/// that returns to its start.
pub fn closure_error(track: &[Horizontal]) -> Option<f64> {
    Some(distance(*track.first()?, *track.last()?))
}

/// A start-aligned comparison: the aligned estimate, its RMSE and end error.
#[derive(Debug, Clone, PartialEq)]
pub struct StartAligned {
    /// The estimate after the start alignment, one position per sample.
    pub aligned: Vec<Horizontal>,
    /// The rotation applied about the first sample, rad (positive turns north towards east).
    pub rotation_rad: f64,
    /// How many samples (from the first) the rotation was fitted over.
    pub fit_samples: usize,
    /// Horizontal RMSE over all samples, m.
    pub rmse_m: f64,
    /// Horizontal distance between the aligned estimate and the truth at the last sample, m.
    pub end_error_m: f64,
}

/// The start-aligned horizontal RMSE (`rmse_m`), see the [module](self) documentation.
///
/// The rotation is fitted over samples 0..=k, where k is the first sample at which the
/// truth's cumulative horizontal path reaches `fit_path_m`, or the last sample if it
/// never does. When every fitted estimate point coincides with the start the angle is
/// undetermined and no rotation is applied.
pub fn rmse_start_aligned(
    estimate: &[Horizontal],
    truth: &[Horizontal],
    fit_path_m: f64,
) -> Result<StartAligned, MetricsError> {
    check(estimate, truth)?;
    if !(fit_path_m.is_finite() && fit_path_m > 0.0) {
        return Err(MetricsError::BadFitPath(fit_path_m));
    }
    let mut walked = 0.0;
    let mut last = truth.len() - 1;
    for k in 1..truth.len() {
        walked += distance(truth[k - 1], truth[k]);
        if walked >= fit_path_m {
            last = k;
            break;
        }
    }
    let (e0, t0) = (estimate[0], truth[0]);
    let theta = fitted_angle(
        estimate[..=last]
            .iter()
            .zip(&truth[..=last])
            .map(|(e, t)| (sub(*e, e0), sub(*t, t0))),
    );
    let aligned: Vec<Horizontal> = estimate
        .iter()
        .map(|e| add(rotate(sub(*e, e0), theta), t0))
        .collect();
    let rmse_m = rms(&aligned, truth);
    let end_error_m = distance(aligned[aligned.len() - 1], truth[truth.len() - 1]);
    Ok(StartAligned {
        aligned,
        rotation_rad: theta,
        fit_samples: last + 1,
        rmse_m,
        end_error_m,
    })
}

/// The horizontal RMSE after the best 2-D rotation and translation over all samples
/// (`rmse_fit_m`), m.
pub fn rmse_rigid_fit(estimate: &[Horizontal], truth: &[Horizontal]) -> Result<f64, MetricsError> {
    check(estimate, truth)?;
    let ce = centroid(estimate);
    let ct = centroid(truth);
    let theta = fitted_angle(
        estimate
            .iter()
            .zip(truth)
            .map(|(e, t)| (sub(*e, ce), sub(*t, ct))),
    );
    let aligned: Vec<Horizontal> = estimate
        .iter()
        .map(|e| add(rotate(sub(*e, ce), theta), ct))
        .collect();
    Ok(rms(&aligned, truth))
}

fn check(estimate: &[Horizontal], truth: &[Horizontal]) -> Result<(), MetricsError> {
    if estimate.len() != truth.len() {
        return Err(MetricsError::LengthMismatch {
            estimate: estimate.len(),
            truth: truth.len(),
        });
    }
    if estimate.is_empty() {
        return Err(MetricsError::Empty);
    }
    for (which, track) in [("estimate", estimate), ("truth", truth)] {
        if let Some(index) = track.iter().position(|p| !(p[0].is_finite() && p[1].is_finite())) {
            return Err(MetricsError::NonFinite { which, index });
        }
    }
    Ok(())
}

/// θ = atan2(Σ a × b, Σ a · b): the rotation taking the a's onto the b's in least squares.
fn fitted_angle(pairs: impl Iterator<Item = (Horizontal, Horizontal)>) -> f64 {
    let (mut cross, mut dot) = (0.0, 0.0);
    for (a, b) in pairs {
        cross += a[0] * b[1] - a[1] * b[0];
        dot += a[0] * b[0] + a[1] * b[1];
    }
    if cross == 0.0 && dot == 0.0 {
        0.0
    } else {
        cross.atan2(dot)
    }
}

fn rotate(p: Horizontal, theta: f64) -> Horizontal {
    let (s, c) = theta.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1]]
}

fn sub(a: Horizontal, b: Horizontal) -> Horizontal {
    [a[0] - b[0], a[1] - b[1]]
}

fn add(a: Horizontal, b: Horizontal) -> Horizontal {
    [a[0] + b[0], a[1] + b[1]]
}

fn distance(a: Horizontal, b: Horizontal) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn centroid(track: &[Horizontal]) -> Horizontal {
    let n = track.len() as f64;
    let s = track.iter().fold([0.0, 0.0], |acc, p| add(acc, *p));
    [s[0] / n, s[1] / n]
}

fn rms(a: &[Horizontal], b: &[Horizontal]) -> f64 {
    let sum: f64 = a.iter().zip(b).map(|(p, q)| distance(*p, *q).powi(2)).sum();
    (sum / a.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// A 4 m × 3 m rectangle walked once, 10 cm steps.
    fn rectangle() -> Vec<Horizontal> {
        let corners = [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0], [0.0, 0.0]];
        let mut out = Vec::new();
        for w in corners.windows(2) {
            let n = (distance(w[0], w[1]) / 0.1).round() as usize;
            for i in 0..n {
                let f = i as f64 / n as f64;
                out.push([
                    w[0][0] + f * (w[1][0] - w[0][0]),
                    w[0][1] + f * (w[1][1] - w[0][1]),
                ]);
            }
        }
        out.push([0.0, 0.0]);
        out
    }

    fn moved(track: &[Horizontal], theta: f64, shift: Horizontal) -> Vec<Horizontal> {
        track.iter().map(|p| add(rotate(*p, theta), shift)).collect()
    }

    #[test]
    fn a_rotated_and_shifted_copy_scores_zero() {
        let truth = rectangle();
        let est = moved(&truth, 0.7, [12.0, -5.0]);
        let r = rmse_start_aligned(&est, &truth, 2.0).unwrap();
        assert!(r.rmse_m < 1e-12, "{}", r.rmse_m);
        assert!(r.end_error_m < 1e-12);
        assert_relative_eq!(r.rotation_rad, -0.7, epsilon = 1e-12);
        // 2 m of truth path at 0.1 m per sample: sample 20.
        assert_eq!(r.fit_samples, 21);
        assert!(rmse_rigid_fit(&est, &truth).unwrap() < 1e-12);
        assert_relative_eq!(horizontal_path(&truth), 14.0, epsilon = 1e-9);
        assert_relative_eq!(closure_error(&truth).unwrap(), 0.0);
    }

    #[test]
    fn a_heading_error_after_the_fit_window_is_counted_by_rmse_but_not_by_the_rigid_fit() {
        let truth = rectangle();
        // The estimate is exact for the first 2 m, then everything after sample 20 is
        // rotated by 5° about that sample.
        let pivot = truth[20];
        let est: Vec<Horizontal> = truth
            .iter()
            .enumerate()
            .map(|(i, p)| {
                if i <= 20 {
                    *p
                } else {
                    add(rotate(sub(*p, pivot), 5f64.to_radians()), pivot)
                }
            })
            .collect();
        let r = rmse_start_aligned(&est, &truth, 2.0).unwrap();
        assert_relative_eq!(r.rotation_rad, 0.0, epsilon = 1e-12);
        // Independent sum: |R(5°)d − d| = 2 sin(2.5°) |d| for each later sample.
        let chord = 2.0 * 2.5f64.to_radians().sin();
        let expected: f64 = truth[21..]
            .iter()
            .map(|p| (chord * distance(*p, pivot)).powi(2))
            .sum::<f64>();
        assert_relative_eq!(
            r.rmse_m,
            (expected / truth.len() as f64).sqrt(),
            max_relative = 1e-12
        );
        let fit = rmse_rigid_fit(&est, &truth).unwrap();
        assert!(
            fit < r.rmse_m,
            "the rigid fit takes out part of the error: {fit} vs {}",
            r.rmse_m
        );
    }

    #[test]
    fn a_constant_offset_after_the_start_is_the_rmse() {
        let truth = rectangle();
        // Scale 1.01: not removable by either alignment.
        let est: Vec<Horizontal> = truth.iter().map(|p| [p[0] * 1.01, p[1] * 1.01]).collect();
        let r = rmse_start_aligned(&est, &truth, 2.0).unwrap();
        let expected = (truth
            .iter()
            .map(|p| (0.01 * p[0].hypot(p[1])).powi(2))
            .sum::<f64>()
            / truth.len() as f64)
            .sqrt();
        assert_relative_eq!(r.rmse_m, expected, max_relative = 1e-9);
    }

    #[test]
    fn bad_tracks_are_errors() {
        let t = rectangle();
        assert_eq!(
            rmse_start_aligned(&t[..3], &t, 2.0).unwrap_err(),
            MetricsError::LengthMismatch {
                estimate: 3,
                truth: t.len()
            }
        );
        assert_eq!(rmse_rigid_fit(&[], &[]).unwrap_err(), MetricsError::Empty);
        let mut bad = t.clone();
        bad[7][1] = f64::NAN;
        assert_eq!(
            rmse_start_aligned(&bad, &t, 2.0).unwrap_err(),
            MetricsError::NonFinite {
                which: "estimate",
                index: 7
            }
        );
        assert_eq!(
            rmse_rigid_fit(&t, &bad).unwrap_err(),
            MetricsError::NonFinite {
                which: "truth",
                index: 7
            }
        );
        assert_eq!(
            rmse_start_aligned(&t, &t, 0.0).unwrap_err(),
            MetricsError::BadFitPath(0.0)
        );
        assert_eq!(closure_error(&[]), None);
    }

    #[test]
    fn a_still_track_needs_no_rotation() {
        let still = vec![[1.0, 2.0]; 5];
        let r = rmse_start_aligned(&still, &still, 2.0).unwrap();
        assert_eq!(r.rotation_rad, 0.0);
        assert_eq!(r.fit_samples, 5);
        assert_eq!(r.rmse_m, 0.0);
    }
}
