//! The streaming runner: any [`WindowStatistic`] over a centred sliding window, with the
//! platform-rate compensation of a rotating IMU as an explicit configuration
//! ([module documentation](super) for the window alignment, latency and equations).

use estim_core::lie::exp_so3;
use estim_models::{Platform, PlatformRate};
use estim_sensors::ImuSample;
use nalgebra::{RealField, Vector3};

use super::{positive, Decision, Detection, DetectorError, Shoe, WindowStatistic, ZeroVelocityDetector};

/// How the detector treats a rotating IMU platform turning about the unit body axis `a`
/// (DESIGN §5).
///
/// Before a statistic sees a window, the runner (1) removes the platform rate from each
/// ω_ib^b and (2) resolves the window's specific forces in the body frame of its first
/// sample, `f_k ← Exp((θ_k − θ_ref) a) f_k`, θ the platform angle (unless switched off
/// with [`SlidingDetector::with_specific_force_derotation`]). With estim-models' platform
/// convention `C_b^n = C_f^n Exp(θ a)`, a still foot has `f^b(t_k) = Exp(−(θ_k − θ_ref) a)
/// f^b(t_ref)`, so the rotation undoes the platform's turn exactly when the rate is
/// right. The three ways of getting the rate:
///
/// | variant | rate removed from ω | platform angle θ_k − θ_ref |
/// | --- | --- | --- |
/// | [`Rate`](Self::Rate) (known or estimated Ω) | `ω − Ω a` ([`Platform::remove_rate`]) | trapezoid of Ω over the sample times |
/// | [`RemoveAxial`](Self::RemoveAxial) (unknown) | `ω_⊥ = ω − (a·ω) a` ([`Platform::remove_platform_rate`], unknown rate) | trapezoid of the measured `a·ω` |
/// | [`WindowMean`](Self::WindowMean) (unknown) | `ω − Ω̂ a`, `Ω̂ = (1/W) Σ a·ω_k` | `Ω̂ (t_k − t_ref)` |
///
/// [`WindowMean`](Self::WindowMean) treats the unknown rate as one more nuisance
/// parameter of Skog 2010's GLRT, as the SHOE accelerometer term treats the gravity
/// direction: under H₀ the gyros read `Ω a` plus noise with Ω unknown and constant over
/// the window, whose maximum-likelihood estimate is the window mean of the axial rate;
/// the gyro term then keeps the axial rate's *variation* (the foot's pitch in swing,
/// for the default body-y axis) and loses only one degree of freedom per window.
/// [`RemoveAxial`](Self::RemoveAxial) discards the axial rate altogether (the
/// rotation-invariant `‖ω_⊥‖` of [`estim_models::platform::InvariantStatistics`]), so a
/// foot pitching in swing looks still to the gyro term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RateCompensation<T: RealField + Copy> {
    /// No platform: ω as measured, no rotation of f.
    None,
    /// A known (commanded) or externally estimated rate Ω about the platform's axis
    /// (e.g. the platform-rate state of `estim_models::augmented::PlatformModel`);
    /// update an estimate with [`SlidingDetector::set_rate_estimate`].
    Rate {
        /// The platform (its axis is used).
        platform: Platform<T>,
        /// The rate Ω, rad/s.
        rate: T,
    },
    /// Unknown rate: the whole axial component is removed.
    RemoveAxial {
        /// The platform (its axis is used).
        platform: Platform<T>,
    },
    /// Unknown rate, estimated per window as the mean axial rate.
    WindowMean {
        /// The platform (its axis is used).
        platform: Platform<T>,
    },
}

impl<T: RealField + Copy> RateCompensation<T> {
    /// The compensation for `platform`: [`Rate`](Self::Rate) for a
    /// [`PlatformRate::Known`] rate, [`WindowMean`](Self::WindowMean) for an unknown one.
    pub fn for_platform(platform: Platform<T>) -> Self {
        match platform.rate() {
            PlatformRate::Known(rate) => Self::Rate { platform, rate },
            PlatformRate::Unknown => Self::WindowMean { platform },
        }
    }

    /// The platform, if any.
    pub fn platform(&self) -> Option<&Platform<T>> {
        match self {
            Self::None => None,
            Self::Rate { platform, .. } | Self::RemoveAxial { platform } | Self::WindowMean { platform } => {
                Some(platform)
            }
        }
    }

    /// The per-sample rate about the axis, rad/s: Ω, or the measured `a·ω`.
    fn sample_rate(&self, omega_ib_b: &Vector3<T>) -> T {
        match self {
            Self::None => T::zero(),
            Self::Rate { rate, .. } => *rate,
            Self::RemoveAxial { platform } | Self::WindowMean { platform } => platform.axial_rate(omega_ib_b),
        }
    }

    fn check(&self) -> Result<(), DetectorError> {
        match self {
            Self::Rate { rate, .. } => check_rate(*rate),
            _ => Ok(()),
        }
    }
}

/// One buffered sample: the raw sample, its rate about the platform axis
/// ([`RateCompensation::sample_rate`]) and the platform angle integrated from those
/// rates (0 without a platform).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Prepared<T: RealField + Copy> {
    sample: ImuSample<T>,
    theta: T,
    axial_rate: T,
}

/// The buffered samples, oldest first, always contiguous: a vector whose first `head`
/// entries are spent. A push onto a full vector first moves the live samples (at most a
/// window's worth) to its front, so the buffer allocates nothing once it has reached
/// its capacity.
#[derive(Debug, Clone)]
struct WindowBuffer<T: RealField + Copy> {
    items: Vec<Prepared<T>>,
    head: usize,
}

impl<T: RealField + Copy> WindowBuffer<T> {
    /// An empty buffer for windows of `window` samples (room for two windows).
    fn for_window(window: usize) -> Self {
        Self {
            items: Vec::with_capacity(2 * window + 1),
            head: 0,
        }
    }

    fn len(&self) -> usize {
        self.items.len() - self.head
    }

    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn as_slice(&self) -> &[Prepared<T>] {
        &self.items[self.head..]
    }

    fn get(&self, i: usize) -> Option<&Prepared<T>> {
        self.as_slice().get(i)
    }

    fn push_back(&mut self, p: Prepared<T>) {
        if self.items.len() == self.items.capacity() && self.head > 0 {
            self.items.drain(..self.head);
            self.head = 0;
        }
        self.items.push(p);
    }

    fn pop_front(&mut self) {
        if self.head < self.items.len() {
            self.head += 1;
        }
    }

    fn clear(&mut self) {
        self.items.clear();
        self.head = 0;
    }
}

/// A [`WindowStatistic`] run over a centred sliding window of W samples, one sample at
/// a time ([`ZeroVelocityDetector`]); stance when the statistic is below γ.
///
/// Latency ⌊W/2⌋ samples; edge windows truncated; one decision per sample
/// ([module documentation](super)). Each push costs O(W) (the window is re-evaluated;
/// with a platform, W small rotations of f) and allocates nothing after the first
/// window.
///
/// # Example
/// OpenShoe's detector, and the same on a platform spinning about body y at an
/// unknown rate:
/// ```
/// use estim_aiding::detector::{detect, SlidingDetector};
/// use estim_models::{Platform, PlatformRate};
/// use estim_sensors::ImuSample;
/// use nalgebra::Vector3;
///
/// let rate = 36f64.to_radians();
/// let spinning_still: Vec<ImuSample> = (0..10)
///     .map(|k| {
///         let t = k as f64 / 100.0;
///         let (s, c) = (rate * t).sin_cos();
///         // Gravity turning about body y in the body frame, gyro reading the platform rate.
///         ImuSample::new(t, Vector3::new(0.0, rate, 0.0), Vector3::new(9.817 * s, 0.0, -9.817 * c))
///     })
///     .collect();
/// let mut plain = SlidingDetector::openshoe();
/// assert!(detect(&mut plain, &spinning_still)?.stance.iter().all(|&s| !s));
/// let platform = Platform::new(Vector3::y(), PlatformRate::Unknown)?;
/// let mut aware = SlidingDetector::openshoe().with_platform(platform);
/// assert!(detect(&mut aware, &spinning_still)?.stance.iter().all(|&s| s));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct SlidingDetector<S, T: RealField + Copy = f64> {
    statistic: S,
    window: usize,
    threshold: T,
    compensation: RateCompensation<T>,
    derotate: bool,
    buffer: WindowBuffer<T>,
    scratch: Vec<ImuSample<T>>,
    /// Samples taken so far (the next sample's index).
    pushed: usize,
    /// Samples decided so far (the next decision's index).
    decided: usize,
    /// The last sample taken (for the time check and the platform angle).
    previous: Option<Prepared<T>>,
}

impl<T: RealField + Copy> SlidingDetector<Shoe<T>, T> {
    /// OpenShoe's detector for its sample data (`settings.m`): SHOE with
    /// [`Shoe::openshoe`] (σ_a = 0.01 m/s², σ_g = 0.1 °/s, g = 9.8173 m/s²), W = 3,
    /// γ = 5000. Also DESIGN §6's detector defaults.
    pub fn openshoe() -> Self {
        Self::from_parts(Shoe::openshoe(), 3, nalgebra::convert(5000.0))
    }
}

impl<S, T: RealField + Copy> SlidingDetector<S, T> {
    /// A detector running `statistic` over `window` samples with threshold γ, no
    /// platform.
    ///
    /// # Errors
    /// [`DetectorError::ZeroWindow`] for `window = 0`;
    /// [`DetectorError::InvalidParameter`] (`threshold`) unless γ is finite and > 0.
    pub fn new(statistic: S, window: usize, threshold: T) -> Result<Self, DetectorError> {
        if window == 0 {
            return Err(DetectorError::ZeroWindow);
        }
        let threshold = positive(threshold, "threshold")?;
        Ok(Self::from_parts(statistic, window, threshold))
    }

    fn from_parts(statistic: S, window: usize, threshold: T) -> Self {
        Self {
            statistic,
            window,
            threshold,
            compensation: RateCompensation::None,
            derotate: true,
            buffer: WindowBuffer::for_window(window),
            scratch: Vec::with_capacity(window),
            pushed: 0,
            decided: 0,
            previous: None,
        }
    }

    /// The same detector on a rotating platform, compensated as
    /// [`RateCompensation::for_platform`]: a known rate is subtracted, an unknown one is
    /// estimated per window ([`RateCompensation::WindowMean`]). Resets the stream.
    pub fn with_platform(self, platform: Platform<T>) -> Self {
        let mut det = self;
        det.compensation = RateCompensation::for_platform(platform);
        det.reset_stream();
        det
    }

    /// The same detector with an explicit platform-rate compensation. Resets the stream.
    ///
    /// # Errors
    /// [`DetectorError::InvalidParameter`] (`rate estimate`) for a non-finite
    /// [`RateCompensation::Rate`].
    pub fn with_compensation(mut self, compensation: RateCompensation<T>) -> Result<Self, DetectorError> {
        compensation.check()?;
        self.compensation = compensation;
        self.reset_stream();
        Ok(self)
    }

    /// The same detector on a rotating platform whose rate Ω̂ (rad/s) is estimated
    /// elsewhere ([`RateCompensation::Rate`]); update it with
    /// [`set_rate_estimate`](Self::set_rate_estimate). Resets the stream.
    ///
    /// # Errors
    /// [`DetectorError::InvalidParameter`] (`rate estimate`) for a non-finite rate.
    pub fn with_estimated_rate(self, platform: Platform<T>, rate: T) -> Result<Self, DetectorError> {
        self.with_compensation(RateCompensation::Rate { platform, rate })
    }

    /// A new platform-rate estimate Ω̂ (rad/s), applied to the samples pushed from now
    /// on (buffered samples keep the rate they were taken with).
    ///
    /// # Errors
    /// [`DetectorError::InvalidParameter`] (`rate estimate`) for a non-finite rate or a
    /// detector without a [`RateCompensation::Rate`]; nothing changes then.
    pub fn set_rate_estimate(&mut self, new_rate: T) -> Result<(), DetectorError> {
        check_rate(new_rate)?;
        match &mut self.compensation {
            RateCompensation::Rate { rate, .. } => {
                *rate = new_rate;
                Ok(())
            }
            _ => Err(DetectorError::InvalidParameter {
                name: "rate estimate",
                reason: "the detector is not configured with a known or estimated platform rate",
            }),
        }
    }

    /// Whether to resolve a window's specific forces in one body frame on a platform
    /// (default on; it has no effect without a platform). Off, the accelerometer terms
    /// see gravity turn by Ω·Δt between samples. Resets the stream.
    pub fn with_specific_force_derotation(mut self, on: bool) -> Self {
        self.derotate = on;
        self.reset_stream();
        self
    }

    /// The statistic.
    pub fn statistic(&self) -> &S {
        &self.statistic
    }

    /// The window length W, samples.
    pub fn window(&self) -> usize {
        self.window
    }

    /// The platform-rate compensation in force.
    pub fn compensation(&self) -> &RateCompensation<T> {
        &self.compensation
    }

    /// Samples before the decided one in its window, L = ⌊(W−1)/2⌋.
    fn before(&self) -> usize {
        (self.window - 1) / 2
    }

    /// Samples after the decided one in its window, R = ⌊W/2⌋ (the latency).
    fn after(&self) -> usize {
        self.window / 2
    }

    fn reset_stream(&mut self) {
        self.buffer.clear();
        self.scratch.clear();
        self.pushed = 0;
        self.decided = 0;
        self.previous = None;
    }

    /// Validates and compensates one sample, given the previous one; changes nothing.
    fn prepare(
        &self,
        index: usize,
        sample: &ImuSample<T>,
        previous: Option<&Prepared<T>>,
    ) -> Result<Prepared<T>, DetectorError> {
        if !sample.is_finite() {
            return Err(DetectorError::NonFiniteSample { index });
        }
        if let Some(p) = previous {
            if sample.t <= p.sample.t {
                return Err(DetectorError::NotIncreasing { index });
            }
        }
        let axial_rate = self.compensation.sample_rate(&sample.omega_ib_b);
        let theta = match previous {
            Some(p) => {
                let half: T = nalgebra::convert(0.5);
                wrap_angle(p.theta + (p.axial_rate + axial_rate) * half * (sample.t - p.sample.t))
            }
            None => T::zero(),
        };
        Ok(Prepared {
            sample: *sample,
            theta,
            axial_rate,
        })
    }

    /// Fills `scratch` with `window` compensated for the platform and resolved in the
    /// body frame of its first sample ([`RateCompensation`]).
    fn fill_scratch(
        scratch: &mut Vec<ImuSample<T>>,
        window: &[Prepared<T>],
        compensation: &RateCompensation<T>,
        derotate: bool,
    ) {
        scratch.clear();
        let (Some(platform), Some(first)) = (compensation.platform(), window.first()) else {
            scratch.extend(window.iter().map(|p| p.sample));
            return;
        };
        let a = platform.axis_b();
        let window_mean = match compensation {
            RateCompensation::WindowMean { .. } => {
                let n: T = nalgebra::convert(window.len() as f64);
                Some(window.iter().fold(T::zero(), |acc, p| acc + p.axial_rate) / n)
            }
            _ => None,
        };
        for p in window {
            let mut s = p.sample;
            let (rate, dtheta) = match window_mean {
                Some(mean) => (mean, mean * (p.sample.t - first.sample.t)),
                None => (p.axial_rate, wrap_angle(p.theta - first.theta)),
            };
            s.omega_ib_b = platform.remove_rate(&p.sample.omega_ib_b, rate);
            // No turn at the window's first sample (Exp(0) = I, the same numbers).
            if derotate && dtheta != T::zero() {
                s.f_ib_b = exp_so3(&(a * dtheta)).transform_vector(&s.f_ib_b);
            }
            scratch.push(s);
        }
    }
}

impl<S: WindowStatistic<T>, T: RealField + Copy> SlidingDetector<S, T> {
    /// Decides sample `c` on its window cut to the buffered samples up to `last`, and
    /// drops the samples no later window needs.
    fn decide(&mut self, c: usize, last: usize) -> Option<Decision<T>> {
        let first_buffered = self.pushed.checked_sub(self.buffer.len())?;
        let lo = c.saturating_sub(self.before()).max(first_buffered) - first_buffered;
        let hi = last.checked_sub(first_buffered)?;
        let t = self.buffer.get(c.checked_sub(first_buffered)?)?.sample.t;
        let window = self.buffer.as_slice().get(lo..=hi)?;
        Self::fill_scratch(&mut self.scratch, window, &self.compensation, self.derotate);
        let statistic = self.statistic.statistic(&self.scratch);
        let window_len = self.scratch.len();
        self.decided = c + 1;
        let keep_from = self.decided.saturating_sub(self.before());
        while self.pushed - self.buffer.len() < keep_from && !self.buffer.is_empty() {
            self.buffer.pop_front();
        }
        Some(Decision {
            index: c,
            t,
            stance: statistic < self.threshold,
            statistic,
            window_len,
        })
    }

    /// PyShoe's evaluation (`ins_tools/EKF.py`, `SHOE`/`ARED`/`AMVD`): non-overlapping
    /// blocks of W samples starting at sample 0, each block's statistic deciding all of
    /// its samples — with this detector's statistic, threshold and platform
    /// compensation. A trailing partial block (N mod W samples) is evaluated on the
    /// samples it has (PyShoe leaves their statistic at 0, so labels them stance).
    /// Resets the stream before and after.
    ///
    /// # Errors
    /// [`DetectorError::NonFiniteSample`] or [`DetectorError::NotIncreasing`] naming the
    /// index in `samples`.
    pub fn detect_blocks(&mut self, samples: &[ImuSample<T>]) -> Result<Detection<T>, DetectorError> {
        self.reset_stream();
        let mut prepared: Vec<Prepared<T>> = Vec::with_capacity(samples.len());
        for (index, s) in samples.iter().enumerate() {
            let p = self.prepare(index, s, prepared.last())?;
            prepared.push(p);
        }
        let mut detection = Detection {
            stance: Vec::with_capacity(samples.len()),
            statistic: Vec::with_capacity(samples.len()),
            threshold: self.threshold,
        };
        for block in prepared.chunks(self.window) {
            Self::fill_scratch(&mut self.scratch, block, &self.compensation, self.derotate);
            let statistic = self.statistic.statistic(&self.scratch);
            let stance = statistic < self.threshold;
            for _ in block {
                detection.stance.push(stance);
                detection.statistic.push(statistic);
            }
        }
        self.reset_stream();
        Ok(detection)
    }
}

impl<S: WindowStatistic<T>, T: RealField + Copy> ZeroVelocityDetector<T> for SlidingDetector<S, T> {
    fn push(&mut self, sample: &ImuSample<T>) -> Result<Option<Decision<T>>, DetectorError> {
        let index = self.pushed;
        let prepared = self.prepare(index, sample, self.previous.as_ref())?;
        self.buffer.push_back(prepared);
        self.previous = Some(prepared);
        self.pushed += 1;
        if index < self.after() {
            return Ok(None);
        }
        Ok(self.decide(index - self.after(), index))
    }

    fn flush(&mut self) -> Vec<Decision<T>> {
        let mut out = Vec::with_capacity(self.pushed - self.decided);
        if let Some(last) = self.pushed.checked_sub(1) {
            for c in self.decided..self.pushed {
                if let Some(d) = self.decide(c, last) {
                    out.push(d);
                }
            }
        }
        self.reset_stream();
        out
    }

    fn latency(&self) -> usize {
        self.after()
    }

    fn reset(&mut self) {
        self.reset_stream();
    }

    fn threshold(&self) -> T {
        self.threshold
    }
}

fn check_rate<T: RealField + Copy>(rate: T) -> Result<(), DetectorError> {
    if rate.is_finite() {
        Ok(())
    } else {
        Err(DetectorError::InvalidParameter {
            name: "rate estimate",
            reason: "must be finite",
        })
    }
}

/// θ wrapped to [−π, π] (keeps the integrated platform angle precise over long runs; a
/// rotation by a wrapped angle is the same rotation).
fn wrap_angle<T: RealField + Copy>(theta: T) -> T {
    // Inside (−π, π) the reduction subtracts 2π · 0 (the same number), so it is skipped.
    if theta.abs() < T::pi() {
        return theta;
    }
    let two_pi = T::two_pi();
    theta - two_pi * (theta / two_pi).round()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::{detect, Are, Mag, Mv};
    use approx::assert_relative_eq;

    fn still(k: usize) -> ImuSample {
        ImuSample::new(k as f64 * 0.01, Vector3::zeros(), Vector3::new(0.0, 0.0, -9.8))
    }

    /// A record whose statistic is known per sample: ω_x = k·1e-3 rad/s on sample k.
    fn ramp(n: usize) -> Vec<ImuSample> {
        (0..n)
            .map(|k| ImuSample {
                omega_ib_b: Vector3::new(k as f64 * 1e-3, 0.0, 0.0),
                ..still(k)
            })
            .collect()
    }

    /// The buffer holds the live samples in order, contiguous, without growing: a
    /// window's worth pushed and popped many times over.
    #[test]
    fn the_window_buffer_stays_ordered_and_within_its_capacity() {
        for window in 1..=5 {
            let mut buffer = WindowBuffer::for_window(window);
            let capacity = buffer.items.capacity();
            let mut expected = std::collections::VecDeque::new();
            for k in 0..200usize {
                let p = Prepared {
                    sample: still(k),
                    theta: k as f64,
                    axial_rate: 0.0,
                };
                buffer.push_back(p);
                expected.push_back(p);
                while expected.len() > window {
                    buffer.pop_front();
                    expected.pop_front();
                }
                assert_eq!(buffer.len(), expected.len());
                assert!(
                    buffer.as_slice().iter().eq(expected.iter()),
                    "window {window}, sample {k}"
                );
                assert_eq!(buffer.get(0), expected.front());
            }
            assert_eq!(buffer.items.capacity(), capacity, "window {window}");
            buffer.clear();
            assert!(buffer.is_empty());
            buffer.pop_front();
            assert!(buffer.is_empty());
        }
    }

    #[test]
    fn windows_are_centred_and_cut_at_the_ends() {
        let are = Are::new(1e-3).unwrap();
        for w in 1..=6 {
            let mut det = SlidingDetector::new(are, w, 1e9).unwrap();
            assert_eq!(det.latency(), w / 2);
            let samples = ramp(9);
            let d = detect(&mut det, &samples).unwrap();
            assert_eq!(d.len(), 9);
            let (l, r) = ((w - 1) / 2, w / 2);
            for c in 0..9usize {
                let lo = c.saturating_sub(l);
                let hi = (c + r).min(8);
                let energy: f64 = (lo..=hi).map(|k| (k as f64).powi(2)).sum();
                assert_relative_eq!(
                    d.statistic[c],
                    energy / (hi - lo + 1) as f64,
                    max_relative = 1e-12,
                    epsilon = 1e-12
                );
            }
        }
    }

    #[test]
    fn streaming_emits_one_decision_per_sample_in_order() {
        let mut det = Shoe::new(0.01, 1e-3, 9.8).unwrap().detector(5, 50.0).unwrap();
        let samples = ramp(12);
        let mut out = Vec::new();
        for (k, s) in samples.iter().enumerate() {
            let d = det.push(s).unwrap();
            assert_eq!(d.is_some(), k >= 2, "sample {k}");
            if let Some(d) = d {
                assert_eq!(d.index, k - 2);
                assert_relative_eq!(d.t, samples[k - 2].t);
                out.push(d);
            }
        }
        let tail = det.flush();
        assert_eq!(tail.len(), 2);
        out.extend(tail);
        let idx: Vec<usize> = out.iter().map(|d| d.index).collect();
        assert_eq!(idx, (0..12).collect::<Vec<_>>());
        let lens: Vec<usize> = out.iter().map(|d| d.window_len).collect();
        assert_eq!(lens, vec![3, 4, 5, 5, 5, 5, 5, 5, 5, 5, 4, 3]);
        // Flushing reset the stream: indices start again at 0.
        assert!(det.push(&samples[0]).unwrap().is_none());
        det.push(&samples[1]).unwrap();
        assert_eq!(det.push(&samples[2]).unwrap().map(|d| d.index), Some(0));
        // Statistic below γ ⇔ stance.
        for d in &out {
            assert_eq!(d.stance, d.statistic < 50.0);
        }
        assert!(out.iter().any(|d| d.stance) && out.iter().any(|d| !d.stance));
    }

    #[test]
    fn bad_samples_are_refused_by_index_and_leave_the_detector_unchanged() {
        let mut det = SlidingDetector::openshoe();
        det.push(&still(0)).unwrap();
        let mut bad = still(1);
        bad.f_ib_b.y = f64::NAN;
        assert_eq!(det.push(&bad), Err(DetectorError::NonFiniteSample { index: 1 }));
        let mut bad = still(1);
        bad.t = f64::INFINITY;
        assert_eq!(det.push(&bad), Err(DetectorError::NonFiniteSample { index: 1 }));
        assert_eq!(
            det.push(&still(0)),
            Err(DetectorError::NotIncreasing { index: 1 })
        );
        let d = det.push(&still(1)).unwrap().unwrap();
        assert_eq!(d.index, 0);
        assert_eq!(d.window_len, 2);
        let mut samples = ramp(5);
        samples[3].omega_ib_b.z = f64::NEG_INFINITY;
        assert_eq!(
            detect(&mut det, &samples),
            Err(DetectorError::NonFiniteSample { index: 3 })
        );
        assert_eq!(
            det.detect_blocks(&samples),
            Err(DetectorError::NonFiniteSample { index: 3 })
        );
        samples[3] = samples[2];
        assert_eq!(
            det.detect_blocks(&samples),
            Err(DetectorError::NotIncreasing { index: 3 })
        );
    }

    #[test]
    fn configuration_errors() {
        let mv = Mv::new(0.01).unwrap();
        assert_eq!(
            SlidingDetector::new(mv, 0, 1.0).err(),
            Some(DetectorError::ZeroWindow)
        );
        for bad in [0.0, -5.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                SlidingDetector::new(mv, 3, bad),
                Err(DetectorError::InvalidParameter {
                    name: "threshold",
                    ..
                })
            ));
        }
        let p = Platform::default();
        let det = SlidingDetector::new(mv, 3, 1.0).unwrap();
        assert!(matches!(
            det.clone().with_estimated_rate(p, f64::NAN),
            Err(DetectorError::InvalidParameter {
                name: "rate estimate",
                ..
            })
        ));
        let mut plain = det.clone();
        assert!(plain.set_rate_estimate(0.5).is_err());
        let mut est = det.clone().with_estimated_rate(p, 0.1).unwrap();
        assert!(est.set_rate_estimate(f64::INFINITY).is_err());
        est.set_rate_estimate(0.5).unwrap();
        assert_eq!(
            *est.compensation(),
            RateCompensation::Rate {
                platform: p,
                rate: 0.5
            }
        );
        assert!(det
            .clone()
            .with_compensation(RateCompensation::Rate {
                platform: p,
                rate: f64::NAN
            })
            .is_err());
        let mut axial = det
            .clone()
            .with_compensation(RateCompensation::RemoveAxial { platform: p })
            .unwrap();
        assert!(axial.set_rate_estimate(0.5).is_err());
        // with_platform: known → Rate, unknown → WindowMean.
        let known = Platform::new(Vector3::x(), PlatformRate::Known(0.25)).unwrap();
        assert_eq!(
            *det.clone().with_platform(known).compensation(),
            RateCompensation::Rate {
                platform: known,
                rate: 0.25
            }
        );
        assert_eq!(
            *det.with_platform(p).compensation(),
            RateCompensation::WindowMean { platform: p }
        );
    }

    /// A still IMU on a platform turning at `rate` about `axis`, gyro bias `b_g`.
    fn spinning(rate: f64, axis: Vector3<f64>, b_g: Vector3<f64>, n: usize, dt: f64) -> Vec<ImuSample> {
        let a = axis.normalize();
        let f0 = Vector3::new(0.0, 0.0, -9.8);
        (0..n)
            .map(|k| {
                let t = k as f64 * dt;
                // C_b^f = Exp(θ a): f^b = Exp(−θ a) f^f.
                let f = exp_so3(&(a * (-rate * t))).transform_vector(&f0);
                ImuSample::new(t, a * rate + b_g, f)
            })
            .collect()
    }

    #[test]
    fn platform_compensation_restores_the_still_statistic() {
        let axis = Vector3::new(0.2, 1.0, -0.1);
        let rate = 90f64.to_radians();
        let b_g = Vector3::new(1e-4, -2e-4, 3e-4);
        let samples = spinning(rate, axis, b_g, 40, 0.01);
        let shoe = Shoe::new(0.01, 1e-3, 9.8).unwrap();
        let mut plain = shoe.detector(5, 100.0).unwrap();
        let d = detect(&mut plain, &samples).unwrap();
        assert!(d.statistic.iter().all(|&t| t > 1e5), "gyro term ≈ (Ω/σ_g)²");
        let known = Platform::new(axis, PlatformRate::Known(rate)).unwrap();
        let unknown = Platform::new(axis, PlatformRate::Unknown).unwrap();
        for (compensation, b_eff) in [
            (RateCompensation::for_platform(known), b_g),
            (
                RateCompensation::RemoveAxial { platform: unknown },
                unknown.perpendicular(&b_g),
            ),
            (
                RateCompensation::WindowMean { platform: unknown },
                unknown.perpendicular(&b_g),
            ),
        ] {
            let mut det = shoe
                .detector(5, 100.0)
                .unwrap()
                .with_compensation(compensation)
                .unwrap();
            let d = detect(&mut det, &samples).unwrap();
            // Gyro term ‖b‖²/σ_g²; accel term ~0 (gravity de-rotated; the axial bias
            // turns it by ≤ 3e-4 rad/s · 0.04 s).
            let gyro = b_eff.norm_squared() / 1e-6;
            for &t in &d.statistic {
                assert_relative_eq!(t, gyro, epsilon = 1e-3);
            }
            assert!(d.stance.iter().all(|&s| s));
        }
        // An estimated rate off by 1 °/s leaves (1/0.057)² in the gyro term, and a
        // turning gravity in the accelerometer term.
        let mut est = shoe
            .detector(5, 100.0)
            .unwrap()
            .with_estimated_rate(unknown, rate + 1f64.to_radians())
            .unwrap();
        let d = detect(&mut est, &samples).unwrap();
        assert!(d.statistic.iter().all(|&t| t > 250.0));
        est.set_rate_estimate(rate).unwrap();
        let d = detect(&mut est, &samples).unwrap();
        assert!(d.stance.iter().all(|&s| s));
    }

    #[test]
    fn derotation_removes_the_turning_gravity_from_the_accel_terms() {
        // 180 °/s at 100 Hz: gravity turns 1.8° a sample, 7.2° over a window of 5.
        let rate = 180f64.to_radians();
        let samples = spinning(rate, Vector3::y(), Vector3::zeros(), 30, 0.01);
        let p = Platform::new(Vector3::y(), PlatformRate::Unknown).unwrap();
        let mv = Mv::new(0.01).unwrap();
        let mut on = mv.detector(5, 10.0).unwrap().with_platform(p);
        let mut off = mv
            .detector(5, 10.0)
            .unwrap()
            .with_platform(p)
            .with_specific_force_derotation(false);
        let d_on = detect(&mut on, &samples).unwrap();
        let d_off = detect(&mut off, &samples).unwrap();
        for (&a, &b) in d_on.statistic.iter().zip(&d_off.statistic).skip(2).take(26) {
            assert!(a < 1e-12, "de-rotated: {a}");
            assert!(b > 1e3, "not de-rotated: {b}");
        }
        // MAG does not care.
        let mag = Mag::new(0.01, 9.8).unwrap();
        let d = detect(&mut mag.detector(3, 1.0).unwrap(), &samples).unwrap();
        assert!(d.statistic.iter().all(|&t| t < 1e-12));
    }

    #[test]
    fn long_runs_keep_the_platform_angle_wrapped() {
        assert_relative_eq!(
            wrap_angle(7.0),
            7.0 - 2.0 * core::f64::consts::PI,
            epsilon = 1e-15
        );
        assert_relative_eq!(wrap_angle(-0.5), -0.5);
        // 10 minutes at 36 °/s (60 turns), 100 Hz: still exactly stance at the end.
        let rate = 36f64.to_radians();
        let p = Platform::new(Vector3::y(), PlatformRate::Known(rate)).unwrap();
        let mut det = Mv::new(0.01).unwrap().detector(3, 1e-6).unwrap().with_platform(p);
        let f0 = Vector3::new(0.0, 0.0, -9.8);
        let mut last = None;
        for k in 0..60_000 {
            let t = k as f64 * 0.01;
            let f = exp_so3(&(Vector3::y() * (-rate * t))).transform_vector(&f0);
            if let Some(d) = det.push(&ImuSample::new(t, Vector3::y() * rate, f)).unwrap() {
                last = Some(d);
            }
        }
        assert!(last.unwrap().stance);
    }

    #[test]
    fn blocks_reproduce_pyshoe_block_labels() {
        let samples = ramp(13);
        let are = Are::new(1e-3).unwrap();
        let mut det = are.detector(5, 30.0).unwrap();
        let d = det.detect_blocks(&samples).unwrap();
        assert_eq!(d.len(), 13);
        let block = |ks: core::ops::Range<usize>| {
            let n = ks.len() as f64;
            ks.map(|k| (k as f64).powi(2)).sum::<f64>() / n
        };
        for (range, value) in [
            (0..5, block(0..5)),
            (5..10, block(5..10)),
            (10..13, block(10..13)),
        ] {
            for k in range {
                assert_relative_eq!(d.statistic[k], value, max_relative = 1e-12, epsilon = 1e-12);
                assert_eq!(d.stance[k], value < 30.0);
            }
        }
        assert!(d.stance[0] && !d.stance[12]);
    }
}
