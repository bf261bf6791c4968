//! `estim observability`: the paper's observability argument (eqs. 7–13) computed —
//! rank, smallest singular values and the named unobservable directions of the
//! 15-state low-cost phi-angle error model under ZUPT, for a stationary IMU and a
//! walking foot, with the platform still, turning about body y, about body z (the
//! negative control) and about two axes.
//!
//! # Set-up
//! - Error state `(δp_N, δp_E, δp_D, δv_N, δv_E, δv_D, φ_N, φ_E, φ_D, b_ax … b_gz)`;
//!   Φ and Q_d from [`PhiAngleModel::discrete`] linearised on the exact nominal
//!   trajectory (Earth terms off, the paper's eqs. 5 and 11).
//! - **Stationary**: the IMU at rest, level, 0.1 s steps, a ZUPT every step, 60 s.
//! - **Walking**: estim-sensors' simulated foot on the 18.2 m square (one lap, ≈ 60 s,
//!   100 Hz), a ZUPT at every stance sample (truth labels), the platform composed onto
//!   the foot analytically: `C_b^n = C_f^n C_b^f(t)`, `ω_nb^b = C_f^b ω_nf^f + ω_fb^b`,
//!   `f^b = C_f^b f^f`.
//! - Platforms: none; body y at Ω; body z at Ω; dual-axis = `C_b^f = R_x(Ω t/2) R_y(Ω t)`
//!   (y at Ω, carried about x at Ω/2).
//! - The analysis is in units of the prior standard deviations (the rotating setup's
//!   P0), rows whitened by the ZUPT σ; a direction is unobservable when its singular
//!   value is below `τ σ_max` with the relative tolerance τ (`--tolerance`, default
//!   1e-6: "practically unobservable"; the exact null space of the stationary cases is
//!   at rounding level).

use std::io::Write as _;

use clap::Args;
use estim::core::observability::{LinearisedTrajectory, ObservabilityOptions, ObservabilityReport};
use estim::models::strapdown::{ImuInterval, ImuRates};
use estim::models::{BiasModel, GeodeticPosition, ImuNoise, InsState, LocalNed, PhiAngleModel};
use estim::sensors::simulator::Scenario;
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, UnitQuaternion, Vector3};
use serde::Serialize;

use super::CliError;

const DEG: f64 = std::f64::consts::PI / 180.0;
const G: f64 = 9.80665;
const ZUPT_SIGMA: f64 = 0.01;

/// State names, in the error-state order.
pub const NAMES: [&str; 15] = [
    "δp_N", "δp_E", "δp_D", "δv_N", "δv_E", "δv_D", "φ_N", "φ_E", "φ_D", "b_ax", "b_ay", "b_az", "b_gx",
    "b_gy", "b_gz",
];

/// Options of `estim observability`.
#[derive(Debug, Clone, Args)]
pub struct ObservabilityArgs {
    /// Platform rate, deg/s.
    #[arg(long, value_name = "DEG_S", default_value_t = 36.0)]
    pub rotation_rate: f64,
    /// Duration of the stationary segments, s.
    #[arg(long, value_name = "S", default_value_t = 60.0)]
    pub duration: f64,
    /// Relative rank tolerance τ.
    #[arg(long, value_name = "TAU", default_value_t = 1e-6)]
    pub tolerance: f64,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// The platform motions analysed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Rotation {
    /// The platform still.
    None,
    /// About body y.
    AboutY,
    /// About body z (negative control).
    AboutZ,
    /// About y, carried about x at half the rate.
    DualAxis,
}

impl Rotation {
    /// All four, in report order.
    pub const ALL: [Rotation; 4] = [
        Rotation::None,
        Rotation::AboutY,
        Rotation::AboutZ,
        Rotation::DualAxis,
    ];

    /// The name as in the table.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::AboutY => "about y",
            Self::AboutZ => "about z (control)",
            Self::DualAxis => "dual axis (y, x)",
        }
    }

    /// `C_b^f(t)` and `ω_fb^b(t)` for rate `w`.
    fn platform(self, w: f64, t: f64) -> (UnitQuaternion<f64>, Vector3<f64>) {
        let r = |axis: Vector3<f64>, a: f64| {
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), a)
        };
        match self {
            Self::None => (UnitQuaternion::identity(), Vector3::zeros()),
            Self::AboutY => (r(Vector3::y(), w * t), Vector3::y() * w),
            Self::AboutZ => (r(Vector3::z(), w * t), Vector3::z() * w),
            Self::DualAxis => {
                let inner = r(Vector3::y(), w * t);
                let outer = r(Vector3::x(), 0.5 * w * t);
                (
                    outer * inner,
                    inner.inverse_transform_vector(&(Vector3::x() * 0.5 * w)) + Vector3::y() * w,
                )
            }
        }
    }
}

/// One analysed case.
#[derive(Debug, Clone, Serialize)]
pub struct Case {
    /// `stationary` or `walking`.
    pub segment: &'static str,
    /// The platform motion.
    pub rotation: Rotation,
    /// Numerical rank (of 15).
    pub rank: usize,
    /// The four smallest singular values (scaled, whitened), ascending.
    pub smallest_singular_values: Vec<f64>,
    /// The unobservable directions, readable (`name(weight) …`).
    pub unobservable_directions: Vec<String>,
    /// Per state, the unobservable fraction ∈ [0, 1] of φ_D and b_gz.
    pub yaw_unobservable_fraction: f64,
    /// The same for b_gz.
    pub zgyro_bias_unobservable_fraction: f64,
    /// The same for the accelerometer bias along body y.
    pub accel_y_unobservable_fraction: f64,
    /// Degree of observability over the segment: posterior over prior σ of the
    /// initial φ_D (the covariance recursion from the prior, 1 = nothing learnt).
    pub yaw_sigma_ratio: f64,
    /// The same for b_gz.
    pub zgyro_bias_sigma_ratio: f64,
}

fn model() -> Result<PhiAngleModel<f64>, CliError> {
    let noise = ImuNoise::isotropic(
        0.03 * DEG,
        80e-6 * G,
        BiasModel::RandomConstant,
        BiasModel::RandomConstant,
    );
    PhiAngleModel::low_cost(noise).map_err(|e| CliError::InvalidOption {
        option: "observability",
        reason: e.to_string(),
    })
}

fn prior_sd() -> DVector<f64> {
    let s = [
        0.1,
        0.1,
        0.1,
        0.05,
        0.05,
        0.05,
        0.5 * DEG,
        0.5 * DEG,
        1.0 * DEG,
        0.1,
        0.1,
        0.1,
        0.25 * DEG,
        0.25 * DEG,
        0.25 * DEG,
    ];
    DVector::from_row_slice(&s)
}

fn zupt_h() -> (SMatrix<f64, 3, 15>, Matrix3<f64>) {
    let mut h = SMatrix::<f64, 3, 15>::zeros();
    h.fixed_view_mut::<3, 3>(0, InsState::<f64>::VEL.start)
        .copy_from(&Matrix3::identity());
    (h, Matrix3::identity() * ZUPT_SIGMA * ZUPT_SIGMA)
}

fn fail(e: impl std::fmt::Display) -> CliError {
    CliError::InvalidOption {
        option: "observability",
        reason: e.to_string(),
    }
}

/// The linearised stationary segment: ZUPT every 0.1 s over `duration`.
fn stationary(rotation: Rotation, w: f64, duration: f64) -> Result<LinearisedTrajectory<f64>, CliError> {
    let model = model()?;
    let dt = 0.1;
    let steps = (duration / dt).round().max(1.0) as usize;
    let position = GeodeticPosition::from_degrees(52.94, -1.19, 50.0);
    let rates = |t: f64| {
        let (q_bf, w_b) = rotation.platform(w, t);
        ImuRates::new(w_b, q_bf.inverse_transform_vector(&Vector3::new(0.0, 0.0, -G)))
    };
    let (h, r) = zupt_h();
    let mut traj = LinearisedTrajectory::new(NAMES).map_err(fail)?;
    for k in 0..=steps {
        let t = k as f64 * dt;
        let x = InsState::new(position, Vector3::zeros(), rotation.platform(w, t).0);
        traj.observe(&h, &r).map_err(fail)?;
        if k < steps {
            let (phi, q) = model
                .discrete(&x, &ImuInterval::new(rates(t), rates(t + dt)), dt)
                .map_err(fail)?;
            traj.propagate(&phi, &q).map_err(fail)?;
        }
    }
    Ok(traj)
}

/// The linearised walking segment: one lap of the simulated square, ZUPT at stance.
fn walking(rotation: Rotation, w: f64) -> Result<LinearisedTrajectory<f64>, CliError> {
    let model = model()?;
    let scenario = Scenario::square_walk().build()?;
    let ned = LocalNed::new(*scenario.origin());
    let (h, r) = zupt_h();
    let mut traj = LinearisedTrajectory::new(NAMES).map_err(fail)?;
    let samples: Vec<_> = scenario.samples().collect();
    let compose = |s: &estim::sensors::simulator::TruthSample| {
        let (q_bf, w_fb) = rotation.platform(w, s.t);
        let q_bn = s.q_bn * q_bf;
        let omega = q_bf.inverse_transform_vector(&s.omega_ib_b) + w_fb;
        let f = q_bf.inverse_transform_vector(&s.f_ib_b);
        (q_bn, ImuRates::new(omega, f))
    };
    for (k, s) in samples.iter().enumerate() {
        let (q_bn, rates) = compose(s);
        if s.stance {
            traj.observe(&h, &r).map_err(fail)?;
        }
        if let Some(next) = samples.get(k + 1) {
            let x = InsState::new(ned.to_geodetic(&s.p_n), s.v_n, q_bn);
            let (_, rates_next) = compose(next);
            let (phi, q) = model
                .discrete(&x, &ImuInterval::new(rates, rates_next), next.t - s.t)
                .map_err(fail)?;
            traj.propagate(&phi, &q).map_err(fail)?;
        }
    }
    Ok(traj)
}

fn case(
    segment: &'static str,
    rotation: Rotation,
    traj: &LinearisedTrajectory<f64>,
    report: &ObservabilityReport<f64>,
) -> Case {
    let p0 = DMatrix::from_diagonal(&prior_sd().map(|s| s * s));
    let dof = traj.degree_of_observability(&p0).ok();
    let ratio = |n: &str| {
        dof.as_ref()
            .and_then(|d| d.initial_of(n))
            .map_or(f64::NAN, |v| v.max(0.0).sqrt())
    };
    let mut sv: Vec<f64> = report.singular_values.iter().copied().collect();
    sv.sort_by(f64::total_cmp);
    sv.truncate(4);
    let frac = |n: &str| report.unobservable_fraction_of(n).unwrap_or(f64::NAN);
    Case {
        segment,
        rotation,
        rank: report.rank,
        smallest_singular_values: sv,
        unobservable_directions: report
            .unobservable_directions
            .iter()
            .map(|d| d.to_string())
            .collect(),
        yaw_unobservable_fraction: frac("φ_D"),
        zgyro_bias_unobservable_fraction: frac("b_gz"),
        accel_y_unobservable_fraction: frac("b_ay"),
        yaw_sigma_ratio: ratio("φ_D"),
        zgyro_bias_sigma_ratio: ratio("b_gz"),
    }
}

/// Every case at `rate` (rad/s), stationary segments of `duration` s, tolerance `tau`.
///
/// # Errors
/// Analysis failures (as [`CliError::InvalidOption`]) and the simulator's.
pub fn cases(rate: f64, duration: f64, tau: f64) -> Result<Vec<Case>, CliError> {
    let options = ObservabilityOptions {
        relative_tolerance: Some(tau),
        ..ObservabilityOptions::scaled(prior_sd())
    };
    let mut out = Vec::new();
    for rotation in Rotation::ALL {
        let t = stationary(rotation, rate, duration)?;
        let s = t.analyse(&options).map_err(fail)?;
        out.push(case("stationary", rotation, &t, &s));
    }
    for rotation in Rotation::ALL {
        let t = walking(rotation, rate)?;
        let s = t.analyse(&options).map_err(fail)?;
        out.push(case("walking", rotation, &t, &s));
    }
    Ok(out)
}

/// The default cases (36 °/s, 60 s, τ = 1e-6), as the trial report shows them.
///
/// # Errors
/// As [`cases`].
pub fn standard_cases() -> Result<Vec<Case>, CliError> {
    cases(36.0 * DEG, 60.0, 1e-6)
}

/// The claims of the issue, checked on `cases`: (claim, holds).
///
/// Stationary: by rank (the null space is exact). Walking: the foot's own pitch swing
/// already turns body z through the horizontal, so b_gz is never exactly unobservable
/// there and yaw's numerical rank depends on the discretisation; the walking claims
/// use the degree of observability (posterior/prior σ of the initial state over the
/// segment) instead: rotation about y must shrink the b_gz σ ratio at least
/// [`WALKING_GAIN`]-fold relative to no rotation, rotation about z must not, and yaw
/// must stay unobservable (σ ratio ≥ 0.99) in every case.
pub fn claims(cases: &[Case]) -> Vec<(String, bool)> {
    let get = |seg: &str, r: Rotation| cases.iter().find(|c| c.segment == seg && c.rotation == r);
    let mut out = Vec::new();
    if let (Some(none), Some(y), Some(z)) = (
        get("stationary", Rotation::None),
        get("stationary", Rotation::AboutY),
        get("stationary", Rotation::AboutZ),
    ) {
        out.push((
            format!(
                "stationary, no rotation: the unobservable directions include yaw (φ_D) and b_gz (fractions {:.2}, {:.2}; rank {})",
                none.yaw_unobservable_fraction, none.zgyro_bias_unobservable_fraction, none.rank
            ),
            none.yaw_unobservable_fraction > 0.9 && none.zgyro_bias_unobservable_fraction > 0.9,
        ));
        out.push((
            format!(
                "stationary, rotation about y removes the b_gz direction (fraction {:.2}, rank {})",
                y.zgyro_bias_unobservable_fraction, y.rank
            ),
            y.zgyro_bias_unobservable_fraction < 0.1,
        ));
        out.push((
            format!(
                "stationary, rotation about z does not (fraction {:.2}, rank {})",
                z.zgyro_bias_unobservable_fraction, z.rank
            ),
            z.zgyro_bias_unobservable_fraction > 0.9,
        ));
    }
    if let (Some(none), Some(y), Some(z)) = (
        get("walking", Rotation::None),
        get("walking", Rotation::AboutY),
        get("walking", Rotation::AboutZ),
    ) {
        out.push((
            format!(
                "walking, rotation about y: b_gz σ ratio ≥ {WALKING_GAIN}× smaller than without rotation ({:.3} vs {:.3})",
                y.zgyro_bias_sigma_ratio, none.zgyro_bias_sigma_ratio
            ),
            y.zgyro_bias_sigma_ratio * WALKING_GAIN <= none.zgyro_bias_sigma_ratio,
        ));
        out.push((
            format!(
                "walking, rotation about z: not ({:.3} vs {:.3})",
                z.zgyro_bias_sigma_ratio, none.zgyro_bias_sigma_ratio
            ),
            z.zgyro_bias_sigma_ratio * WALKING_GAIN > none.zgyro_bias_sigma_ratio,
        ));
    }
    let yaw: Vec<&Case> = cases.iter().collect();
    if !yaw.is_empty() {
        let worst = yaw
            .iter()
            .map(|c| c.yaw_sigma_ratio)
            .fold(f64::INFINITY, f64::min);
        out.push((
            format!("yaw stays unobservable under ZUPT in every case (smallest φ_D σ ratio {worst:.3})"),
            worst >= 0.99,
        ));
    }
    out
}

/// How much smaller the b_gz posterior/prior σ ratio must be with rotation about y than
/// without, walking, for the walking claim ([`claims`]).
pub const WALKING_GAIN: f64 = 5.0;

/// The table (markdown) of `cases` with the claims.
pub fn markdown(cases: &[Case]) -> String {
    let mut m = String::from(
        "| segment | rotation | rank /15 | smallest singular values | unobservable fraction φ_D, b_gz, b_ay | σ_post/σ_prior φ_D, b_gz | unobservable directions |\n| --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for c in cases {
        let sv: Vec<String> = c
            .smallest_singular_values
            .iter()
            .map(|v| format!("{v:.1e}"))
            .collect();
        m.push_str(&format!(
            "| {} | {} | {} | {} | {:.2}, {:.2}, {:.2} | {:.3}, {:.3} | {} |\n",
            c.segment,
            c.rotation.name(),
            c.rank,
            sv.join(", "),
            c.yaw_unobservable_fraction,
            c.zgyro_bias_unobservable_fraction,
            c.accel_y_unobservable_fraction,
            c.yaw_sigma_ratio,
            c.zgyro_bias_sigma_ratio,
            c.unobservable_directions.join("; ")
        ));
    }
    m.push('\n');
    for (claim, holds) in claims(cases) {
        m.push_str(&format!("- {} {claim}\n", if holds { "✔" } else { "✘ fails:" }));
    }
    m
}

#[derive(Serialize)]
struct Output<'a> {
    rotation_rate_deg_s: f64,
    stationary_duration_s: f64,
    relative_tolerance: f64,
    cases: &'a [Case],
    claims: Vec<(String, bool)>,
}

/// Runs `estim observability`.
///
/// # Errors
/// Invalid options; analysis failures.
pub fn run(args: &ObservabilityArgs) -> Result<(), CliError> {
    if !(args.rotation_rate.is_finite() && args.rotation_rate != 0.0) {
        return Err(CliError::InvalidOption {
            option: "--rotation-rate",
            reason: "must be finite and non-zero".into(),
        });
    }
    if !(args.duration.is_finite() && args.duration > 0.0) {
        return Err(CliError::InvalidOption {
            option: "--duration",
            reason: "must be a finite time > 0 s".into(),
        });
    }
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        return Err(CliError::InvalidOption {
            option: "--tolerance",
            reason: "must be finite and >= 0".into(),
        });
    }
    let cases = cases(args.rotation_rate * DEG, args.duration, args.tolerance)?;
    let mut out = std::io::stdout().lock();
    if args.json {
        let o = Output {
            rotation_rate_deg_s: args.rotation_rate,
            stationary_duration_s: args.duration,
            relative_tolerance: args.tolerance,
            claims: claims(&cases),
            cases: &cases,
        };
        let text = serde_json::to_string(&o).map_err(|source| CliError::Json {
            path: "<stdout>".into(),
            source,
        })?;
        let _ = writeln!(out, "{text}");
    } else {
        let _ = write!(out, "{}", markdown(&cases));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stationary_claims_hold() {
        let options = ObservabilityOptions {
            relative_tolerance: Some(1e-6),
            ..ObservabilityOptions::scaled(prior_sd())
        };
        let mut cs = Vec::new();
        for r in [Rotation::None, Rotation::AboutY, Rotation::AboutZ] {
            let t = stationary(r, 36.0 * DEG, 30.0).unwrap();
            let rep = t.analyse(&options).unwrap();
            cs.push(case("stationary", r, &t, &rep));
        }
        assert_eq!(cs[0].rank, 8, "{cs:?}");
        assert!(cs[0].zgyro_bias_unobservable_fraction > 0.99);
        assert!(cs[1].zgyro_bias_unobservable_fraction < 0.01, "{cs:?}");
        assert!(cs[2].zgyro_bias_unobservable_fraction > 0.99);
        assert!(claims(&cs).iter().all(|(_, h)| *h), "{:?}", claims(&cs));
    }

    #[test]
    fn dual_axis_rate_is_the_derivative_of_the_attitude() {
        let (w, t, h) = (0.6, 1.3, 1e-6);
        let (q0, omega) = Rotation::DualAxis.platform(w, t);
        let (q1, _) = Rotation::DualAxis.platform(w, t + h);
        let numeric = (q0.inverse() * q1).scaled_axis() / h;
        assert!((numeric - omega).norm() < 1e-5, "{numeric} vs {omega}");
    }
}
