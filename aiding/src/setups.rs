//! The default configuration of each supported setup, with a noise model that is
//! honest about the errors the filter does not estimate (DESIGN §5, §6).
//!
//! # Setups
//! | constructor | setup | error model | aids |
//! | --- | --- | --- | --- |
//! | [`foot_gx3_25`] | gx3-25 fixed to the foot, 100 Hz | 15-state low-cost phi-angle ([`PhiAngleModel::low_cost`](estim_models::PhiAngleModel::low_cost)), noise of [`honest_noise`] at Ω = 0 | ZUPT |
//! | [`rotating_gx3_25`] | gx3-25 on a platform about body y at Ω, lever arm 0, 100 Hz (the paper's) | the same 15-state model, noise of [`honest_noise`] at Ω | ZUPT, perpendicular ZARU, platform-compensated SHOE |
//!
//! Both are [`NavigatorConfig`]s for [`PedestrianNavigator::new`](crate::PedestrianNavigator::new)
//! (15 states); [`foot`] and [`rotating`] build the same for any [`ImuSpec`].
//!
//! # The shared walks' sensors: one committed [`SensorSetup`] each
//! | constructor | sensor (SOURCE.md) | rate | detector | ZARU |
//! | --- | --- | --- | --- | --- |
//! | [`openshoe_adis16367`] | OpenShoe ADIS16367 | 820 Hz | [`AdaptiveShoe`], shared | — |
//! | [`xio_ngimu`] | x-io NGIMU | 400 Hz | shared | — |
//! | [`pyshoe_microstrain`] | PyShoe MicroStrain | 200 Hz | shared | σ 0.5 °/s, below T = 150 |
//! | [`dualfoot_mocap`] | dual-foot, unnamed | 60 Hz | shared | σ 0.7 °/s, below T = 200 |
//!
//! **The detector** is [`AdaptiveShoeParams::default`] at each sensor's rate:
//! SHOE with OpenShoe's σ_a = 0.01 m/s², σ_g = 0.1 °/s, W = 3 (`settings.m`), and the
//! adaptive threshold `clamp(min(κ·floor, ρ·peak), γ_min, γ_max)` over ±0.25 s with
//! κ = 3, ρ = 0.007, γ_min = 2000, γ_max = 10⁶. Chosen on the three PyShoe VICON trials
//! (two walks and a fast-gait one) by leave-one-out over a grid of 108 settings
//! (γ_min ∈ {1, 2, 5}·10³, κ ∈ {2, 3, 5}, ρ ∈ {5, 7, 10, 15}·10⁻³, reach ∈ {0.15,
//! 0.25, 0.4} s): the setting chosen on any two trials met the third's target
//! (held out: 0.067, 0.223, 0.080 m against 0.07, 0.25, 0.10 m), and 42 of the 108
//! met all three. The centre of that plateau is committed, then run unchanged on the
//! OpenShoe, x-io and dual-foot walks, which it was not chosen on. Sensitivity (one
//! parameter at a time, `cargo run --release -p estim-aiding --example walks`): see
//! the README.
//!
//! **The filter**: the 15-state low-cost model; process noise OpenShoe's per-sample
//! σ (0.5 m/s², 0.5 °/s, `settings.m`) converted to densities at the sensor's rate;
//! biases random constants with tight priors (0.005 m/s², 0.005 °/s) unless the gyro
//! bias is estimated at rest by a gated ZARU (prior 0.3 °/s, DESIGN §6).
//!
//! # Why 15 states and not the 21-state scale-factor model
//! The unestimated errors of a rotating gx3-25 are scale factor *and* misalignment,
//! the misalignment (0.05° = 8.7·10⁻⁴) the larger of the two (0.05 % = 5·10⁻⁴).
//! [`ScaleFactorModel`](estim_models::augmented::ScaleFactorModel) has diagonal scale
//! factors only, no misalignment states, and at a constant platform rate its
//! axial gyro scale factor is inseparable from the axial bias (only `Ω δs_gy + δb_gy`
//! is observable). So the default is the 15-state model with the leakage modelled as
//! what the filter sees of it — a bias and a noise — below.
//!
//! # What the filter sees, and the noise that covers it
//! The sensor is `ω̃ = (I + S_g + M_g) ω + b_g + w_g`, `f̃ = (I + S_a + M_a) f + b_a + w_a`
//! ([`estim_sensors::error_model`]); the filter models `ω̃ = ω + b̂_g + w`,
//! `f̃ = f + b̂_a + w`. Write `A = S + M`, with per-axis magnitudes s (scale factor)
//! and m (misalignment) of the spec — the filter is not told the sign pattern, so
//! every bound below holds for any pattern with `|S_ii| ≤ s`, `|M_ij| ≤ m`.
//!
//! 1. **Bias model without decay.** The bias is a turn-on constant (σ 0.2 °/s,
//!    0.01 g for the gx3-25) plus a small Gauss–Markov in-run part (σ_GM = 1.076 B,
//!    τ = 100 s). A single Gauss–Markov state of σ_GM and τ (the old default) pulls
//!    the estimate of the turn-on part towards zero at 1/τ while the stance updates
//!    pull it back: in steady state the estimate lags by a fraction
//!    `(Δt/τ) / (K̄ + Δt/τ)` of the bias (K̄ the mean per-sample gain), about half for
//!    the ZARU of a rotating gx3-25 — up to 0.16 °/s of z-gyro-bias error under a σ
//!    of 0.004 °/s (the negative control of `tests/rotating_consistency.rs`).
//!    Here the bias is a random constant in P0 plus a random walk of the in-run part's
//!    PSD, `q_b² = 2 σ_GM² / τ` (the Gauss–Markov process over horizons ≪ τ), which
//!    does not decay.
//! 2. **Gyro leakage of the platform rate** `A_g â Ω`: constant while Ω is, so it is
//!    a bias — the *effective* gyro bias the filter estimates is `b_g + A_g â Ω`, not
//!    the additive `b_g` alone. Per axis `|A_g â Ω| ≤ max(s, m) Ω` (0.031 °/s at
//!    36 °/s), added in quadrature to the turn-on σ of P0.
//! 3. **Accelerometer leakage of gravity** `A_a f^b`: on a still foot gravity turns in
//!    the body x–z plane at Ω, `f^b = g u(θ)` with u a unit vector of that plane, so
//!    each axis i sees a sinusoid of amplitude `a_i = g √(A_ix² + A_iz²)` (the row's
//!    two entries in the rotation plane): `a ≤ g √(s² + m²)` on x and z (a scale
//!    factor and a misalignment), `a ≤ g √2 m` on the axis y (two misalignments) —
//!    0.0099 and 0.0121 m/s² for the gx3-25, both bounds attained by its pattern.
//!    That is not a constant bias; it is covered by a random walk of the accelerometer
//!    bias whose variance growth `q_i² Δ` is at least the sinusoid's squared increment
//!    at the worst phase, `(g A_i · (u(θ+ΩΔ) − u(θ)))² ≤ a_i² · 2(1 − cos ΩΔ)`
//!    (Cauchy–Schwarz), over *every* interval Δ:
//!    `q_i² = 2 c a_i² Ω`, `c = max_x (1 − cos x)/x = 0.7246` (at x = 2.3311)
//!    ([`SINUSOID_RANDOM_WALK_FACTOR`]): 0.0094 (x, z) and 0.0115 (y) m/s²/√s at
//!    36 °/s. That bound covers the leakage, not the filter's *lag* in following it:
//!    the y row's residual looks to the ZUPT like a roll tilt turning at Ω, which is
//!    exactly what an x–z gyro bias does, so the lag leaks into the gyro-bias estimate
//!    and grows with the walk. [`ACCEL_LEAKAGE_MARGIN`] (1.5 on q, measured) covers it
//!    for walks of one to ten minutes: q = 0.0141 (x, z) and 0.0173 (y) m/s²/√s at
//!    36 °/s. At Ω = 0 the leakage is a constant (`A_a f^b`
//!    of a flat foot) and needs no noise; its size, at most `max_i a_i`, goes into P0
//!    like the gyro's.
//! 4. **Accelerometer leakage of the swing** `A_a (f − f_still)`: integrated over a
//!    swing it is `A_a` times the body-frame velocity of the foot, at most
//!    `δv = √(s² + 2m²) v_peak` mid-swing (per axis, Cauchy–Schwarz on a row of A),
//!    with the foot's peak speed `v_peak ≈ 2 L / T_sw` (stride L over the swing time
//!    T_sw). A white accelerometer noise of density N_sw reaches a velocity variance
//!    `N_sw² T_sw / 2` at mid-swing; matching it to δv² gives
//!    `N_sw = δv √(2 / T_sw)` (0.0081 m/s/√s = 830 µg/√Hz for DESIGN §6's gait
//!    and the gx3-25), added in quadrature to the sensor's VRW (total with item 5:
//!    1300 µg/√Hz against the sensor's 80).
//! 5. **Mechanization at 100 Hz.** The rate-sample strapdown step is second order; at
//!    100 Hz with a 450 °/s swing and a 3 g heel strike its own error is not
//!    negligible: with an error-free simulated IMU the 15-state filter's swing-velocity
//!    NEES is ≈ 11 at 100 Hz and < 1 at 200 Hz (the error falls as Δt²).
//!    [`MECHANIZATION_VRW_100HZ`] is that allowance, measured, scaled by
//!    (100 Hz / f_s)² for other rates.
//!
//! The ZARU σ is the per-sample gyro white noise with the quantisation of the LSB,
//! `σ_ω = √(N² f_s + q²/12)` (0.30 °/s for the gx3-25 at 100 Hz).
//!
//! # Which truth
//! A simulation that scores these configurations must compare the gyro bias estimate
//! with the effective bias `b_g + A_g â Ω` (item 2), the additive bias the simulator
//! reports ([`estim_sensors::error_model::CorruptedSample::bias`]) differing from it by
//! up to 0.031 °/s per axis at 36 °/s; `tests/rotating_consistency.rs` does so.
//!
//! # Validity
//! `tests/rotating_consistency.rs` (release) checks, over 40 seeds of three laps of
//! the simulated square walk (≈ 3 min each, start position and heading drawn from
//! P0), that the NEES of the gyro bias (against the effective bias), of the attitude
//! and of the horizontal position of [`rotating_gx3_25`] at 36 °/s, and of the gyro
//! bias and attitude of [`foot_gx3_25`], pass the across-run test of
//! [`MonteCarloNees`](estim_core::consistency::MonteCarloNees) at p = 0.95, and that
//! the old default (a decaying Gauss–Markov bias, no leakage allowance) fails it by
//! two orders of magnitude. Over 100 seeds the rotating setup's means are 2.93
//! (gyro bias), 2.89 (attitude), 1.95 (horizontal, 2 dof); the foot setup's 2.88 and
//! 2.97. Known limits, measured there:
//! - the vertical position error of a ZUPT filter grows linearly with the strides
//!   (the mechanization's and the leakage's per-stride errors have a fixed sign), so
//!   its NEES grows with the walk (≈ 4–5 after three laps) and is not claimed;
//! - the velocity NEES is ≈ 0.8–0.9: the ZUPT σ (0.01 m/s) covers a real foot's
//!   micro-motion, which the simulator does not have;
//! - the foot setup's horizontal position is not claimed: heading and the z-gyro
//!   bias are unobservable without rotation (DESIGN §4), the heading σ grows to tens
//!   of degrees, and the linearised covariance stops describing the position error;
//! - the gyro-bias NEES of the rotating setup drifts with the walk's length (2.69 /
//!   2.93 / 3.27 after one / three / ten laps): the accelerometer's cross-axis
//!   leakage (item 3) is deterministic, and a random walk bounds the filter's lag in
//!   following it only approximately ([`ACCEL_LEAKAGE_MARGIN`]); states for the
//!   accelerometer misalignment would be needed for longer walks or other rates;
//! - validated at 36 °/s and 100 Hz only; a platform whose rate changes (switched
//!   on or off, reversing) changes the gyro leakage by up to `max(s, m) ΔΩ` at once,
//!   which this constant-rate model does not cover.
//!
//! # Example
//! ```
//! use estim_aiding::setups::{foot_gx3_25, rotating_gx3_25};
//!
//! let spinning = rotating_gx3_25(36f64.to_radians());
//! assert!(spinning.platform.is_some() && spinning.zaru_sigma.is_some());
//! let fixed = foot_gx3_25();
//! assert!(fixed.platform.is_none());
//! ```

use core::f64::consts::PI;

use nalgebra::Vector3;

use estim_models::{BiasModel, GeodeticPosition, ImuNoise, Platform};
use estim_sensors::presets::TriadSpec;
use estim_sensors::{ImuLog, ImuPreset, ImuSpec, STANDARD_GRAVITY};

use crate::detector::{AdaptiveShoe, AdaptiveShoeParams, DetectorError};
use crate::navigator::{
    BoxedDetector, DefaultNavigator, InitialUncertainty, NavigatorConfig, NavigatorError,
};

/// The sample rate the gx3-25 setups are configured and validated for, Hz (DESIGN §6).
pub const GX3_25_SAMPLE_RATE_HZ: f64 = 100.0;

/// The platform rate of the simulated paper trial, rad/s (36 °/s, DESIGN §6).
pub const PAPER_PLATFORM_RATE: f64 = 36.0 * PI / 180.0;

/// max over x > 0 of (1 − cos x)/x (at x = 2.3311): the smallest c with
/// `c Ω Δ ≥ 1 − cos ΩΔ` for every Δ, so that a random walk of PSD `2 c a² Ω` grows at
/// least as fast as the squared increment `2 a² (1 − cos ΩΔ)` of a sinusoid of
/// amplitude a at Ω, at its worst phase (module documentation, item 3).
pub const SINUSOID_RANDOM_WALK_FACTOR: f64 = 0.724_611_3;

/// Accelerometer white-noise allowance for the 100 Hz rate-sample mechanization's own
/// error, m/s/√s (1000 µg/√Hz). Measured, not derived: with an error-free simulated
/// IMU on one lap of DESIGN §6's square walk spinning at 36 °/s, this density brings
/// the position NEES of the 15-state filter to ≈ 3 (≈ 8 with the sensor's
/// 80 µg/√Hz alone). Without rotation an error-free IMU needs only ≈ 300 µg/√Hz, but
/// with the full gx3-25 errors the foot setup needs the same total as the rotating
/// one (100 seeds, three laps: gyro-bias and attitude NEES 2.9 and 3.0 with it, 3.3
/// and 3.7 without), so one allowance serves both.
pub const MECHANIZATION_VRW_100HZ: f64 = 1000e-6 * STANDARD_GRAVITY;

/// Margin on the accelerometer-bias random walk of the gravity leakage (module
/// documentation, item 3), on the density q (its square on the PSD). Measured on the
/// rotating gx3-25 at 36 °/s (square walk, 100 seeds; 40 for ten laps): gyro-bias
/// NEES 2.69 / 2.93 / 3.27 after one / three / ten laps with it, 3.73 after three
/// laps without (1.0). The lag it covers is deterministic, so no single margin is
/// exact at every walk length; 1.5 centres the three-lap test and stays within ±10 %
/// from one to ten laps.
pub const ACCEL_LEAKAGE_MARGIN: f64 = 1.5;

/// The gait a setup's swing allowance (module documentation, item 4) assumes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwingAssumption {
    /// Stride length L, m (DESIGN §6: 1.4 m).
    pub stride_length: f64,
    /// Swing duration T_sw = period − still foot-flat, s (DESIGN §6: 1.1 − 0.35 s).
    pub swing_duration: f64,
}

impl Default for SwingAssumption {
    fn default() -> Self {
        Self {
            stride_length: 1.4,
            swing_duration: 0.75,
        }
    }
}

impl SwingAssumption {
    /// The foot's peak speed assumed, `2 L / T_sw`, m/s (a smooth swing profile whose
    /// peak is twice its mean).
    pub fn peak_speed(&self) -> f64 {
        2.0 * self.stride_length / self.swing_duration
    }
}

/// `√(s² + 2m²)`: the per-axis bound of `|(A x)_i| / |x|` for a row of `A = S + M`.
fn row_bound(s: f64, m: f64) -> f64 {
    (s * s + 2.0 * m * m).sqrt()
}

/// The per-axis amplitudes of the accelerometer's gravity leakage on a platform about
/// body y, m/s² (module documentation, item 3): `g √(s² + m²)` on x and z, `g √2 m`
/// on y.
pub fn gravity_leakage_amplitude(spec: &ImuSpec) -> Vector3<f64> {
    let (s, m) = (spec.accel.scale_factor, spec.accel.misalignment);
    let off_axis = STANDARD_GRAVITY * s.hypot(m);
    Vector3::new(off_axis, STANDARD_GRAVITY * 2f64.sqrt() * m, off_axis)
}

/// The noise model of the 15-state filter for an IMU of `spec` at `sample_rate_hz`
/// on a platform turning about body y at `platform_rate` (rad/s; 0 for an IMU fixed
/// to the foot), walked with `swing` — items 1–5 of the module documentation:
///
/// - gyro ARW: the spec's density N_g;
/// - accelerometer VRW: `√(N_a² + N_sw² + N_mech²)` (swing leakage, mechanization);
/// - gyro bias: random walk of density `σ_GM √(2/τ)`;
/// - accelerometer bias: random walk of density `√(2 σ_GM²/τ + 2 · 0.7246 (κ a_i)² |Ω|)`
///   per axis, `a_i` of [`gravity_leakage_amplitude`], κ = [`ACCEL_LEAKAGE_MARGIN`].
pub fn honest_noise(
    spec: &ImuSpec,
    sample_rate_hz: f64,
    platform_rate: f64,
    swing: &SwingAssumption,
) -> ImuNoise<f64> {
    let in_run = |t: &TriadSpec| {
        if t.bias_instability > 0.0 {
            t.gauss_markov_sigma().powi(2) * 2.0 / t.bias_time_constant
        } else {
            0.0
        }
    };
    let q_gravity = gravity_leakage_amplitude(spec).map(|a| {
        let q = ACCEL_LEAKAGE_MARGIN * a;
        2.0 * SINUSOID_RANDOM_WALK_FACTOR * q * q * platform_rate.abs()
    });
    let (s_a, m_a) = (spec.accel.scale_factor, spec.accel.misalignment);
    let dv = row_bound(s_a, m_a) * swing.peak_speed();
    let n_swing = dv * (2.0 / swing.swing_duration).sqrt();
    let n_mech = MECHANIZATION_VRW_100HZ * (GX3_25_SAMPLE_RATE_HZ / sample_rate_hz).powi(2);
    let vrw = (spec.accel.noise_density.powi(2) + n_swing.powi(2) + n_mech.powi(2)).sqrt();
    let accel_in_run = in_run(&spec.accel);
    ImuNoise::isotropic(
        spec.gyro.noise_density,
        vrw,
        BiasModel::RandomWalk {
            density: Vector3::repeat(in_run(&spec.gyro).sqrt()),
        },
        BiasModel::RandomWalk {
            density: q_gravity.map(|q| (accel_in_run + q).sqrt()),
        },
    )
}

/// P0 for an IMU of `spec` on a platform about body y at `platform_rate` (rad/s): the
/// navigator's defaults for position, velocity and heading; tilt from the levelling
/// error of the accelerometer bias, `σ_b,a / g` (at least the default 0.5°); bias σ
/// the turn-on σ with the leakage bound in quadrature (module documentation, items
/// 2–3): gyro `max(s, m) |Ω|`, accelerometer the largest
/// [`gravity_leakage_amplitude`].
pub fn initial_uncertainty(spec: &ImuSpec, platform_rate: f64) -> InitialUncertainty {
    let g = STANDARD_GRAVITY;
    let d = InitialUncertainty::default();
    let (s_g, m_g) = (spec.gyro.scale_factor, spec.gyro.misalignment);
    let gyro_leak = s_g.max(m_g) * platform_rate.abs();
    let accel_leak = gravity_leakage_amplitude(spec).max();
    let accel_bias = spec.accel.turn_on_bias_sigma.hypot(accel_leak);
    InitialUncertainty {
        tilt: d.tilt.max(accel_bias / g),
        accel_bias,
        gyro_bias: spec.gyro.turn_on_bias_sigma.hypot(gyro_leak),
        ..d
    }
}

/// The per-sample ZARU σ of `spec` at `sample_rate_hz`: `√(N_g² f_s + q²/12)`, rad/s.
pub fn zaru_sigma(spec: &ImuSpec, sample_rate_hz: f64) -> f64 {
    let lsb = spec.gyro.lsb.unwrap_or(0.0);
    (spec.gyro.noise_density.powi(2) * sample_rate_hz + lsb * lsb / 12.0).sqrt()
}

/// The configuration shared by both setups of `spec` at `sample_rate_hz`.
fn base(spec: &ImuSpec, sample_rate_hz: f64, platform_rate: f64) -> NavigatorConfig {
    NavigatorConfig {
        noise: honest_noise(spec, sample_rate_hz, platform_rate, &SwingAssumption::default()),
        initial: initial_uncertainty(spec, platform_rate),
        imu_range: spec.gyro.range.zip(spec.accel.range),
        ..NavigatorConfig::default()
    }
}

/// An IMU of `spec` fixed to the foot at `sample_rate_hz`: the navigator's default
/// detector and ZUPT, no ZARU (the paper's non-rotating filter: heading and the
/// z-gyro bias unobservable), [`honest_noise`] at Ω = 0 and [`initial_uncertainty`].
pub fn foot(spec: &ImuSpec, sample_rate_hz: f64) -> NavigatorConfig {
    base(spec, sample_rate_hz, 0.0)
}

/// An IMU of `spec` at `sample_rate_hz` on a platform turning about body y at
/// `platform_rate` (rad/s; the rate is not given to the filter — the gyros measure
/// it), lever arm 0: the platform-compensated detector, the (plain) ZUPT, the
/// ZARU on body x and z with [`zaru_sigma`], [`honest_noise`] at Ω and
/// [`initial_uncertainty`].
pub fn rotating(spec: &ImuSpec, sample_rate_hz: f64, platform_rate: f64) -> NavigatorConfig {
    NavigatorConfig {
        platform: Some(Platform::default()),
        zaru_sigma: Some(zaru_sigma(spec, sample_rate_hz)),
        ..base(spec, sample_rate_hz, platform_rate)
    }
}

/// The gx3-25 fixed to the foot at 100 Hz ([`foot`] with [`ImuPreset::Gx3_25`]).
pub fn foot_gx3_25() -> NavigatorConfig {
    foot(&ImuPreset::Gx3_25.spec(), GX3_25_SAMPLE_RATE_HZ)
}

/// The gx3-25 on a platform turning about body y at `platform_rate` (rad/s, e.g.
/// 36 °/s = the simulated paper trial), lever arm 0, 100 Hz ([`rotating`] with
/// [`ImuPreset::Gx3_25`]).
pub fn rotating_gx3_25(platform_rate: f64) -> NavigatorConfig {
    rotating(&ImuPreset::Gx3_25.spec(), GX3_25_SAMPLE_RATE_HZ, platform_rate)
}

// ---------------------------------------------------------------------------------
// The committed settings of the shared walks' sensors.
// ---------------------------------------------------------------------------------

/// Everything needed to navigate a walk of one sensor: the detector and the filter,
/// as plain numbers with named fields (every value documented where it is set, in the
/// sensor's constructor). [`navigator_config`](Self::navigator_config) and
/// [`detector`](Self::detector) build the parts; [`navigator`](Self::navigator) the
/// navigator, aligned on the log's first still window.
///
/// One setting per sensor, the same for every walk of that sensor, never tuned on a
/// walk's truth (the PyShoe files' `G_shoe_opt` and friends are not read). The
/// detector ([`AdaptiveShoe`]) is the same for all four sensors — chosen by
/// leave-one-out on the three PyShoe trials and validated unchanged on the others —
/// except for its sample rate.
///
/// # Example
/// ```
/// use estim_aiding::setups::pyshoe_microstrain;
/// use estim_aiding::detector::ZeroVelocityDetector;
///
/// let setup = pyshoe_microstrain();
/// let detector = setup.detector()?;
/// assert_eq!(detector.latency(), 1 + 50); // W = 3, reach 0.25 s at 200 Hz
/// assert!(setup.navigator_config().zaru_sigma.is_some());
/// # Ok::<(), estim_aiding::detector::DetectorError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SensorSetup {
    /// A short name (`openshoe-adis16367`, `xio-ngimu`, `pyshoe-microstrain`,
    /// `dualfoot-mocap`).
    pub name: &'static str,
    /// The sensor's nominal sample rate, Hz (the detector's reach and the process
    /// noise densities are converted at it).
    pub sample_rate_hz: f64,
    /// The stance detector ([`AdaptiveShoe`]); its `sample_rate_hz` is the sensor's.
    pub detector: AdaptiveShoeParams,
    /// Process noise of the accelerometer, as OpenShoe states it: the per-sample σ,
    /// m/s² (density `σ / √f_s`, m/s/√s).
    pub accel_sigma_per_sample: f64,
    /// Process noise of the gyro, per-sample σ, rad/s (density `σ / √f_s`, rad/√s).
    pub gyro_sigma_per_sample: f64,
    /// ZUPT σ, m/s per NED axis.
    pub zupt_sigma: f64,
    /// ZARU per-sample σ, rad/s, or `None` for no ZARU.
    pub zaru_sigma: Option<f64>,
    /// The ZARU applies only below this detector statistic (the foot at rest, not
    /// rolling; [`NavigatorConfig::zaru_max_statistic`]).
    pub zaru_max_statistic: Option<f64>,
    /// P0 (biases as random constants: the in-run drift is negligible over these walks).
    pub initial: InitialUncertainty,
    /// The initial still period's length, s.
    pub alignment_duration: f64,
    /// χ² gate probability of the stance updates.
    pub gate_probability: f64,
    /// Largest position correction of a ZUPT recovery, m.
    pub max_recovery_position_correction: f64,
}

impl SensorSetup {
    /// The navigator configuration: the 15-state low-cost model with white process
    /// noise of densities `σ / √f_s` and random-constant biases, the ZUPT and (if set)
    /// the gated ZARU; its `detector` field is the same SHOE statistic at the fixed
    /// threshold γ_min (what [`AdaptiveShoe`] reduces to with κ and ρ off), replaced by
    /// [`detector`](Self::detector) in [`navigator`](Self::navigator).
    pub fn navigator_config(&self) -> NavigatorConfig {
        let root_rate = self.sample_rate_hz.abs().sqrt().max(f64::MIN_POSITIVE);
        let d = &self.detector;
        let fixed = crate::detector::Shoe::new(d.sigma_a, d.sigma_g, d.gravity)
            .and_then(|s| s.detector(d.window.max(1), d.gamma_min))
            .unwrap_or_else(|_| crate::detector::SlidingDetector::openshoe());
        let mut config = NavigatorConfig {
            detector: fixed,
            noise: ImuNoise::isotropic(
                self.gyro_sigma_per_sample / root_rate,
                self.accel_sigma_per_sample / root_rate,
                BiasModel::RandomConstant,
                BiasModel::RandomConstant,
            ),
            zupt_sigma: self.zupt_sigma,
            zaru_sigma: self.zaru_sigma,
            zaru_max_statistic: self.zaru_max_statistic,
            initial: self.initial,
            gate_probability: self.gate_probability,
            max_recovery_position_correction: self.max_recovery_position_correction,
            ..NavigatorConfig::default()
        };
        config.alignment.duration = self.alignment_duration;
        config
    }

    /// The stance detector, boxed for
    /// [`PedestrianNavigator::with_detector`](crate::PedestrianNavigator::with_detector).
    ///
    /// # Errors
    /// As [`AdaptiveShoeParams::validate`].
    pub fn detector(&self) -> Result<BoxedDetector, DetectorError> {
        let params = AdaptiveShoeParams {
            sample_rate_hz: self.sample_rate_hz,
            ..self.detector
        };
        Ok(Box::new(AdaptiveShoe::new(params)?))
    }

    /// The navigator for `log`, aligned on its first still window
    /// ([`PedestrianNavigator::from_log`](crate::PedestrianNavigator::from_log)),
    /// starting at `start` with heading `yaw` (rad), with this setup's detector.
    ///
    /// # Errors
    /// [`NavigatorError::Config`] for an invalid detector setting; as
    /// [`PedestrianNavigator::from_log`](crate::PedestrianNavigator::from_log).
    pub fn navigator(
        &self,
        log: &ImuLog<f64>,
        start: GeodeticPosition<f64>,
        yaw: f64,
    ) -> Result<DefaultNavigator, NavigatorError> {
        let detector = self
            .detector()
            .map_err(|_| NavigatorError::Config("invalid detector setting"))?;
        Ok(DefaultNavigator::from_log(self.navigator_config(), log, start, yaw)?.with_detector(detector))
    }
}

/// OpenShoe's per-sample process σ of the accelerometer (`settings.m`, `sigma_acc`
/// = 0.5 m/s²), used for every sensor below.
pub const OPENSHOE_ACCEL_SIGMA: f64 = 0.5;

/// OpenShoe's per-sample process σ of the gyro (`settings.m`, `sigma_gyro` = 0.5 °/s),
/// rad/s.
pub const OPENSHOE_GYRO_SIGMA: f64 = 0.5 * PI / 180.0;

/// The priors and limits every sensor shares: OpenShoe's initial σ (`settings.m`:
/// position and velocity 10⁻⁵, attitude 0.1°) and tight bias priors of 0.005 m/s² and
/// 0.005 °/s (the 15-state filter then behaves like OpenShoe's 9-state one where heading
/// and the z-gyro bias are unobservable, DESIGN §7); ZUPT σ 0.01 m/s (DESIGN §6); gate
/// p = 0.9999; a 1 s still start (the paper's).
fn shared(name: &'static str, sample_rate_hz: f64) -> SensorSetup {
    let deg = PI / 180.0;
    SensorSetup {
        name,
        sample_rate_hz,
        detector: AdaptiveShoeParams {
            sample_rate_hz,
            ..AdaptiveShoeParams::default()
        },
        accel_sigma_per_sample: OPENSHOE_ACCEL_SIGMA,
        gyro_sigma_per_sample: OPENSHOE_GYRO_SIGMA,
        zupt_sigma: crate::zupt::DEFAULT_ZUPT_SIGMA,
        zaru_sigma: None,
        zaru_max_statistic: None,
        initial: InitialUncertainty {
            position: 1e-5,
            velocity: 1e-5,
            tilt: 0.1 * deg,
            yaw: 0.1 * deg,
            accel_bias: 0.005,
            gyro_bias: 0.005 * deg,
        },
        alignment_duration: 1.0,
        gate_probability: 0.9999,
        max_recovery_position_correction: 1.0,
    }
}

/// With the gyro bias estimated from the still periods: a ZARU of the sensor's
/// per-sample gyro σ, applied only where the SHOE statistic is below `max_statistic`,
/// and the gyro-bias prior opened to DESIGN §6's 0.3 °/s so that it can move.
fn with_zaru(setup: SensorSetup, sigma_deg_s: f64, max_statistic: f64) -> SensorSetup {
    let deg = PI / 180.0;
    SensorSetup {
        zaru_sigma: Some(sigma_deg_s * deg),
        zaru_max_statistic: Some(max_statistic),
        initial: InitialUncertainty {
            gyro_bias: 0.3 * deg,
            ..setup.initial
        },
        ..setup
    }
}

/// The OpenShoe unit (Analog Devices ADIS16367, 820 Hz, ±1200 °/s, ±18 g;
/// `../shared/data/openshoe-adis16367-820hz/SOURCE.md`): the shared detector and
/// priors, no ZARU. A ZARU gated at 1.5–3× the still level of its statistic
/// (≈ 300: per-sample noise 0.72 °/s and 0.076 m/s² on the still start, the
/// datasheet's 0.8 °/s and 9 mg) changed the closure by < 0.03 %, so it is left out.
pub fn openshoe_adis16367() -> SensorSetup {
    shared("openshoe-adis16367", 820.0)
}

/// The x-io NGIMU on a foot (`../shared/data/xio-ngimu-400hz/SOURCE.md`, ~400 Hz; the
/// files average 397.5 Hz): the shared detector and priors, no ZARU (with one the short
/// loop closed 0.26–0.28 % instead of 0.12 %), and a ZUPT recovery that may move the
/// position 0.5 m at most (the forced-ZUPT jump it guards against was 23.7 m on the
/// long walk with an earlier detector).
///
/// Replaces the earlier setting (SHOE σ_g = 0.5 °/s, γ = 5·10⁴ chosen on the short
/// walk), which closed the short loop to 0.13 % and the long one to 0.69 %.
pub fn xio_ngimu() -> SensorSetup {
    SensorSetup {
        max_recovery_position_correction: 0.5,
        ..shared("xio-ngimu", 400.0)
    }
}

/// The MicroStrain unit of the PyShoe VICON trials (3DM-GX3-25 likely, 200 Hz;
/// `../shared/data/pyshoe-vicon-200hz/SOURCE.md`): the shared detector and priors, a
/// 0.5 s still start (the trials stand still for 1–1.6 s), and the gyro bias estimated
/// at rest: ZARU σ 0.5 °/s (the per-sample gyro σ on the trials' still starts,
/// 0.46–0.58 °/s), applied below a statistic of 150 (its still level: per-sample
/// noise 0.02–0.04 m/s² and 0.46–0.58 °/s give `(3W−2)/W (s_f/σ_a)² + 3 (s_ω/σ_g)²`
/// ≈ 75–140; the trials met their targets for gates of 75–600).
pub fn pyshoe_microstrain() -> SensorSetup {
    SensorSetup {
        alignment_duration: 0.5,
        ..with_zaru(shared("pyshoe-microstrain", 200.0), 0.5, 150.0)
    }
}

/// The unnamed 60 Hz unit of the dual-foot recording
/// (`../shared/data/dualfoot-mocap-60hz/SOURCE.md`): the shared detector and priors and
/// the gyro bias estimated at rest: ZARU σ 0.7 °/s (per-sample gyro σ on its still
/// start), applied below a statistic of 200 (its still level,
/// `(3W−2)/W (s_f/σ_a)² + 3 (s_ω/σ_g)²` ≈ 200 from 0.70 °/s and 0.048 m/s²; the
/// dual-foot walk met its target for gates of 125–350). Without it the heading drifts −16° in the 2-minute walk (a z-gyro
/// bias of ≈ 0.13 °/s, unobservable under ZUPT alone) and rmse_m is 0.26 m.
pub fn dualfoot_mocap() -> SensorSetup {
    with_zaru(shared("dualfoot-mocap", 60.0), 0.7, 200.0)
}
