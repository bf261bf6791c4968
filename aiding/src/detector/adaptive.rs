//! Adaptive zero-velocity detector (draft under evaluation).

use std::collections::VecDeque;

use estim_sensors::ImuSample;

use super::{positive, Decision, DetectorError, Shoe, SlidingDetector, ZeroVelocityDetector};

/// Parameters of [`AdaptiveShoe`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveShoeParams {
    /// Accelerometer σ of the SHOE statistic, m/s².
    pub sigma_a: f64,
    /// Gyro σ of the SHOE statistic, rad/s.
    pub sigma_g: f64,
    /// Gravity magnitude, m/s².
    pub gravity: f64,
    /// Window W, samples.
    pub window: usize,
    /// Lowest threshold.
    pub gamma_min: f64,
    /// Highest threshold.
    pub gamma_max: f64,
    /// Factor on the local minimum.
    pub kappa: f64,
    /// Cap of the threshold as a fraction of the local maximum (0: off).
    pub peak_fraction: f64,
    /// Half-width of the reference window, samples.
    pub reach: usize,
}

/// Adaptive SHOE detector.
#[derive(Debug, Clone)]
pub struct AdaptiveShoe {
    inner: SlidingDetector<Shoe<f64>, f64>,
    params: AdaptiveShoeParams,
    /// Inner decisions not yet decided here, oldest first.
    pending: VecDeque<Decision<f64>>,
    /// Monotone deques of (index, statistic) over the reference window.
    minima: VecDeque<(usize, f64)>,
    maxima: VecDeque<(usize, f64)>,
    threshold: f64,
}

impl AdaptiveShoe {
    /// A detector of `params`.
    ///
    /// # Errors
    /// [`DetectorError::InvalidParameter`] for a parameter out of its domain.
    pub fn new(params: AdaptiveShoeParams) -> Result<Self, DetectorError> {
        let shoe = Shoe::new(params.sigma_a, params.sigma_g, params.gravity)?;
        positive(params.gamma_min, "gamma_min")?;
        positive(params.gamma_max, "gamma_max")?;
        positive(params.kappa, "kappa")?;
        let inner = shoe.detector(params.window, params.gamma_min)?;
        Ok(Self {
            inner,
            params,
            pending: VecDeque::new(),
            minima: VecDeque::new(),
            maxima: VecDeque::new(),
            threshold: params.gamma_min,
        })
    }

    /// Takes the inner decision of sample j into the reference window.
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

    /// Decides the oldest pending sample on the window of samples up to the newest taken.
    fn decide(&mut self) -> Option<Decision<f64>> {
        let mut d = self.pending.pop_front()?;
        let lo = d.index.saturating_sub(self.params.reach);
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
        if self.pending.len() > self.params.reach {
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
        self.inner.latency() + self.params.reach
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
