//! Zero-velocity (stance) detectors for a foot-mounted IMU, after Skog, Händel, Nilsson
//! and Rantakokko, "Zero-velocity detection — an algorithm evaluation", IEEE Trans.
//! Biomed. Eng. 57(11), 2657–2666, 2010 (below: *Skog 2010*), with the platform-rate
//! handling a rotating IMU needs (DESIGN §5).
//!
//! # The hypothesis test
//! Skog 2010 casts stance detection as a likelihood-ratio test over a window Ω_n of W
//! samples: the foot is still (H₀) when a test statistic T(z_n) falls *below* a
//! threshold γ. Each detector is one statistic (frames: body b, SI units; `f_k` the
//! specific force f_ib^b [m/s²] and `ω_k` the angular rate ω_ib^b [rad/s] of sample k;
//! `f̄` the window mean of f; g the local gravity magnitude [m/s²]; σ_a [m/s²] and
//! σ_g [rad/s] the accelerometer and gyro noise standard deviations the test assumes):
//!
//! | detector | statistic T | file |
//! | --- | --- | --- |
//! | SHOE / GLRT | `(1/W) Σ [ ‖f_k − g f̄/‖f̄‖‖²/σ_a² + ‖ω_k‖²/σ_g² ]` | [`shoe`] |
//! | ARE (angular-rate energy) | `(1/(σ_g² W)) Σ ‖ω_k‖²` | [`are`] |
//! | MV (acceleration moving variance) | `(1/(σ_a² W)) Σ ‖f_k − f̄‖²` | [`mv`] |
//! | MAG (acceleration magnitude) | `(1/(σ_a² W)) Σ (‖f_k‖ − g)²` | [`mag`] |
//!
//! These are Skog 2010's four detectors in the form of the authors' own reference code
//! (OpenShoe, `zero_velocity_detector.m`: `GLRT`, `ARE`, `MV`, `MAG`, each divided by
//! W). A statistic is a [`WindowStatistic`]: one method over a window of samples, no
//! state.
//!
//! # Streaming: [`SlidingDetector`] and its latency
//! [`SlidingDetector`] runs any [`WindowStatistic`] over a sliding window, one
//! [`ImuSample`] at a time ([`ZeroVelocityDetector::push`]). The decision for sample c
//! uses the window of W samples centred on it, `[c − L, c + R]` with `L = ⌊(W−1)/2⌋`,
//! `R = ⌊W/2⌋` (W = 3: one before, one after; W = 4: one before, two after). So the
//! decision for sample c comes out when sample c + R is pushed: the **latency is R =
//! ⌊W/2⌋ samples** ([`ZeroVelocityDetector::latency`]; 1 sample = 1.2 ms for W = 3 at
//! 820 Hz, 10 ms at 100 Hz). At the two ends of a stream the window is cut to the
//! samples that exist (the first decision uses samples 0…R; [`ZeroVelocityDetector::flush`]
//! decides the last R samples on their truncated windows), so every sample gets exactly
//! one decision, in order, and the statistic is always the mean over the samples
//! actually in the window ([`Decision::window_len`]).
//!
//! OpenShoe instead labels a sample stance when *any* full window containing it passes
//! (a dilation by W − 1 samples), and PyShoe evaluates non-overlapping blocks of W
//! samples ([`SlidingDetector::detect_blocks`] reproduces that). Both use the same
//! statistics.
//!
//! # A rotating IMU (DESIGN §5)
//! A platform turning the IMU at Ω about a body axis `a` puts `Ω a` into every gyro
//! sample, stance or not: at 36 °/s with σ_g = 0.1 °/s the SHOE gyro term alone is
//! (36/0.1)² ≈ 1.3·10⁵ per sample, so a plain SHOE or ARE never declares stance. The
//! detector is told about the platform explicitly ([`SlidingDetector::with_platform`],
//! [`SlidingDetector::with_estimated_rate`], [`SlidingDetector::with_compensation`]);
//! before any statistic sees a window it then
//!
//! - removes the platform rate from ω: a known or estimated rate Ω,
//!   `ω − Ω a` ([`estim_models::Platform::remove_rate`]); an unknown rate either as a
//!   nuisance parameter estimated per window, `ω − Ω̂ a` with `Ω̂` the window mean of
//!   `a·ω` (the default for an unknown rate), or by discarding the whole axial
//!   component, `ω_⊥ = ω − (a·ω) a` ([`estim_models::Platform::remove_platform_rate`];
//!   its norm is the rotation-invariant `‖ω_⊥‖` of
//!   [`estim_models::platform::InvariantStatistics`]);
//! - and re-expresses the window's specific forces in one body frame (the first
//!   sample's) by undoing the platform rotation between samples,
//!   `f_k ← Exp((θ_k − θ_ref) a) f_k`, so that the accelerometer terms (SHOE, MV) do not
//!   see gravity turning in the body frame.
//!
//! [`RateCompensation`] has the equations. Discarding the axial component also discards
//! any foot rotation about the axis — for the default body-y axis the foot's pitch,
//! the largest rate of a stride — so the gyro term then barely sees the swing; the
//! per-window estimate keeps the axial rate's variation and loses only one degree of
//! freedom. On the simulated 36 °/s walk the first agrees with the true stance labels
//! on about 86 % of the samples, the second on about 98 %, as well as a known rate
//! (`tests/simulator.rs`).
//!
//! # A threshold that follows the gait
//! [`AdaptiveShoe`] runs SHOE with a threshold set per sample from the statistic's
//! local minimum and maximum over a centred reference window (κ × the valley's floor,
//! capped at ρ × the swing's peak, clamped to [γ_min, γ_max]), so that one setting
//! serves walking, running and slow stepping ([`adaptive`] has the equations, the
//! latency and why).
//!
//! # Post-processing
//! [`StanceFilter`] is an optional, separate filter over the decisions: hysteresis
//! (stay in stance until the statistic exceeds a second, higher threshold), bridging
//! of short motion gaps and removal of short stances. It relabels samples — never
//! drops one — and reports each change ([`FilteredDetection::changes`]).

pub mod adaptive;
pub mod are;
pub mod filter;
pub mod mag;
pub mod mv;
pub mod shoe;
pub mod sliding;

use core::ops::Range;

use estim_sensors::{ImuLog, ImuSample};
use nalgebra::RealField;
use thiserror::Error;

pub use adaptive::{AdaptiveShoe, AdaptiveShoeParams};
pub use are::Are;
pub use filter::{ChangeReason, FilteredDetection, LabelChange, StanceFilter};
pub use mag::Mag;
pub use mv::Mv;
pub use shoe::Shoe;
pub use sliding::{RateCompensation, SlidingDetector};

/// Why a detector could not be configured or could not take a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum DetectorError {
    /// A parameter outside its domain (e.g. σ ≤ 0, a non-finite threshold).
    #[error("invalid detector parameter `{name}`: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A window of zero samples.
    #[error("the detector window must hold at least one sample")]
    ZeroWindow,
    /// A sample holds NaN or ±∞; `index` counts samples from the start of the stream
    /// (or of the slice, for the batch helpers), from 0. The detector is unchanged.
    #[error("sample {index} holds a non-finite value")]
    NonFiniteSample {
        /// Index of the offending sample.
        index: usize,
    },
    /// A sample's time is not strictly greater than its predecessor's. The detector is
    /// unchanged.
    #[error("sample {index}: time is not greater than the previous sample's")]
    NotIncreasing {
        /// Index of the offending sample.
        index: usize,
    },
    /// Two label sequences that should be sample-for-sample have different lengths.
    #[error("label sequences differ in length: {left} vs {right}")]
    LengthMismatch {
        /// Length of the first sequence.
        left: usize,
        /// Length of the second sequence.
        right: usize,
    },
}

/// `x` if it is finite and > 0.
pub(crate) fn positive<T: RealField + Copy>(x: T, name: &'static str) -> Result<T, DetectorError> {
    if x.is_finite() && x > T::zero() {
        Ok(x)
    } else {
        Err(DetectorError::InvalidParameter {
            name,
            reason: "must be finite and > 0",
        })
    }
}

/// A test statistic over one window of IMU samples (Skog 2010): small when the foot is
/// still. One required method; no state.
///
/// The samples passed in are already prepared by the runner ([`SlidingDetector`]): the
/// platform rate (if any) is removed from `omega_ib_b` and every `f_ib_b` is resolved in
/// one common body frame. `window` is never empty when a [`SlidingDetector`] calls it;
/// for an empty slice an implementation returns 0 (a mean over no terms).
///
/// # Example
/// A custom statistic — the largest gyro rate in the window, rad/s — runs in the same
/// streaming machinery as the built-in ones:
/// ```
/// use estim_aiding::detector::{SlidingDetector, WindowStatistic, ZeroVelocityDetector};
/// use estim_sensors::ImuSample;
/// use nalgebra::Vector3;
///
/// struct PeakRate;
/// impl WindowStatistic for PeakRate {
///     fn statistic(&self, window: &[ImuSample]) -> f64 {
///         window.iter().map(|s| s.omega_ib_b.norm()).fold(0.0, f64::max)
///     }
///     fn name(&self) -> &'static str {
///         "peak rate"
///     }
/// }
///
/// let mut det = SlidingDetector::new(PeakRate, 3, 0.05)?;
/// let still = |k: usize| ImuSample::new(k as f64 * 0.01, Vector3::zeros(), Vector3::new(0.0, 0.0, -9.81));
/// assert!(det.push(&still(0))?.is_none()); // latency: one sample for W = 3
/// let d = det.push(&still(1))?.ok_or("no decision")?;
/// assert_eq!(d.index, 0);
/// assert!(d.stance);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub trait WindowStatistic<T: RealField + Copy = f64> {
    /// The test statistic of `window` (dimensionless for the built-in detectors).
    fn statistic(&self, window: &[ImuSample<T>]) -> T;

    /// A short name for reports ("SHOE", "ARE", …).
    fn name(&self) -> &'static str;
}

/// One decision of a [`ZeroVelocityDetector`]: whether sample `index` is in stance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision<T: RealField + Copy = f64> {
    /// Index of the decided sample, counted from the first sample pushed (or since the
    /// last [`ZeroVelocityDetector::reset`] / [`ZeroVelocityDetector::flush`]), from 0.
    pub index: usize,
    /// Time of the decided sample \[s\].
    pub t: T,
    /// True when the test chose zero velocity: `statistic < threshold`.
    pub stance: bool,
    /// The test statistic of the window that decided this sample.
    pub statistic: T,
    /// How many samples that window held: W, or fewer at the ends of a stream.
    pub window_len: usize,
}

/// A streaming zero-velocity detector: push one sample at a time and receive the
/// decision for an earlier sample once its window is complete.
///
/// Decisions come out in sample order, exactly one per sample pushed: `push` returns
/// the decision for the sample [`latency`](Self::latency) samples back (or `None`
/// while the first window fills), and [`flush`](Self::flush) returns the remaining
/// ones at the end of the stream.
pub trait ZeroVelocityDetector<T: RealField + Copy = f64> {
    /// Takes the next sample. Returns the decision for sample `n − latency()` (n this
    /// sample's index) once it exists.
    ///
    /// # Errors
    /// [`DetectorError::NonFiniteSample`] or [`DetectorError::NotIncreasing`] naming the
    /// sample's index; the detector is then unchanged (the sample is not taken).
    fn push(&mut self, sample: &ImuSample<T>) -> Result<Option<Decision<T>>, DetectorError>;

    /// Ends the stream: the decisions for the samples still waiting for their window
    /// (at most [`latency`](Self::latency)), in order. The detector is reset afterwards.
    fn flush(&mut self) -> Vec<Decision<T>>;

    /// Samples between the newest sample pushed and the one decided by that push.
    fn latency(&self) -> usize;

    /// Forgets the stream (buffered samples, indices, integrated platform angle); the
    /// configuration is kept.
    fn reset(&mut self);

    /// The threshold γ: stance when the statistic is below it.
    fn threshold(&self) -> T;
}

/// Per-sample labels and statistics of a whole record ([`detect`], [`detect_log`],
/// [`SlidingDetector::detect_blocks`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Detection<T: RealField + Copy = f64> {
    /// One label per sample: true = stance.
    pub stance: Vec<bool>,
    /// The test statistic that decided each sample.
    pub statistic: Vec<T>,
    /// The threshold γ used.
    pub threshold: T,
}

impl<T: RealField + Copy> Detection<T> {
    /// Collects decisions (one per sample, in order, as a [`ZeroVelocityDetector`]
    /// produces them).
    pub fn from_decisions(decisions: &[Decision<T>], threshold: T) -> Self {
        Self {
            stance: decisions.iter().map(|d| d.stance).collect(),
            statistic: decisions.iter().map(|d| d.statistic).collect(),
            threshold,
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.stance.len()
    }

    /// True for a record of no sample.
    pub fn is_empty(&self) -> bool {
        self.stance.is_empty()
    }

    /// Fraction of samples labelled stance (0 for an empty record).
    pub fn stance_fraction(&self) -> f64 {
        stance_fraction(&self.stance)
    }

    /// The stance phases: maximal runs of stance samples, as index ranges.
    pub fn stance_phases(&self) -> Vec<Range<usize>> {
        stance_runs(&self.stance)
    }
}

/// Fraction of `true` labels (0 for an empty slice).
pub fn stance_fraction(labels: &[bool]) -> f64 {
    if labels.is_empty() {
        return 0.0;
    }
    labels.iter().filter(|&&s| s).count() as f64 / labels.len() as f64
}

/// Maximal runs of `true` in `labels`, as index ranges, in order.
pub fn stance_runs(labels: &[bool]) -> Vec<Range<usize>> {
    let mut runs = Vec::new();
    let mut start = None;
    for (k, &s) in labels.iter().enumerate() {
        match (s, start) {
            (true, None) => start = Some(k),
            (false, Some(a)) => {
                runs.push(a..k);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = start {
        runs.push(a..labels.len());
    }
    runs
}

/// Fraction of samples on which two label sequences agree.
///
/// # Errors
/// [`DetectorError::LengthMismatch`] unless both have the same length. Two empty
/// sequences agree fully (1).
pub fn agreement(a: &[bool], b: &[bool]) -> Result<f64, DetectorError> {
    if a.len() != b.len() {
        return Err(DetectorError::LengthMismatch {
            left: a.len(),
            right: b.len(),
        });
    }
    if a.is_empty() {
        return Ok(1.0);
    }
    Ok(a.iter().zip(b).filter(|(x, y)| x == y).count() as f64 / a.len() as f64)
}

/// Runs a detector over a slice of samples: resets it, pushes every sample, flushes,
/// and returns the per-sample labels and statistics — the same decisions the
/// streaming interface gives.
///
/// # Errors
/// The first [`DetectorError`] of [`ZeroVelocityDetector::push`] (its index is the
/// index in `samples`); the detector is reset in that case too.
pub fn detect<T, D>(detector: &mut D, samples: &[ImuSample<T>]) -> Result<Detection<T>, DetectorError>
where
    T: RealField + Copy,
    D: ZeroVelocityDetector<T> + ?Sized,
{
    detector.reset();
    let mut decisions = Vec::with_capacity(samples.len());
    for s in samples {
        match detector.push(s) {
            Ok(Some(d)) => decisions.push(d),
            Ok(None) => {}
            Err(e) => {
                detector.reset();
                return Err(e);
            }
        }
    }
    decisions.extend(detector.flush());
    Ok(Detection::from_decisions(&decisions, detector.threshold()))
}

/// [`detect`] over a whole [`ImuLog`].
///
/// # Errors
/// As [`detect`] (a log's samples are finite with increasing time, so only a detector
/// of its own that refuses samples can fail here).
pub fn detect_log<T, D>(detector: &mut D, log: &ImuLog<T>) -> Result<Detection<T>, DetectorError>
where
    T: RealField + Copy,
    D: ZeroVelocityDetector<T> + ?Sized,
{
    detect(detector, log.samples())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_fraction_and_agreement() {
        let l = [true, true, false, true, false, false, true];
        assert_eq!(stance_runs(&l), vec![0..2, 3..4, 6..7]);
        assert_eq!(stance_runs(&[]), Vec::<Range<usize>>::new());
        assert_eq!(stance_runs(&[false, false]), Vec::<Range<usize>>::new());
        assert!((stance_fraction(&l) - 4.0 / 7.0).abs() < 1e-15);
        assert_eq!(stance_fraction(&[]), 0.0);
        let m = [true, false, false, true, false, true, true];
        assert!((agreement(&l, &m).unwrap() - 5.0 / 7.0).abs() < 1e-15);
        assert_eq!(
            agreement(&l, &m[..3]),
            Err(DetectorError::LengthMismatch { left: 7, right: 3 })
        );
        assert_eq!(agreement(&[], &[]), Ok(1.0));
    }

    #[test]
    fn positive_rejects_zero_negative_and_non_finite() {
        assert_eq!(positive(0.5, "x"), Ok(0.5));
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                positive(bad, "x"),
                Err(DetectorError::InvalidParameter { name: "x", .. })
            ));
        }
    }
}
