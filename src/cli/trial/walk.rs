//! The simulated walks of `estim trial`: the paper's office rectangle, walked with the
//! platform turning, the same walk (same seed, same IMU errors) with it still, and the
//! paper's full protocol (on for N laps, then off for N), as an integrating IMU's
//! increments with the truth the report scores against.
//!
//! # Which truth
//! The filter estimates whatever constant-looking error it sees, so a bias is scored
//! against the **effective** bias, computed from the error model and the true motion:
//!
//! - gyro: `b_g + A_g â θ̇_p + G_g C_n^b (−g^n)` — the simulator's additive bias, the
//!   platform rate's leakage through the scale-factor and misalignment matrix
//!   `A_g = S_g + M_g` (the gain minus I) and the g-sensitivity at stance;
//! - accelerometer: `b_a + A_a C_n^b (−g^n)` — the additive bias and the leakage of
//!   gravity, the specific force at stance.
//!
//! With scale factor and misalignment off (the default, as in the paper-reproduction
//! case) and the gx3-25 (no g-sensitivity) the effective bias is the additive one.

use estim::models::GeodeticPosition;
use estim::sensors::simulator::{RotationScheme, Route, ScenarioBuilder, TruthSample};
use estim::sensors::{ImuErrorModel, ImuIncrementSample};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use super::super::CliError;

/// The office rectangle of the paper's trial, m (north, east).
pub const RECTANGLE_M: (f64, f64) = (26.6, 14.0);
/// The still period before the first stride, s (the alignment uses the first 1 s).
pub const INITIAL_STILL_S: f64 = 2.0;
/// The stop at the start point when the protocol's platform is switched off, s.
pub const PROTOCOL_STOP_S: f64 = 3.0;

/// Which of the three walks of a seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WalkKind {
    /// The platform turning for the whole walk.
    Rotating,
    /// The same walk, the platform still.
    Still,
    /// The paper's protocol: N laps turning, a stop, N laps still.
    Protocol,
}

/// How to simulate the walks (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct WalkSpec {
    /// Laps of each half (rotating, still); the protocol walks twice as many.
    pub laps: usize,
    /// IMU sample rate, Hz.
    pub rate_hz: f64,
    /// The platform's motion on the rotating walk.
    pub rotation: RotationScheme,
    /// The platform rate of the protocol's first half, rad/s.
    pub protocol_rate: f64,
    /// Platform axis, body frame (unit).
    pub axis: Vector3<f64>,
    /// Lever arm from the axis to the sensing point, body frame, m.
    pub lever_arm_b: Vector3<f64>,
    /// Relative RMS rate jitter.
    pub jitter: f64,
    /// The IMU error model.
    pub errors: ImuErrorModel<f64>,
}

/// The truth at one sample instant, as scored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Time, s.
    pub t: f64,
    /// Position of the sensing point, local NED, m.
    pub p_n: Vector3<f64>,
    /// Velocity, NED, m/s.
    pub v_n: Vector3<f64>,
    /// Attitude `C_b^n`.
    pub q_bn: UnitQuaternion<f64>,
    /// Effective gyro bias (module documentation), rad/s.
    pub b_g: Vector3<f64>,
    /// The simulator's additive gyro bias, rad/s.
    pub b_g_additive: Vector3<f64>,
    /// Effective accelerometer bias, m/s².
    pub b_a: Vector3<f64>,
    /// Platform rate, rad/s.
    pub platform_rate: f64,
}

/// One simulated walk.
#[derive(Debug, Clone)]
pub struct Walk {
    /// Truth at every sample instant t_0 … t_n (n + 1 of them).
    pub truth: Vec<Truth>,
    /// The measured increments over [t_k, t_{k+1}] (n of them).
    pub increments: Vec<ImuIncrementSample<f64>>,
    /// The local NED origin.
    pub origin: GeodeticPosition<f64>,
    /// Horizontal length of the true path, m.
    pub distance_m: f64,
    /// When the platform is turning: (start, end) intervals, s.
    pub rotation_spans: Vec<(f64, f64)>,
    /// Increments with a saturated axis.
    pub saturated: usize,
}

impl WalkSpec {
    fn builder(&self, kind: WalkKind, seed: u64) -> ScenarioBuilder {
        let (north, east) = RECTANGLE_M;
        let (route, rotation) = match kind {
            WalkKind::Rotating => (
                Route::rectangle(north, east, self.laps).with_initial_still(INITIAL_STILL_S),
                self.rotation.clone(),
            ),
            WalkKind::Still => (
                Route::rectangle(north, east, self.laps).with_initial_still(INITIAL_STILL_S),
                RotationScheme::Off,
            ),
            WalkKind::Protocol => (
                Route::rectangle(north, east, 2 * self.laps)
                    .with_initial_still(INITIAL_STILL_S)
                    .with_lap_pause(self.laps, PROTOCOL_STOP_S),
                RotationScheme::OnForLaps {
                    rate: self.protocol_rate,
                    laps: self.laps,
                },
            ),
        };
        ScenarioBuilder::new(route)
            .rate_hz(self.rate_hz)
            .seed(seed)
            .rotation(rotation)
            .platform_axis(self.axis)
            .lever_arm(self.lever_arm_b)
            .jitter(self.jitter)
    }

    /// Simulates walk `kind` of `seed`: the same seed gives the same IMU errors on
    /// every walk (the error model's streams of the seed).
    ///
    /// # Errors
    /// The simulator's and the error model's.
    pub fn simulate(&self, kind: WalkKind, seed: u64) -> Result<Walk, CliError> {
        let scenario = self.builder(kind, seed).build()?;
        let mut errors = self.errors.simulator(self.rate_hz, seed)?;
        let a_g = self.errors.gyro.gain() - Matrix3::identity();
        let a_a = self.errors.accel.gain() - Matrix3::identity();
        let g_sens = self.errors.g_sensitivity;
        let g_n = scenario.gravity_n();
        let n = scenario.sample_count();
        let mut truth = Vec::with_capacity(n);
        let mut increments = Vec::with_capacity(n.saturating_sub(1));
        let mut saturated = 0;
        let mut prev: Option<TruthSample> = None;
        let mut spans: Vec<(f64, f64)> = Vec::new();
        let mut distance = 0.0;
        let mut last_p: Option<Vector3<f64>> = None;
        let push_truth = |s: &TruthSample, b_g: Vector3<f64>, b_a: Vector3<f64>, out: &mut Vec<Truth>| {
            let f_still = s.q_bn.inverse_transform_vector(&(-g_n));
            out.push(Truth {
                t: s.t,
                p_n: s.p_n,
                v_n: s.v_n,
                q_bn: s.q_bn,
                b_g: b_g + a_g * (self.axis * s.platform_rate) + g_sens * f_still,
                b_g_additive: b_g,
                b_a: b_a + a_a * f_still,
                platform_rate: s.platform_rate,
            });
        };
        for s in scenario.samples() {
            if let Some(p) = last_p {
                distance += (s.p_n - p).xy().norm();
            }
            last_p = Some(s.p_n);
            let turning = s.platform_rate.abs() > 1e-9;
            match spans.last_mut() {
                Some(span) if turning && (span.1 - s.t).abs() < 1.5 / self.rate_hz => span.1 = s.t,
                _ if turning => spans.push((s.t, s.t)),
                _ => {}
            }
            if let Some(a) = prev.take() {
                let exact = scenario.increment_between(&a, &s);
                let c = errors.apply_increment(&exact)?;
                saturated += usize::from(c.saturation.any());
                push_truth(&a, c.bias.gyro, c.bias.accel, &mut truth);
                increments.push(c.sample);
            }
            prev = Some(s);
        }
        if let Some(last) = prev {
            let b = errors.current_bias();
            push_truth(&last, b.gyro, b.accel, &mut truth);
        }
        Ok(Walk {
            truth,
            increments,
            origin: *scenario.origin(),
            distance_m: distance,
            rotation_spans: spans,
            saturated,
        })
    }
}

impl Walk {
    /// Duration from the first to the last sample, s.
    pub fn duration(&self) -> f64 {
        match (self.truth.first(), self.truth.last()) {
            (Some(a), Some(b)) => b.t - a.t,
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use estim::sensors::ImuPreset;

    fn spec() -> WalkSpec {
        WalkSpec {
            laps: 1,
            rate_hz: 100.0,
            rotation: RotationScheme::Constant {
                rate: 36f64.to_radians(),
            },
            protocol_rate: 36f64.to_radians(),
            axis: Vector3::y(),
            lever_arm_b: Vector3::zeros(),
            jitter: 0.01,
            errors: ImuPreset::Gx3_25
                .error_model::<f64>()
                .without_scale_and_misalignment(),
        }
    }

    #[test]
    fn rotating_and_still_walks_share_the_route_and_the_errors() {
        let s = spec();
        let rot = s.simulate(WalkKind::Rotating, 3).unwrap();
        let still = s.simulate(WalkKind::Still, 3).unwrap();
        assert_eq!(rot.truth.len(), still.truth.len());
        assert_eq!(rot.increments.len() + 1, rot.truth.len());
        // Same seed, same turn-on bias; the foot walks the same path.
        assert_eq!(rot.truth[0].b_g_additive, still.truth[0].b_g_additive);
        let (a, b) = (rot.truth.last().unwrap(), still.truth.last().unwrap());
        assert!((a.p_n - b.p_n).norm() < 1e-9);
        assert!(
            (rot.distance_m - 2.0 * (26.6 + 14.0)).abs() < 2.0,
            "{}",
            rot.distance_m
        );
        assert!(still.rotation_spans.is_empty());
        assert_eq!(rot.rotation_spans.len(), 1);
        // Without scale factor and misalignment the effective bias is the additive one.
        assert_eq!(rot.truth[10].b_g, rot.truth[10].b_g_additive);
    }

    #[test]
    fn scale_factor_leaks_the_platform_rate_into_the_effective_bias() {
        let mut s = spec();
        s.errors = ImuPreset::Gx3_25.error_model::<f64>();
        let rot = s.simulate(WalkKind::Rotating, 3).unwrap();
        let a_g = s.errors.gyro.gain() - Matrix3::identity();
        let k = 50;
        let leak = rot.truth[k].b_g - rot.truth[k].b_g_additive;
        let expected = a_g * Vector3::y() * rot.truth[k].platform_rate;
        assert!((leak - expected).norm() < 1e-15);
        assert!(leak.norm() > 1e-5, "{leak}");
    }
}
