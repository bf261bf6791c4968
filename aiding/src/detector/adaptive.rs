//! An adaptive zero-velocity detector: SHOE with a threshold that follows the gait.
//!
//! # Why
//! One fixed threshold γ cannot serve normal and fast gait (DESIGN §7): in running the
//! foot rolls over its stance instead of resting, so the SHOE statistic's valley at
//! each stance sits 10–100× higher than in walking. A γ low enough to reject the swing
//! edges of a walk misses those valleys, and one high enough to catch them cuts walking
//! strides short and, in slow shuffling, declares stance while the foot still moves.
//! Measured on the PyShoe VICON trials (OpenShoe's σ, W = 3): walking needs γ ≳ 2·10⁴,
//! the fast-gait trial γ ≳ 2·10⁵, a trial of slow stepping γ ≲ 3·10³.
//!
//! # The test
//! Frames and units as in [`super`]: body frame b, SI. Let `T_k` be the SHOE statistic
//! ([`Shoe`], Skog 2010) of the centred window of W samples around sample k
//! (dimensionless). The reference window of sample c is the `2A + 1` statistics
//! `R_c = {T_k : |k − c| ≤ A}` (cut at the ends of the stream), with A samples the
//! *reach* (`A = round(reach · f_s)`, reach in s, f_s the sample rate in Hz). Then
//!
//! `floor_c = min R_c`, `peak_c = max R_c`,
//!
//! `γ_c = clamp( min(κ · floor_c, ρ · peak_c), γ_min, γ_max )`,
//!
//! and sample c is stance when `T_c < γ_c`.
//!
//! - **κ · floor** (κ ≥ 1, dimensionless): the stance of a stride is a valley of T; the
//!   samples within a factor κ of the valley's own bottom are its stance, wherever that
//!   bottom sits. Gait physics: the foot stops — or nearly — once per stride, so each
//!   stride's valley is used at its own level, the first stride after standing as well
//!   (the window looks A samples ahead, so it never needs the previous stride).
//! - **ρ · peak** (ρ ≪ 1): a valley only counts when it is deep next to the swing
//!   around it. The swing's peak is `≈ (ω_swing/σ_g)²`; the stance valley of a walk or a
//!   run is 10⁻³–10⁻⁴ of it, while slow shuffling and pivoting, where the foot never
//!   stops, leave valleys at a few 10⁻² of their small peaks. ρ = 0 switches the cap off.
//! - **γ_min**: the threshold never falls below this: a foot standing still, whose T
//!   sits at the noise level, is stance whatever κ and ρ say. With κ and ρ off this is
//!   the fixed-threshold SHOE detector.
//! - **γ_max**: the threshold never rises above this, so a window holding only swing
//!   (a swing longer than 2A) cannot declare stance at the swing's quietest sample.
//!
//! The **latency** is `⌊W/2⌋ + A` samples ([`ZeroVelocityDetector::latency`]): the
//! statistic's window, then the look-ahead of the reference window. The navigator
//! delays the filter by it, so a ZUPT still lands on the sample that was tested
//! (0.25 s of reach is 50 samples at 200 Hz). Each push costs O(W) for the statistic
//! and amortised O(1) for the running minimum and maximum (monotone queues).
//!
//! # Limits
//! - An IMU cannot tell a still foot from one in uniform motion without rotation. A
//!   swing with such an instant is a valley of T too; the fixed-threshold SHOE ignores
//!   it when it stays above γ_min, this detector takes it when it is deeper than ρ of
//!   the swing's peak. The simulator's default stride has one (its toe-off pitch knot
//!   sits 35 % into the swing, where the foot moves fast and stops turning: 5 samples a
//!   stride at 200 Hz); real strides turn through mid-swing, and none of the shared
//!   walks showed it, but a gait that glides would.
//! - The reach must exceed half a stance and stay below the shortest swing: 0.25 s
//!   serves strides of 0.6–1.4 s; 0.1 s and 0.4 s failed shared walks (README).
//!
//! # Source
//! Ours. The statistic is Skog, Händel, Nilsson and Rantakokko's SHOE (IEEE Trans.
//! Biomed. Eng. 57(11), 2010). Making the threshold depend on the gait follows the
//! argument of Wahlström, Skog, Gustafsson, Markham and Trigoni (IEEE Sensors Letters
//! 2019, arXiv 1903.07929), whose Bayesian detector lowers its evidence requirement as
//! the time since the last stance grows; the same survey line (Wahlström & Skog,
//! IEEE Sensors J. 2021, arXiv 2008.09208) lists gait-dependent thresholds as the main
//! remedy. This detector replaces the prior by two order statistics of T around the
//! tested sample — no model of the filter's velocity is needed, and a stride that
//! starts from standing is handled by the look-ahead. Its parameters and the walks
//! they were chosen on are in [`crate::setups`].
//!
//! # Example
//! ```
//! use estim_aiding::detector::{detect, AdaptiveShoe, AdaptiveShoeParams};
//! use estim_sensors::ImuSample;
//! use nalgebra::Vector3;
//!
//! let params = AdaptiveShoeParams { sample_rate_hz: 100.0, ..AdaptiveShoeParams::default() };
//! let mut det = AdaptiveShoe::new(params)?;
//! assert_eq!(det.latency(), 1 + 25); // ⌊3/2⌋ + round(0.25 s × 100 Hz)
//! let still = |k: usize| ImuSample::new(k as f64 * 0.01, Vector3::zeros(), Vector3::new(0.0, 0.0, -9.81));
//! let samples: Vec<_> = (0..100).map(still).collect();
//! let d = detect(&mut det, &samples)?;
//! assert_eq!(d.len(), 100);
//! assert!(d.stance.iter().all(|&s| s));
//! # use estim_aiding::detector::ZeroVelocityDetector;
//! # Ok::<(), estim_aiding::detector::DetectorError>(())
//! ```

use std::collections::VecDeque;

use estim_models::Platform;
use estim_sensors::ImuSample;

use super::{positive, Decision, DetectorError, Shoe, SlidingDetector, ZeroVelocityDetector};

/// The largest reach accepted, samples (10 s at 1 kHz): bounds the detector's buffer.
pub const MAX_REACH_SAMPLES: usize = 10_000;

/// The parameters of [`AdaptiveShoe`] (module documentation), plain numbers. The
/// [`Default`] is the one setting committed for every sensor in [`crate::setups`]
/// (there with each sensor's rate): OpenShoe's SHOE σ and W, γ_min = 2000,
/// γ_max = 10⁶, κ = 3, ρ = 0.007, reach 0.25 s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveShoeParams {
    /// Accelerometer σ of the SHOE statistic, m/s² (OpenShoe: 0.01).
    pub sigma_a: f64,
    /// Gyro σ of the SHOE statistic, rad/s (OpenShoe: 0.1 °/s).
    pub sigma_g: f64,
    /// Gravity magnitude, m/s².
    pub gravity: f64,
    /// SHOE window W, samples (OpenShoe: 3).
    pub window: usize,
    /// Lowest threshold γ_min (statistic units).
    pub gamma_min: f64,
    /// Highest threshold γ_max (statistic units, ≥ γ_min).
    pub gamma_max: f64,
    /// Factor κ on the local minimum of the statistic (≥ 1).
    pub kappa: f64,
    /// Cap ρ of the threshold as a fraction of the local maximum of the statistic
    /// (0 ≤ ρ; 0: no cap).
    pub peak_fraction: f64,
    /// Half-width of the reference window, s.
    pub reach: f64,
    /// The sample rate the reach is converted at, Hz.
    pub sample_rate_hz: f64,
}

impl Default for AdaptiveShoeParams {
    fn default() -> Self {
        Self {
            sigma_a: 0.01,
            sigma_g: 0.1f64.to_radians(),
            gravity: estim_sensors::STANDARD_GRAVITY,
            window: 3,
            gamma_min: 2000.0,
            gamma_max: 1e6,
            kappa: 3.0,
            peak_fraction: 0.007,
            reach: 0.25,
            sample_rate_hz: 100.0,
        }
    }
}

impl AdaptiveShoeParams {
    /// The reach in samples, `A = round(reach · f_s)`.
    ///
    /// # Errors
    /// [`DetectorError::InvalidParameter`] (`reach`, `sample_rate_hz`) for a negative
    /// or non-finite reach, a rate that is not finite and > 0, or more than
    /// [`MAX_REACH_SAMPLES`].
    pub fn reach_samples(&self) -> Result<usize, DetectorError> {
        let rate = positive(self.sample_rate_hz, "sample_rate_hz")?;
        if !(self.reach.is_finite() && self.reach >= 0.0) {
            return Err(DetectorError::InvalidParameter {
                name: "reach",
                reason: "must be finite and ≥ 0",
            });
        }
        let a = (self.reach * rate).round();
        if a > MAX_REACH_SAMPLES as f64 {
            return Err(DetectorError::InvalidParameter {
                name: "reach",
                reason: "more than MAX_REACH_SAMPLES samples at this rate",
            });
        }
        Ok(a as usize)
    }

    /// Checks every parameter.
    ///
    /// # Errors
    /// [`DetectorError::InvalidParameter`] naming the first parameter out of its
    /// domain; [`DetectorError::ZeroWindow`] for W = 0.
    pub fn validate(&self) -> Result<(), DetectorError> {
        Shoe::new(self.sigma_a, self.sigma_g, self.gravity)?;
        if self.window == 0 {
            return Err(DetectorError::ZeroWindow);
        }
        positive(self.gamma_min, "gamma_min")?;
        positive(self.gamma_max, "gamma_max")?;
        if self.gamma_max < self.gamma_min {
            return Err(DetectorError::InvalidParameter {
                name: "gamma_max",
                reason: "must be ≥ gamma_min",
            });
        }
        if !(self.kappa.is_finite() && self.kappa >= 1.0) {
            return Err(DetectorError::InvalidParameter {
                name: "kappa",
                reason: "must be finite and ≥ 1",
            });
        }
        if !(self.peak_fraction.is_finite() && self.peak_fraction >= 0.0) {
            return Err(DetectorError::InvalidParameter {
                name: "peak_fraction",
                reason: "must be finite and ≥ 0",
            });
        }
        self.reach_samples().map(|_| ())
    }
}

/// The adaptive SHOE detector (module documentation): a streaming
/// [`ZeroVelocityDetector`], boxable into the navigator
/// ([`PedestrianNavigator::with_detector`](crate::PedestrianNavigator::with_detector)).
/// Decisions come out one per sample, in order; each decision's threshold is
/// [`threshold`](ZeroVelocityDetector::threshold) right after it is returned.
#[derive(Debug, Clone)]
pub struct AdaptiveShoe {
    inner: SlidingDetector<Shoe<f64>, f64>,
    params: AdaptiveShoeParams,
    reach: usize,
    /// Statistics taken but not decided yet, oldest first.
    pending: VecDeque<Decision<f64>>,
    /// Monotone queues of (index, statistic) over the reference window.
    minima: VecDeque<(usize, f64)>,
    maxima: VecDeque<(usize, f64)>,
    threshold: f64,
}

impl AdaptiveShoe {
    /// A detector of `params`, no platform.
    ///
    /// # Errors
    /// As [`AdaptiveShoeParams::validate`].
    pub fn new(params: AdaptiveShoeParams) -> Result<Self, DetectorError> {
        params.validate()?;
        let reach = params.reach_samples()?;
        let shoe = Shoe::new(params.sigma_a, params.sigma_g, params.gravity)?;
        Ok(Self {
            inner: shoe.detector(params.window, params.gamma_min)?,
            params,
            reach,
            pending: VecDeque::with_capacity(reach + 1),
            minima: VecDeque::new(),
            maxima: VecDeque::new(),
            threshold: params.gamma_min,
        })
    }

    /// The same detector on a rotating platform: the SHOE statistic is compensated as
    /// [`SlidingDetector::with_platform`]. Resets the stream.
    pub fn with_platform(mut self, platform: Platform<f64>) -> Self {
        self.inner = self.inner.with_platform(platform);
        self.reset();
        self
    }

    /// The parameters.
    pub fn params(&self) -> &AdaptiveShoeParams {
        &self.params
    }

    /// The reach A, samples.
    pub fn reach(&self) -> usize {
        self.reach
    }

    /// Takes the statistic of one sample into the reference window.
    fn take(&mut self, d: Decision<f64>) {
        let (j, s) = (d.index, d.statistic);
        while self.minima.back().is_some_and(|&(_, m)| m >= s) {
            self.minima.pop_back();
        }
        self.minima.push_back((j, s));
        while self.maxima.back().is_some_and(|&(_, m)| m <= s) {
            self.maxima.pop_back();
        }
        self.maxima.push_back((j, s));
        self.pending.push_back(d);
    }

    /// Decides the oldest pending sample c on the statistics taken so far (up to
    /// c + A, fewer at the end of the stream).
    fn decide(&mut self) -> Option<Decision<f64>> {
        let mut d = self.pending.pop_front()?;
        let lo = d.index.saturating_sub(self.reach);
        while self.minima.front().is_some_and(|&(j, _)| j < lo) {
            self.minima.pop_front();
        }
        while self.maxima.front().is_some_and(|&(j, _)| j < lo) {
            self.maxima.pop_front();
        }
        let p = &self.params;
        let floor = self.minima.front().map_or(d.statistic, |&(_, s)| s);
        let peak = self.maxima.front().map_or(d.statistic, |&(_, s)| s);
        let mut gamma = p.kappa * floor;
        if p.peak_fraction > 0.0 {
            gamma = gamma.min(p.peak_fraction * peak);
        }
        // NaN-safe clamp (the statistic of finite samples is finite).
        let gamma = gamma.min(p.gamma_max).max(p.gamma_min);
        self.threshold = gamma;
        d.stance = d.statistic < gamma;
        Some(d)
    }
}

impl ZeroVelocityDetector<f64> for AdaptiveShoe {
    fn push(&mut self, sample: &ImuSample<f64>) -> Result<Option<Decision<f64>>, DetectorError> {
        let Some(d) = self.inner.push(sample)? else {
            return Ok(None);
        };
        self.take(d);
        if self.pending.len() > self.reach {
            Ok(self.decide())
        } else {
            Ok(None)
        }
    }

    fn flush(&mut self) -> Vec<Decision<f64>> {
        for d in self.inner.flush() {
            self.take(d);
        }
        let mut out = Vec::with_capacity(self.pending.len());
        while let Some(d) = self.decide() {
            out.push(d);
        }
        self.reset();
        out
    }

    fn latency(&self) -> usize {
        self.inner.latency() + self.reach
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.pending.clear();
        self.minima.clear();
        self.maxima.clear();
        self.threshold = self.params.gamma_min;
    }

    fn threshold(&self) -> f64 {
        self.threshold
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::{detect, stance_runs};
    use estim_sensors::simulator::{GaitParams, Route, ScenarioBuilder};
    use estim_sensors::ImuPreset;
    use nalgebra::{Vector2, Vector3};

    /// A sample whose SHOE statistic (σ_g = 1 rad/s, W = 1, f = gravity) is `t_stat`.
    fn with_statistic(k: usize, t_stat: f64) -> ImuSample {
        ImuSample::new(
            k as f64 * 0.01,
            Vector3::new(t_stat.sqrt(), 0.0, 0.0),
            Vector3::new(0.0, 0.0, -9.81),
        )
    }

    fn unit_params(reach_s: f64) -> AdaptiveShoeParams {
        AdaptiveShoeParams {
            sigma_a: 1.0,
            sigma_g: 1.0,
            gravity: 9.81,
            window: 1,
            gamma_min: 1.0,
            gamma_max: 1e9,
            kappa: 3.0,
            peak_fraction: 0.01,
            reach: reach_s,
            sample_rate_hz: 100.0,
        }
    }

    #[test]
    fn follows_a_change_of_the_valley_level() {
        // Strides of 40 samples: a 6-sample valley at level L, swing at 1000 L; L = 10
        // for five strides, then 1000 (the "fast" gait's stance is 100× less still).
        let mut stats = Vec::new();
        for stride in 0..10 {
            let level = if stride < 5 { 10.0 } else { 1000.0 };
            for i in 0..40 {
                let valley = (17..23).contains(&i);
                stats.push(if valley {
                    level * (1.0 + 0.1 * (i as f64 - 20.0).abs())
                } else {
                    level * 1000.0
                });
            }
        }
        let samples: Vec<_> = stats
            .iter()
            .enumerate()
            .map(|(k, &t)| with_statistic(k, t))
            .collect();
        let mut det = AdaptiveShoe::new(unit_params(0.15)).unwrap();
        let mut thresholds = Vec::new();
        let mut decisions = Vec::new();
        for s in &samples {
            if let Some(d) = det.push(s).unwrap() {
                thresholds.push(det.threshold());
                decisions.push(d);
            }
        }
        let last = det.threshold();
        let tail = det.flush();
        thresholds.extend(tail.iter().map(|_| last));
        decisions.extend(tail);
        assert_eq!(decisions.len(), samples.len());
        assert!(decisions.iter().enumerate().all(|(k, d)| d.index == k));
        let stance: Vec<bool> = decisions.iter().map(|d| d.stance).collect();
        // Every valley, slow and fast, is a stance; no swing sample is.
        for stride in 0..10 {
            let base = stride * 40;
            assert!((base + 17..base + 23).all(|k| stance[k]), "stride {stride}");
            assert!(
                (base..base + 16).chain(base + 24..base + 40).all(|k| !stance[k]),
                "stride {stride}"
            );
        }
        // The threshold at a valley bottom is κ × its level.
        assert!((thresholds[20] - 30.0).abs() < 1e-9, "{}", thresholds[20]);
        assert!(
            (thresholds[9 * 40 + 20] - 3000.0).abs() < 1e-6,
            "{}",
            thresholds[9 * 40 + 20]
        );
        // A fixed threshold that fits the slow valleys misses every fast one.
        let mut fixed = Shoe::new(1.0, 1.0, 9.81).unwrap().detector(1, 30.0).unwrap();
        let f = detect(&mut fixed, &samples).unwrap();
        assert_eq!(stance_runs(&f.stance[200..]).len(), 0);
    }

    #[test]
    fn a_shallow_valley_is_not_a_stance() {
        // The foot slows to 1/10 of its swing statistic and moves on: below κ × floor,
        // but above ρ × peak — slow shuffling, not a stance.
        let stats: Vec<f64> = (0..120)
            .map(|k| if (50..60).contains(&k) { 1e4 } else { 1e5 })
            .collect();
        let samples: Vec<_> = stats
            .iter()
            .enumerate()
            .map(|(k, &t)| with_statistic(k, t))
            .collect();
        let mut det = AdaptiveShoe::new(unit_params(0.3)).unwrap();
        assert!(detect(&mut det, &samples).unwrap().stance.iter().all(|&s| !s));
        // Without the cap (ρ = 0) it would be taken.
        let mut uncapped = AdaptiveShoe::new(AdaptiveShoeParams {
            peak_fraction: 0.0,
            ..unit_params(0.3)
        })
        .unwrap();
        assert!(detect(&mut uncapped, &samples).unwrap().stance[50..60]
            .iter()
            .all(|&s| s));
    }

    /// The simulated walk of `gait` along a 30 m straight line at 200 Hz with the
    /// gx3-25's errors: the samples and the true stance labels.
    fn simulated(gait: GaitParams) -> (Vec<ImuSample>, Vec<bool>) {
        let route = Route::polyline(vec![Vector2::new(0.0, 0.0), Vector2::new(30.0, 0.0)]);
        let sc = ScenarioBuilder::new(route)
            .gait(gait)
            .rate_hz(200.0)
            .seed(7)
            .build()
            .unwrap();
        let mut errors = ImuPreset::Gx3_25
            .error_model::<f64>()
            .simulator(200.0, 7)
            .unwrap();
        let truth: Vec<_> = sc.samples().collect();
        let samples = truth
            .iter()
            .map(|s| errors.apply(&s.imu()).unwrap().sample)
            .collect();
        (samples, truth.iter().map(|s| s.stance).collect())
    }

    #[test]
    fn labels_simulated_normal_and_fast_gait_with_one_setting() {
        let fast = GaitParams {
            stride_length: 1.8,
            period: 0.7,
            foot_flat: 0.1,
            peak_pitch_rate: Some(700f64.to_radians()),
            heel_strike_decel: 5.0 * 9.81,
            ..GaitParams::default()
        };
        // Toe-off early in the swing, as in a real stride: with the simulator's default
        // (35 % into the swing) the pitch rate passes through zero while the foot
        // travels at constant speed, a valley the detector takes (module documentation,
        // Limits).
        let normal = GaitParams {
            toe_off_fraction: 0.15,
            ..GaitParams::default()
        };
        let fast = GaitParams {
            toe_off_fraction: 0.15,
            ..fast
        };
        for (name, gait) in [("normal", normal), ("fast", fast)] {
            let (samples, truth) = simulated(gait);
            let params = AdaptiveShoeParams {
                sample_rate_hz: 200.0,
                ..AdaptiveShoeParams::default()
            };
            let mut det = AdaptiveShoe::new(params).unwrap();
            let d = detect(&mut det, &samples).unwrap();
            let phases = stance_runs(&truth);
            // Every true foot-flat holds a detected stance …
            let hit = phases
                .iter()
                .filter(|r| d.stance[(*r).clone()].iter().any(|&s| s))
                .count();
            assert_eq!(
                hit,
                phases.len(),
                "{name}: {hit} of {} stances found",
                phases.len()
            );
            // … and a detected stance sample is within 50 ms of one (the simulated foot
            // lands and lifts smoothly, so it is nearly still just outside its foot-flat).
            let margin = 10;
            let near = |k: usize| {
                truth[k.saturating_sub(margin)..(k + margin + 1).min(truth.len())]
                    .iter()
                    .any(|&s| s)
            };
            let detected = d.stance.iter().filter(|&&s| s).count();
            let far = (0..truth.len()).filter(|&k| d.stance[k] && !near(k)).count();
            assert!(far * 100 < detected, "{name}: {far} of {detected} in mid-swing");
        }
    }

    #[test]
    fn bad_input_is_a_typed_error_and_changes_nothing() {
        let mut det = AdaptiveShoe::new(unit_params(0.02)).unwrap();
        for k in 0..5 {
            det.push(&with_statistic(k, 0.5)).unwrap();
        }
        let mut nan = with_statistic(5, 0.5);
        nan.omega_ib_b.y = f64::NAN;
        assert_eq!(det.push(&nan), Err(DetectorError::NonFiniteSample { index: 5 }));
        assert_eq!(
            det.push(&with_statistic(4, 0.5)),
            Err(DetectorError::NotIncreasing { index: 5 })
        );
        let d = det.push(&with_statistic(5, 0.5)).unwrap().unwrap();
        assert_eq!(d.index, 5 - det.latency());
        assert!(d.stance);
    }

    #[test]
    fn invalid_parameters_are_named() {
        let ok = unit_params(0.1);
        let cases: [(AdaptiveShoeParams, &str); 9] = [
            (AdaptiveShoeParams { sigma_a: 0.0, ..ok }, "sigma_a"),
            (
                AdaptiveShoeParams {
                    gamma_min: -1.0,
                    ..ok
                },
                "gamma_min",
            ),
            (
                AdaptiveShoeParams {
                    gamma_max: f64::NAN,
                    ..ok
                },
                "gamma_max",
            ),
            (AdaptiveShoeParams { gamma_max: 0.5, ..ok }, "gamma_max"),
            (AdaptiveShoeParams { kappa: 0.5, ..ok }, "kappa"),
            (
                AdaptiveShoeParams {
                    peak_fraction: -0.1,
                    ..ok
                },
                "peak_fraction",
            ),
            (
                AdaptiveShoeParams {
                    reach: f64::INFINITY,
                    ..ok
                },
                "reach",
            ),
            (AdaptiveShoeParams { reach: 1e9, ..ok }, "reach"),
            (
                AdaptiveShoeParams {
                    sample_rate_hz: 0.0,
                    ..ok
                },
                "sample_rate_hz",
            ),
        ];
        for (p, name) in cases {
            assert!(
                matches!(AdaptiveShoe::new(p), Err(DetectorError::InvalidParameter { name: n, .. }) if n == name),
                "{name}"
            );
        }
        assert_eq!(
            AdaptiveShoe::new(AdaptiveShoeParams { window: 0, ..ok }).err(),
            Some(DetectorError::ZeroWindow)
        );
        let det = AdaptiveShoe::new(ok).unwrap();
        assert_eq!(det.reach(), 10);
        assert_eq!(det.latency(), 10);
    }
}
