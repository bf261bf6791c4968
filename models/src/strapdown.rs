//! Strapdown INS mechanization in the local-level NED frame: one step
//! `x_{k+1} = step(config, x_k, imu, Δt)` over an IMU interval, with a coning-corrected
//! attitude update, rotation- and sculling-compensated velocity, and trapezoidal
//! position in curvilinear coordinates.
//!
//! # Frames, inputs, units
//! Body frame b = IMU sensing axes; nav frame n = local-level NED at the current
//! position; e = Earth-fixed, i = inertial. The IMU gives the body turn rate
//! relative to inertial space `ω_ib^b` (rad/s) and the specific force
//! `f_ib^b = C_n^b (a^n − g^n)` (m/s²; at rest and level ≈ (0, 0, −g)). An
//! [`ImuInterval`] holds the samples at both ends of one step; between them both vary
//! **linearly in time** (the input model all formulas below are exact for, to second
//! order). Any Δt > 0, irregular steps included.
//!
//! # Two input forms: rate samples and integrated increments
//! [`step`] takes any [`StrapdownInput`]; estim-models implements it for
//!
//! - [`ImuInterval`] — rate samples `ω̃`, `f̃` at both ends of the step (the classical
//!   two-sample algorithm below, steps 0–3);
//! - [`ImuIncrements`] — what an *integrating* IMU outputs for each interval (e.g. the
//!   paper's MicroStrain 3DM-GX3-25, ADIS parts in delta-angle mode): the coning-
//!   compensated attitude increment `Δθ̃`, the rotation vector of the body's inertial
//!   attitude change `C_{b(t_k)}^{b(t_{k+1})}` (rad), and the rotation- and
//!   sculling-compensated velocity increment `Δṽ_b = ∫ C_{b(t)}^{b(t_k)} f_ib^b dt`
//!   resolved in the start-of-interval body frame held fixed in inertial space (m/s).
//!   The IMU has integrated the motion at its internal rate, so nothing about the
//!   motion within the interval is lost: attitude and velocity are then exact for any
//!   motion (the only approximation left is the trapezoidal position step, whose
//!   error telescopes), where rate samples at 100 Hz cannot resolve a foot swing
//!   (estim-sensors' `tests/simulator_mechanization.rs`: metres against millimetres
//!   over a 60 s lap).
//!
//! The trait is the seam between the two: it gives the bias- (and scale-) corrected
//! input ([`StrapdownInput::corrected`], [`StrapdownInput::bias_corrected`]), the
//! body-frame increments the step integrates ([`StrapdownInput::body_increments`]) and
//! the interval-mean rates the error model linearises at
//! ([`StrapdownInput::mean_rates`]). A trait, rather than an enum input, keeps every
//! existing signature (`ImuInterval` stays the input type of the rate-sample models)
//! while letting a model fix its input form at compile time (the error models are
//! generic over it, [`ImuInterval`] by default), and
//! lets a user add another form (e.g. multi-sample rates) without touching the models.
//!
//! **Increments** (bias correction, with the state's bias estimates constant over the
//! interval, as the error model assumes; optional per-axis scale correction
//! `D = (I + Ŝ)⁻¹`, D = I without scale-factor states; Groves 2013 §5.5 for the
//! increment form):
//!
//! `α = D_g (Δθ̃ − b̂_g Δt)`,  `Δv' = D_a (Δṽ_b − (I + ½[Δθ̃×]) b̂_a Δt)`,
//! `Δv_b = Δv' − ½(Δθ̃ − α) × Δv'`.
//!
//! The gyro bias adds `b_g Δt` to the rotation vector to second order (the coning
//! terms it makes, `½∫α×b` and `½∫δα×ω`, cancel). The accelerometer bias, constant in
//! the turning body, was integrated by the IMU with its own attitude increment Δθ̃ into
//! `∫ C̃_{b(t)}^{b(t_k)} b_a dt = (I + ½[Δθ̃×]) b_a Δt` (second order) — the same
//! rotation compensation the rate form applies to its bias-corrected samples. The IMU
//! also rotated the true velocity increment with its own, erroneous attitude (rotation
//! compensation `½Δθ̃ × Δv`); the last term redoes that with the corrected α (the rate
//! form's sculling formula does the same implicitly, since it is evaluated at the
//! corrected rates). Together they make the bias and scale-factor Jacobians of the
//! step those of the error model (mid-interval attitude for δb_a, `½Ĉ[f×]D_gΔt²` for
//! δv–δb_g), since the mechanization, as in the rate form, only ever sees corrected
//! quantities. What is neglected: bias changes within the interval; third-order
//! terms such as `(1/6)[α×]² b_a Δt` (10⁻³ of the bias term at α = 0.08 rad, a 450 °/s
//! swing at 100 Hz) and products of the corrections `(Δθ̃ − α)`; and, with scale
//! factors, terms of order `Ŝ α` (an IMU that scales its rates before its own coning
//! and sculling integration, rather than its increments after). estim-sensors'
//! increment error model is the inverse of these formulas to second order.
//!
//! With Earth rate or transport rate enabled, the nav frame turns at ω_in over the
//! step; with `ω_in^b = C_n^b(t_k) ω_in^n` held constant over it (Groves §5.5.1–5.5.2,
//! in rotation-vector form):
//!
//! `Exp(α_nb) = Exp(−φ) Exp(α)`,  `Δv_b ← J_l(φ)⁻¹ Δv_b = Δv_b − ½ φ × Δv_b + (1/12) φ × (φ × Δv_b)`,
//! `φ = ω_in^b Δt`
//!
//! (J_l the left Jacobian of SO(3), its inverse to second order; φ ≈ 7·10⁻⁷ rad at
//! 100 Hz). The attitude update is then exact for constant ω_in; the velocity
//! conversion from the inertially fixed to the nav-fixed start frame is exact for a
//! specific force constant in n over the step (a stationary IMU), first order in φ
//! otherwise. [`SpecificForceInterpolation`] does not apply to increments.
//! Everything after step 0–3 (velocity and position updates) is common to both forms.
//!
//! # The step (all sources: Groves, *Principles of GNSS, Inertial, and Multisensor
//! Integrated Navigation Systems*, 2nd ed., 2013, ch. 5; Savage, "Strapdown inertial
//! navigation integration algorithm design", parts 1–2, J. Guidance, Control, and
//! Dynamics 21(1)–(2), 1998)
//!
//! The rate-sample form ([`ImuInterval`]):
//!
//! 0. **Bias correction**: `ω_j = ω̃_j − b_g`, `f_j = f̃_j − b_a` at both ends j = 0, 1.
//! 1. **Earth terms** at the start of the interval (Groves eqs. 2.123, 5.44), each
//!    zero unless enabled: `ω_ie^n = Ω_ie (cos L, 0, −sin L)`,
//!    `ω_en^n = (v_E/(R_E+h), −v_N/(R_N+h), −v_E tan L/(R_E+h))`,
//!    `ω_in^n = ω_ie^n + ω_en^n`.
//! 2. **Attitude.** The attitude kinematics `Ċ_b^n = C_b^n [ω_ib^b×] − [ω_in^n×] C_b^n`
//!    (Groves §5.4.1) are written as `Ċ_b^n = C_b^n [ω_nb^b×]` with the body rate
//!    relative to the nav frame `ω_nb^b = ω_ib^b − C_n^b ω_in^n`. At the ends:
//!    `ω_nb,0 = ω_0 − C_n^b(k) ω_in^n` and `ω_nb,1 = ω_1 − Δ_ibᵀ C_n^b(k) ω_in^n`, where
//!    `Δ_ib = Exp(α_ib)` is the body's inertial rotation over the step (α_ib from ω_0,
//!    ω_1 by the coning formula below). The second is exact for ω_in^n constant over
//!    the step, because a rotation about ω_in leaves ω_in unchanged. Then, with ω_nb
//!    linear in between, the rotation vector with the **coning correction** (Bortz
//!    equation `α̇ = ω + ½ α × ω + …` integrated for a linearly varying rate;
//!    Savage part 1; Groves §5.5.1) is
//!
//!    `α = ½(ω_nb,0 + ω_nb,1) Δt + (1/12)(ω_nb,0 × ω_nb,1) Δt²`,
//!
//!    and `q_bn(k+1) = q_bn(k) ⊗ Exp(α)`, renormalised. Subtracting the nav-frame rate
//!    in the body before integrating keeps a stationary INS a fixed point to rounding
//!    of the small rates (not of the unit quaternion): the errors of the linear-ω_nb
//!    approximation are O(‖ω_ib‖² ‖ω_in‖ Δt³) per step.
//! 3. **Velocity.** The specific-force increment in the body frame at the start of the
//!    step (fixed relative to n), `Δv_b = ∫ Δ_nb(τ) f(τ) dτ`, to second order
//!    (`Δ_nb(τ) ≈ I + [θ(τ)×]`, `θ(τ) = ∫₀^τ ω_nb`), for linear ω_nb and f:
//!
//!    `Δv_b = Δv + ½ α₁ × Δv + (1/12)(ω_nb,0 × f_1 − ω_nb,1 × f_0) Δt²`,
//!    `Δv = ½(f_0 + f_1) Δt`, `α₁ = ½(ω_nb,0 + ω_nb,1) Δt`
//!
//!    — the rotation compensation ½ α₁ × Δv (Groves §5.5.2; Savage part 1) and the
//!    sculling term (Savage part 1, specialised to linear ω and f; derivation:
//!    `∫θ × f = Δt²[⅛ ω₀×f₀ + 5/24 ω₀×f₁ + 1/24 ω₁×f₀ + ⅛ ω₁×f₁]`). With
//!    [`SpecificForceInterpolation::Navigation`] the specific force is instead taken
//!    linear *in the navigation frame*, `Δv_b = ½(f_0 + Exp(α) f_1) Δt` (exact for a
//!    fixed nav-frame specific force seen by a rotating body, e.g. gravity on a
//!    spinning IMU platform). Then (Groves eq. 5.54, Earth terms at the start):
//!
//!    `v_n(k+1) = v_n(k) + C_b^n(k) Δv_b + [g^n(L, h) − (2 ω_ie^n + ω_en^n) × v_n(k)] Δt`,
//!
//!    the Coriolis/transport term included when [`StrapdownConfig::coriolis`] is set
//!    (with whichever of ω_ie, ω_en are enabled).
//! 4. **Position**, trapezoidal in curvilinear coordinates (Groves eq. 5.56):
//!
//!    `h⁺ = h − ½Δt (v_D + v_D⁺)`,
//!    `L⁺ = L + ½Δt (v_N/(R_N(L) + h) + v_N⁺/(R_N(L) + h⁺))`,
//!    `λ⁺ = λ + ½Δt (v_E/((R_E(L) + h) cos L) + v_E⁺/((R_E(L⁺) + h⁺) cos L⁺))`.
//!
//! # Accuracy of the linear-input model on a rotating body
//! A specific force fixed in n (gravity) seen by a body turning at a constant rate ω
//! is *not* linear in the body frame over a step. With
//! [`SpecificForceInterpolation::Body`] (the default, the textbook form above) the
//! step then over-integrates it by the factor `1 + (ωΔt)²/12`, a spurious
//! acceleration `(ωΔt)²/12 · g` along −g (up): 3.2·10⁻⁵ m/s² at 36 °/s and
//! 8.1·10⁻⁴ m/s² at 180 °/s, at 100 Hz (it falls with the square of the sample
//! interval), plus `(ωΔt)³/12 · g` along `ω^n × g^n` (horizontal, 2.5·10⁻⁵ m/s² at
//! 180 °/s). The attitude is unaffected (exact for a constant rate). [`SpecificForceInterpolation::Navigation`] is exact for
//! that case and differs from the textbook form only in the second-order term
//! `(1/6)(ω × Δf) Δt` — it is the better choice for a fast-rotating IMU whose specific
//! force is dominated by gravity; the textbook form is better for sculling-type
//! motion (oscillating rate and acceleration in the body).
//!
//! Likewise for the attitude: the coning term is exact (to second order) for a rate
//! that *is* linear over the step; for sampled rates of real motion the linear
//! interpolation itself dominates. Classical coning at frequency Ω and half-angle β
//! leaves a drift of `Ω (1 − cos β)(ΩΔt)²/6` rad/s (measured to 1 % in the tests;
//! 1.6·10⁻⁵ rad/s for β = 5°, Ω = 2π rad/s at 100 Hz), half that of the same
//! integrator without the coning term.
//!
//! The function is pure, generic over the scalar and allocation-free.

use nalgebra::{RealField, UnitQuaternion, Vector3};
use thiserror::Error;

use estim_core::lie::{exp_so3, log_so3};
use estim_core::manifold::wrap_angle;
use estim_core::{Manifold, ModelError};

use crate::earth::{earth_rate_n_trig, radii_sin, sin_cos_after, transport_rate_n_trig, GravityModel, Radii};

#[cfg(target_arch = "x86_64")]
mod avx2;
use crate::position::GeodeticPosition;
use crate::state::InsState;

/// IMU output at one instant, SI units, body axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuRates<T: RealField + Copy> {
    /// Angular rate of the body relative to inertial space, `ω_ib^b`, rad/s.
    pub omega_ib_b: Vector3<T>,
    /// Specific force `f_ib^b = C_n^b (a^n − g^n)`, m/s².
    pub f_ib_b: Vector3<T>,
}

impl<T: RealField + Copy> ImuRates<T> {
    /// An IMU sample.
    pub fn new(omega_ib_b: Vector3<T>, f_ib_b: Vector3<T>) -> Self {
        Self { omega_ib_b, f_ib_b }
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        all_finite(&self.omega_ib_b, &self.f_ib_b)
    }
}

/// The two IMU samples bounding one mechanization step; rates vary linearly between
/// them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuInterval<T: RealField + Copy> {
    /// The sample at the start of the step, t_k.
    pub start: ImuRates<T>,
    /// The sample at the end of the step, t_{k+1}.
    pub end: ImuRates<T>,
}

impl<T: RealField + Copy> ImuInterval<T> {
    /// An interval from its bounding samples.
    pub fn new(start: ImuRates<T>, end: ImuRates<T>) -> Self {
        Self { start, end }
    }

    /// An interval of constant rates.
    pub fn constant(rates: ImuRates<T>) -> Self {
        Self {
            start: rates,
            end: rates,
        }
    }

    /// Whether every component of both samples is finite.
    pub fn is_finite(&self) -> bool {
        self.start.is_finite() && self.end.is_finite()
    }
}

/// The output of an *integrating* IMU over one mechanization step of length Δt: the
/// coning-compensated attitude increment and the rotation/sculling-compensated velocity
/// increment (module documentation, "Two input forms"). Body axes, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuIncrements<T: RealField + Copy> {
    /// Attitude increment `Δθ = Log(C_{b(t_k)}^{b(t_{k+1})})`, the rotation vector of
    /// the body's attitude change relative to inertial space over the step, rad
    /// (`≈ ∫ ω_ib^b dt` plus the coning correction).
    pub dtheta_b: Vector3<T>,
    /// Velocity increment `Δv_b = ∫ C_{b(t)}^{b(t_k)} f_ib^b dt`, the integrated
    /// specific force resolved in the body frame at the start of the step, held fixed
    /// in inertial space, m/s (`≈ ∫ f_ib^b dt` plus rotation and sculling
    /// compensation).
    pub dv_b: Vector3<T>,
}

impl<T: RealField + Copy> ImuIncrements<T> {
    /// Increments from the attitude increment Δθ (rad) and velocity increment Δv_b
    /// (m/s) of one interval.
    pub fn new(dtheta_b: Vector3<T>, dv_b: Vector3<T>) -> Self {
        Self { dtheta_b, dv_b }
    }

    /// What the two-sample algorithm makes of a rate interval of length `dt` (s), Earth
    /// terms off: `Δθ = ` [`coning_rotation_vector`]`(ω₀, ω₁)`, `Δv_b = `
    /// [`sculling_velocity_increment`]`(ω₀, ω₁, f₀, f₁)` (the samples as given, not
    /// bias-corrected). An IMU that integrates internally does better; this is for
    /// feeding rate samples to an increment-form model.
    pub fn from_interval(imu: &ImuInterval<T>, dt: T) -> Self {
        let (s, e) = (&imu.start, &imu.end);
        Self {
            dtheta_b: coning_rotation_vector(&s.omega_ib_b, &e.omega_ib_b, dt),
            dv_b: sculling_velocity_increment(&s.omega_ib_b, &e.omega_ib_b, &s.f_ib_b, &e.f_ib_b, dt),
        }
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        all_finite(&self.dtheta_b, &self.dv_b)
    }
}

/// Whether every component of `a` and `b` is finite.
fn all_finite<T: RealField + Copy>(a: &Vector3<T>, b: &Vector3<T>) -> bool {
    estim_core::linalg::all_finite(a) && estim_core::linalg::all_finite(b)
}

/// `½(a + b) Δt`, the trapezoidal integral over `dt` of a quantity varying linearly
/// from `a` to `b`.
fn trapezoid<T: RealField + Copy>(a: &Vector3<T>, b: &Vector3<T>, dt: T) -> Vector3<T> {
    let half: T = nalgebra::convert(0.5);
    (a + b) * (half * dt)
}

/// The body-frame increments one mechanization step integrates (module
/// documentation): the attitude update is `q_bn(k+1) = q_bn(k) ⊗ Exp(alpha_nb)` and the
/// velocity update adds `C_b^n(k) dv_b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyIncrements<T: RealField + Copy> {
    /// Rotation vector of the body's attitude change relative to the navigation frame
    /// over the step, `Log(C_{b(t_k)}^{b(t_{k+1})})` with n turning at ω_in, rad.
    pub alpha_nb: Vector3<T>,
    /// Specific-force velocity increment resolved in the start-of-step body frame held
    /// fixed in n, m/s.
    pub dv_b: Vector3<T>,
}

/// The IMU input of one mechanization step, in any form ([`ImuInterval`] rate samples,
/// [`ImuIncrements`] of an integrating IMU; module documentation, "Two input forms").
///
/// Contract, for an input of a step of length `dt` s (body axes, SI units): the
/// methods are pure; `corrected` with zero biases and unit factors returns the input
/// unchanged (to rounding); `body_increments(None, …)` of the corrected input
/// is the step's attitude and velocity increment with the Earth terms off, and
/// `Some(ω_in^b)` turns it into the increments relative to a nav frame rotating at
/// ω_in (`ω_in^b` resolved in the start-of-step body frame, rad/s).
pub trait StrapdownInput<T: RealField + Copy> {
    /// Whether every component is finite.
    fn is_finite(&self) -> bool;

    /// The input corrected with the IMU biases `b_g` (rad/s), `b_a` (m/s²) — taken
    /// constant over the step of `dt` s — and the per-axis scale-factor corrections
    /// `d_g`, `d_a` (the diagonals of `(I + Ŝ)⁻¹`, applied after the bias): for rate
    /// samples `d_g ∘ (ω̃ − b_g)`, `d_a ∘ (f̃ − b_a)` at both ends, for increments the
    /// formulas of the module documentation ("Two input forms").
    fn corrected(
        &self,
        b_g: &Vector3<T>,
        b_a: &Vector3<T>,
        d_g: &Vector3<T>,
        d_a: &Vector3<T>,
        dt: T,
    ) -> Self
    where
        Self: Sized;

    /// The input with the IMU biases removed and no scale correction:
    /// [`corrected`](Self::corrected) with unit factors.
    fn bias_corrected(&self, b_g: &Vector3<T>, b_a: &Vector3<T>, dt: T) -> Self
    where
        Self: Sized,
    {
        let one = Vector3::repeat(T::one());
        self.corrected(b_g, b_a, &one, &one, dt)
    }

    /// The interval-mean angular rate ω̄_ib^b (rad/s) and specific force f̄_ib^b (m/s²)
    /// over the step of `dt` s: `½(x₀ + x₁)` for rate samples, `Δθ/Δt`, `Δv_b/Δt` for
    /// increments. The error model's scale-factor columns are linearised at these.
    fn mean_rates(&self, dt: T) -> ImuRates<T>;

    /// The attitude and velocity increments of the step of `dt` s relative to the nav
    /// frame (module documentation, steps 2–3 for rate samples, "Two input forms" for
    /// increments): `omega_in_b` is `C_n^b(t_k) ω_in^n` (rad/s) when Earth or transport
    /// rate is on, `None` otherwise; `interpolation` applies to rate samples only.
    fn body_increments(
        &self,
        omega_in_b: Option<&Vector3<T>>,
        interpolation: SpecificForceInterpolation,
        dt: T,
    ) -> BodyIncrements<T>;

    /// The increments of many states' steps over this one input, with the Earth terms
    /// off: `out[l]` is [`bias_corrected`](Self::bias_corrected) with `(b_g[l],
    /// b_a[l])` and then [`body_increments`](Self::body_increments)`(None,
    /// interpolation, dt)`, for the `min` of the three lengths (the sigma points of an
    /// unscented transform differ only in their biases here). An input form may
    /// compute several at once; the numbers must be those of the two calls. The
    /// default makes the two calls for each.
    fn corrected_body_increments(
        &self,
        b_g: &[Vector3<T>],
        b_a: &[Vector3<T>],
        interpolation: SpecificForceInterpolation,
        dt: T,
        out: &mut [BodyIncrements<T>],
    ) where
        Self: Sized,
    {
        corrected_body_increments_each(self, b_g, b_a, interpolation, dt, out);
    }
}

/// [`StrapdownInput::corrected_body_increments`] one state at a time.
fn corrected_body_increments_each<T: RealField + Copy, U: StrapdownInput<T>>(
    u: &U,
    b_g: &[Vector3<T>],
    b_a: &[Vector3<T>],
    interpolation: SpecificForceInterpolation,
    dt: T,
    out: &mut [BodyIncrements<T>],
) {
    for ((bg, ba), o) in b_g.iter().zip(b_a).zip(out) {
        *o = u
            .bias_corrected(bg, ba, dt)
            .body_increments(None, interpolation, dt);
    }
}

impl<T: RealField + Copy> StrapdownInput<T> for ImuInterval<T> {
    fn is_finite(&self) -> bool {
        ImuInterval::is_finite(self)
    }

    fn corrected(
        &self,
        b_g: &Vector3<T>,
        b_a: &Vector3<T>,
        d_g: &Vector3<T>,
        d_a: &Vector3<T>,
        _dt: T,
    ) -> Self {
        let c = |r: &ImuRates<T>| {
            ImuRates::new(
                (r.omega_ib_b - b_g).component_mul(d_g),
                (r.f_ib_b - b_a).component_mul(d_a),
            )
        };
        Self::new(c(&self.start), c(&self.end))
    }

    fn mean_rates(&self, _dt: T) -> ImuRates<T> {
        let half: T = nalgebra::convert(0.5);
        ImuRates::new(
            (self.start.omega_ib_b + self.end.omega_ib_b) * half,
            (self.start.f_ib_b + self.end.f_ib_b) * half,
        )
    }

    fn body_increments(
        &self,
        omega_in_b: Option<&Vector3<T>>,
        interpolation: SpecificForceInterpolation,
        dt: T,
    ) -> BodyIncrements<T> {
        let (w0, w1) = (self.start.omega_ib_b, self.end.omega_ib_b);
        let (f0, f1) = (self.start.f_ib_b, self.end.f_ib_b);
        // Body rate relative to n at both ends (module documentation, step 2).
        let (wnb0, wnb1) = match omega_in_b {
            Some(w_in_b) => {
                let delta_ib = exp_so3(&coning_rotation_vector(&w0, &w1, dt));
                (w0 - w_in_b, w1 - delta_ib.inverse_transform_vector(w_in_b))
            }
            None => (w0, w1),
        };
        let alpha_nb = coning_rotation_vector(&wnb0, &wnb1, dt);
        let dv_b = match interpolation {
            SpecificForceInterpolation::Body => sculling_velocity_increment(&wnb0, &wnb1, &f0, &f1, dt),
            SpecificForceInterpolation::Navigation => {
                trapezoid(&f0, &exp_so3(&alpha_nb).transform_vector(&f1), dt)
            }
        };
        BodyIncrements { alpha_nb, dv_b }
    }

    /// On 4-vectors, four states at a time, for f64 on an x86-64 CPU with AVX2 and
    /// the body-frame interpolation (the same operations in the same order, so the
    /// same numbers); one at a time otherwise.
    fn corrected_body_increments(
        &self,
        b_g: &[Vector3<T>],
        b_a: &[Vector3<T>],
        interpolation: SpecificForceInterpolation,
        dt: T,
        out: &mut [BodyIncrements<T>],
    ) {
        #[cfg(target_arch = "x86_64")]
        if interpolation == SpecificForceInterpolation::Body
            && avx2::interval_increments(self, b_g, b_a, dt, out)
        {
            return;
        }
        corrected_body_increments_each(self, b_g, b_a, interpolation, dt, out);
    }
}

impl<T: RealField + Copy> StrapdownInput<T> for ImuIncrements<T> {
    fn is_finite(&self) -> bool {
        ImuIncrements::is_finite(self)
    }

    fn corrected(
        &self,
        b_g: &Vector3<T>,
        b_a: &Vector3<T>,
        d_g: &Vector3<T>,
        d_a: &Vector3<T>,
        dt: T,
    ) -> Self {
        let half: T = nalgebra::convert(0.5);
        let alpha = (self.dtheta_b - b_g * dt).component_mul(d_g);
        let bias_dv = b_a * dt;
        let dv = (self.dv_b - bias_dv - self.dtheta_b.cross(&bias_dv) * half).component_mul(d_a);
        // Redo the IMU's rotation compensation with the corrected attitude increment.
        Self::new(alpha, dv - (self.dtheta_b - alpha).cross(&dv) * half)
    }

    fn mean_rates(&self, dt: T) -> ImuRates<T> {
        ImuRates::new(self.dtheta_b / dt, self.dv_b / dt)
    }

    fn body_increments(
        &self,
        omega_in_b: Option<&Vector3<T>>,
        _interpolation: SpecificForceInterpolation,
        dt: T,
    ) -> BodyIncrements<T> {
        match omega_in_b {
            None => BodyIncrements {
                alpha_nb: self.dtheta_b,
                dv_b: self.dv_b,
            },
            Some(w_in_b) => {
                let half: T = nalgebra::convert(0.5);
                let twelfth: T = nalgebra::convert(1.0 / 12.0);
                let turn = w_in_b * dt;
                let dv = self.dv_b;
                BodyIncrements {
                    alpha_nb: log_so3(&(exp_so3(&(-turn)) * exp_so3(&self.dtheta_b))),
                    dv_b: dv - turn.cross(&dv) * half + turn.cross(&turn.cross(&dv)) * twelfth,
                }
            }
        }
    }
}

/// How the specific force is taken to vary between the two samples of a step
/// (module documentation, step 3 and the accuracy note).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SpecificForceInterpolation {
    /// Linear in the body frame: rotation compensation plus the sculling term
    /// (Savage 1998; Groves §5.5.2). The textbook form.
    #[default]
    Body,
    /// Linear in the navigation frame: `Δv_b = ½(f_0 + Exp(α) f_1) Δt`. Exact for a
    /// nav-fixed specific force (gravity) seen by a rotating body.
    Navigation,
}

/// Which terms the mechanization includes.
///
/// The default is the low-cost pedestrian form of the paper (Abdulrahim et al.,
/// eqs. 5 and 11): WGS-84 gravity, and no Earth rate, transport rate or Coriolis — at
/// walking speed and with a gyro bias of 0.2 °/s they are below the sensor errors.
/// [`StrapdownConfig::full`] switches them all on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrapdownConfig<T> {
    /// Gravity model for `g^n`.
    pub gravity: GravityModel<T>,
    /// Include the Earth rate ω_ie^n in the nav-frame rotation.
    pub earth_rate: bool,
    /// Include the transport rate ω_en^n in the nav-frame rotation.
    pub transport_rate: bool,
    /// Include the Coriolis/transport velocity term `−(2 ω_ie^n + ω_en^n) × v^n`
    /// (with the enabled rates only).
    pub coriolis: bool,
    /// How the specific force varies between samples.
    pub interpolation: SpecificForceInterpolation,
}

impl<T> Default for StrapdownConfig<T> {
    fn default() -> Self {
        Self {
            gravity: GravityModel::Wgs84,
            earth_rate: false,
            transport_rate: false,
            coriolis: false,
            interpolation: SpecificForceInterpolation::Body,
        }
    }
}

impl<T> StrapdownConfig<T> {
    /// The full local-navigation-frame mechanization: Earth rate, transport rate and
    /// Coriolis on (Groves §5.4), with the given gravity model.
    pub fn full(gravity: GravityModel<T>) -> Self {
        Self {
            gravity,
            earth_rate: true,
            transport_rate: true,
            coriolis: true,
            ..Self::default()
        }
    }
}

/// Why a mechanization step refused its input.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum StrapdownError {
    /// The time step is zero, negative or not finite (its value, as f64).
    #[error("invalid time step {0} (must be positive and finite)")]
    InvalidTimeStep(f64),
    /// An input or the propagated state is NaN or infinite.
    #[error("non-finite {0}")]
    NonFinite(&'static str),
    /// The position is outside the mechanization's chart (at a pole, or below the
    /// Earth's centre of curvature).
    #[error("position outside the mechanization's domain: {0}")]
    Domain(&'static str),
}

impl From<StrapdownError> for ModelError {
    fn from(e: StrapdownError) -> Self {
        match e {
            StrapdownError::NonFinite(what) => ModelError::NonFinite(what),
            StrapdownError::InvalidTimeStep(dt) => {
                ModelError::Domain(format!("time step {dt} must be positive and finite"))
            }
            StrapdownError::Domain(what) => ModelError::Domain(what.to_string()),
        }
    }
}

/// Rotation vector over a step with linearly varying rate from `omega_0` to `omega_1`
/// (rad/s), with the coning correction (Bortz equation to second order; Savage 1998
/// part 1; Groves §5.5.1): `α = ½(ω₀ + ω₁)Δt + (1/12)(ω₀ × ω₁)Δt²`, rad.
pub fn coning_rotation_vector<T: RealField + Copy>(
    omega_0: &Vector3<T>,
    omega_1: &Vector3<T>,
    dt: T,
) -> Vector3<T> {
    let twelfth: T = nalgebra::convert(1.0 / 12.0);
    trapezoid(omega_0, omega_1, dt) + omega_0.cross(omega_1) * (twelfth * dt * dt)
}

/// Specific-force velocity increment `Δv_b` (m/s) in the body frame at the start of a
/// step, for rates `omega_0 → omega_1` (rad/s, relative to the frame the increment is
/// wanted in) and specific force `f_0 → f_1` (m/s²) varying linearly
/// (module documentation, step 3):
/// `Δv_b = Δv + ½ α₁ × Δv + (1/12)(ω₀ × f₁ − ω₁ × f₀)Δt²` with `Δv = ½(f₀+f₁)Δt`,
/// `α₁ = ½(ω₀+ω₁)Δt` (rotation compensation, Groves §5.5.2; sculling, Savage 1998).
pub fn sculling_velocity_increment<T: RealField + Copy>(
    omega_0: &Vector3<T>,
    omega_1: &Vector3<T>,
    f_0: &Vector3<T>,
    f_1: &Vector3<T>,
    dt: T,
) -> Vector3<T> {
    let half: T = nalgebra::convert(0.5);
    let twelfth: T = nalgebra::convert(1.0 / 12.0);
    let dv = trapezoid(f_0, f_1, dt);
    let alpha_1 = trapezoid(omega_0, omega_1, dt);
    dv + alpha_1.cross(&dv) * half + (omega_0.cross(f_1) - omega_1.cross(f_0)) * (twelfth * dt * dt)
}

/// Refuses a latitude whose cosine `cos_lat` is not clear of zero (at or beyond a pole).
fn check_off_pole<T: RealField + Copy>(cos_lat: T) -> Result<(), StrapdownError> {
    if cos_lat <= T::default_epsilon().sqrt() {
        return Err(StrapdownError::Domain("latitude at or beyond a pole"));
    }
    Ok(())
}

/// The metres-per-radian scales `(R_N + h, (R_E + h) cos L)` with domain checks, from
/// the radii and `cos L` at the latitude of `p`.
fn curvilinear_scales<T: RealField + Copy>(
    p: &GeodeticPosition<T>,
    r: &Radii<T>,
    cos_lat: T,
) -> Result<(T, T), StrapdownError> {
    check_off_pole(cos_lat)?;
    let (rn_h, re_h) = (r.meridian + p.h, r.transverse + p.h);
    if rn_h <= T::zero() || re_h <= T::zero() {
        return Err(StrapdownError::Domain("height below the centre of curvature"));
    }
    Ok((rn_h, re_h))
}

/// One mechanization step from `x` over `imu` of length `dt` (s): the equations of
/// the module documentation, for either input form ([`ImuInterval`] rate samples or
/// [`ImuIncrements`] of an integrating IMU, [`StrapdownInput`]). Pure, allocation-free,
/// generic over the scalar.
///
/// # Errors
/// [`StrapdownError::InvalidTimeStep`] unless `dt > 0` and finite;
/// [`StrapdownError::NonFinite`] for a non-finite state, IMU sample or result;
/// [`StrapdownError::Domain`] at (or, after the step, beyond) a pole, or with the
/// height below the centre of curvature.
///
/// # Example
/// A level, stationary INS with perfect inputs stays where it is, from rate samples
/// or from increments:
/// ```
/// use estim_models::{step, GeodeticPosition, GravityModel, ImuIncrements, ImuInterval, ImuRates, InsState, StrapdownConfig};
/// use nalgebra::{UnitQuaternion, Vector3};
///
/// let config = StrapdownConfig { gravity: GravityModel::Constant(9.81), ..StrapdownConfig::default() };
/// let x0 = InsState::new(GeodeticPosition::from_degrees(52.0, 0.0, 0.0), Vector3::zeros(), UnitQuaternion::identity());
/// let imu = ImuInterval::constant(ImuRates::new(Vector3::zeros(), Vector3::new(0.0, 0.0, -9.81)));
/// let x1 = step(&config, &x0, &imu, 0.01).unwrap();
/// assert_eq!(x1.position, x0.position);
/// let increments = ImuIncrements::new(Vector3::zeros(), Vector3::new(0.0, 0.0, -9.81 * 0.01));
/// assert_eq!(step(&config, &x0, &increments, 0.01).unwrap().position, x0.position);
/// ```
pub fn step<T: RealField + Copy>(
    config: &StrapdownConfig<T>,
    x: &InsState<T>,
    imu: &impl StrapdownInput<T>,
    dt: T,
) -> Result<InsState<T>, StrapdownError> {
    check_step(config, x, imu, dt)?;
    // 0. Bias correction.
    let corrected = imu.bias_corrected(&x.b_g, &x.b_a, dt);
    step_corrected(config, x, &corrected, None, dt)
}

/// The most states [`steps_in_lanes`] takes at once (the lanes of an f64 4-vector).
pub(crate) const LANES: usize = 4;

/// [`step`] of each of up to [`LANES`] states `xs` over one input, in place, the state
/// arithmetic of four lanes at once on 4-vectors where that applies (f64, AVX2, Earth
/// and transport rates off: `strapdown/avx2.rs`), the same to rounding; `false`, `xs`
/// untouched, where it does not (the caller then steps the states one by one, which
/// also gives every error).
pub(crate) fn steps_in_lanes<T: RealField + Copy, U: StrapdownInput<T>>(
    config: &StrapdownConfig<T>,
    xs: &mut [InsState<T>],
    imu: &U,
    dt: T,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        avx2::steps(config, xs, imu, dt)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (config, xs, imu, dt);
        false
    }
}

/// What [`step`] validates before it starts: `dt`, the input, the state, a constant
/// gravity.
pub(crate) fn check_step<T: RealField + Copy>(
    config: &StrapdownConfig<T>,
    x: &InsState<T>,
    imu: &impl StrapdownInput<T>,
    dt: T,
) -> Result<(), StrapdownError> {
    if dt <= T::zero() || !dt.is_finite() {
        return Err(StrapdownError::InvalidTimeStep(
            nalgebra::try_convert(dt).unwrap_or(f64::NAN),
        ));
    }
    if !imu.is_finite() {
        return Err(StrapdownError::NonFinite("IMU sample"));
    }
    if !x.is_finite() {
        return Err(StrapdownError::NonFinite("state"));
    }
    if let GravityModel::Constant(g) = config.gravity {
        if !g.is_finite() {
            return Err(StrapdownError::NonFinite("gravity"));
        }
    }
    Ok(())
}

/// Steps 1–4 of [`step`] from the bias-corrected input, after [`check_step`];
/// `increments`, when given, are `corrected.body_increments(None,
/// config.interpolation, dt)`, which the step then reuses when the Earth and transport
/// rates are off (the increments are the same).
pub(crate) fn step_corrected<T: RealField + Copy>(
    config: &StrapdownConfig<T>,
    x: &InsState<T>,
    corrected: &impl StrapdownInput<T>,
    increments: Option<&BodyIncrements<T>>,
    dt: T,
) -> Result<InsState<T>, StrapdownError> {
    let half: T = nalgebra::convert(0.5);
    let two: T = nalgebra::convert(2.0);
    let p = &x.position;
    // One sine and cosine of the latitude serve the radii, gravity and the Earth terms.
    let (sin_lat, cos_lat) = p.lat.sin_cos();
    let r0 = radii_sin(sin_lat);
    let (rn_h, re_h) = curvilinear_scales(p, &r0, cos_lat)?;

    // 1. Earth terms at the start (Groves eqs. 2.123, 5.44).
    let w_ie_n = if config.earth_rate {
        earth_rate_n_trig(sin_lat, cos_lat)
    } else {
        Vector3::zeros()
    };
    let w_en_n = if config.transport_rate {
        transport_rate_n_trig(&r0, sin_lat / cos_lat, p.h, &x.v_n)
    } else {
        Vector3::zeros()
    };

    // 2.–3. The attitude and specific-force increments relative to n.
    let w_in_b = (config.earth_rate || config.transport_rate)
        .then(|| x.q_bn.inverse_transform_vector(&(w_ie_n + w_en_n)));
    let inc = match (w_in_b, increments) {
        (None, Some(inc)) => *inc,
        _ => corrected.body_increments(w_in_b.as_ref(), config.interpolation, dt),
    };
    let delta_nb = exp_so3(&inc.alpha_nb);
    let q_next = UnitQuaternion::new_normalize((*x.q_bn * delta_nb).into_inner());
    let dv_b = inc.dv_b;

    // 3. Velocity (Groves eq. 5.54 with the specific-force increment).
    let g_n = config.gravity.gravity_n_trig(sin_lat, cos_lat, p.h);
    let coriolis = if config.coriolis {
        (w_ie_n * two + w_en_n).cross(&x.v_n)
    } else {
        Vector3::zeros()
    };
    let v_next = x.v_n + x.q_bn.transform_vector(&dv_b) + (g_n - coriolis) * dt;

    // 4. Position (Groves eq. 5.56).
    let h_next = p.h - half * dt * (x.v_n.z + v_next.z);
    let lat_next = p.lat + half * dt * (x.v_n.x / rn_h + v_next.x / (r0.meridian + h_next));
    let (sin_next, cos_next) =
        sin_cos_after(sin_lat, cos_lat, lat_next - p.lat).unwrap_or_else(|| lat_next.sin_cos());
    let r1 = radii_sin(sin_next);
    check_off_pole(cos_next)?;
    let lon_next =
        p.lon + half * dt * (x.v_n.y / (re_h * cos_lat) + v_next.y / ((r1.transverse + h_next) * cos_next));

    let next = InsState {
        position: GeodeticPosition::new(lat_next, wrap_angle(lon_next), h_next),
        v_n: v_next,
        q_bn: q_next.into(),
        b_a: x.b_a,
        b_g: x.b_g,
    };
    if !next.is_finite() {
        return Err(StrapdownError::NonFinite("propagated state"));
    }
    Ok(next)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn level() -> InsState<f64> {
        InsState::new(
            GeodeticPosition::from_degrees(45.0, 7.0, 100.0),
            Vector3::zeros(),
            UnitQuaternion::identity(),
        )
    }

    #[test]
    fn rejects_bad_time_steps_and_inputs() {
        let c = StrapdownConfig::default();
        let imu = ImuInterval::constant(ImuRates::new(Vector3::zeros(), Vector3::new(0.0, 0.0, -9.8)));
        for dt in [0.0, -0.01, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                step(&c, &level(), &imu, dt),
                Err(StrapdownError::InvalidTimeStep(_))
            ));
        }
        let mut bad = imu;
        bad.end.f_ib_b.x = f64::NAN;
        assert_eq!(
            step(&c, &level(), &bad, 0.01),
            Err(StrapdownError::NonFinite("IMU sample"))
        );
        let mut x = level();
        x.b_g.y = f64::INFINITY;
        assert_eq!(step(&c, &x, &imu, 0.01), Err(StrapdownError::NonFinite("state")));
        let mut pole = level();
        pole.position.lat = std::f64::consts::FRAC_PI_2;
        assert!(matches!(
            step(&c, &pole, &imu, 0.01),
            Err(StrapdownError::Domain(_))
        ));
        let e: ModelError = StrapdownError::InvalidTimeStep(-1.0).into();
        assert!(matches!(e, ModelError::Domain(_)));
    }

    #[test]
    fn coning_term_vanishes_for_a_fixed_axis() {
        let w0 = Vector3::new(0.0, 1.0, 0.0);
        let w1 = Vector3::new(0.0, 3.0, 0.0);
        assert_relative_eq!(
            coning_rotation_vector(&w0, &w1, 0.1),
            Vector3::new(0.0, 0.2, 0.0),
            epsilon = 1e-16
        );
    }

    #[test]
    fn sculling_formula_matches_quadrature_of_its_definition() {
        // ∫₀^Δt (I + [θ(τ)×]) f(τ) dτ for linear ω, f, by fine midpoint quadrature: the
        // formula is this second-order integral in closed form, so only quadrature
        // error (~1e-15) separates them.
        let (w0, w1) = (Vector3::new(0.3, -0.2, 0.5), Vector3::new(-0.1, 0.4, 0.2));
        let (f0, f1) = (Vector3::new(1.0, -2.0, -9.0), Vector3::new(3.0, 1.0, -8.0));
        let dt = 0.01;
        let n = 20_000;
        let h = dt / n as f64;
        let mut sum = Vector3::zeros();
        for i in 0..n {
            let t = (i as f64 + 0.5) * h;
            let s = t / dt;
            let theta = w0 * t + (w1 - w0) * (t * s / 2.0);
            let f = f0 + (f1 - f0) * s;
            sum += (f + theta.cross(&f)) * h;
        }
        let formula = sculling_velocity_increment(&w0, &w1, &f0, &f1, dt);
        assert!((formula - sum).norm() < 1e-10, "{}", formula - sum);
        // And the rotation-only part alone misses the sculling term by more than that.
        let dv = (f0 + f1) * (dt / 2.0);
        let no_sculling = dv + ((w0 + w1) * (dt / 2.0)).cross(&dv) * 0.5;
        assert!((no_sculling - sum).norm() > 1e-7);
    }

    #[test]
    fn state_biases_are_subtracted() {
        // Sensor output = truth + bias; with the bias in the state the INS stays put.
        let c = StrapdownConfig {
            gravity: GravityModel::Constant(9.8),
            ..Default::default()
        };
        let mut x = level();
        x.b_a = Vector3::new(0.05, -0.02, 0.01);
        x.b_g = Vector3::new(1e-3, 2e-3, -3e-3);
        let imu = ImuInterval::constant(ImuRates::new(x.b_g, Vector3::new(0.0, 0.0, -9.8) + x.b_a));
        let mut y = x;
        for _ in 0..100 {
            y = step(&c, &y, &imu, 0.01).unwrap();
        }
        assert!(y.v_n.norm() < 1e-14);
        assert!(y.q_bn.angle_to(&x.q_bn) < 1e-15);
        assert_eq!(y.b_a, x.b_a);
    }

    fn spin_config() -> StrapdownConfig<f64> {
        StrapdownConfig {
            gravity: GravityModel::Constant(9.8),
            ..Default::default()
        }
    }

    /// A body at rest in position spinning at constant `omega` (body axes), constant
    /// gravity 9.8 m/s² down: the exact increments of the step starting at `q`
    /// (`Δθ = ωΔt`; `C_{b(t)}^{b(t_k)} f(t) = C_n^b(t_k)(−g)` is constant, so
    /// `Δv = −C_n^b(t_k) g Δt`) and the rate samples at both ends.
    fn spinning(
        q: &UnitQuaternion<f64>,
        omega: &Vector3<f64>,
        dt: f64,
    ) -> (ImuIncrements<f64>, ImuInterval<f64>) {
        let g = Vector3::new(0.0, 0.0, 9.8);
        let q1 = q * exp_so3(&(omega * dt));
        (
            ImuIncrements::new(omega * dt, -q.inverse_transform_vector(&g) * dt),
            ImuInterval::new(
                ImuRates::new(*omega, -q.inverse_transform_vector(&g)),
                ImuRates::new(*omega, -q1.inverse_transform_vector(&g)),
            ),
        )
    }

    #[test]
    fn increments_of_a_rate_interval_reproduce_the_rate_step() {
        // Earth terms off, no bias: the increment form runs the very same α and Δv_b.
        let mut x = level();
        x.v_n = Vector3::new(1.0, -0.5, 0.1);
        let u = ImuInterval::new(
            ImuRates::new(Vector3::new(0.3, 2.0, -0.4), Vector3::new(1.0, -2.0, -9.0)),
            ImuRates::new(Vector3::new(-0.2, 2.5, 0.1), Vector3::new(2.0, 0.5, -11.0)),
        );
        let dt = 0.01;
        let inc = ImuIncrements::from_interval(&u, dt);
        let c = StrapdownConfig::default();
        assert_eq!(step(&c, &x, &inc, dt).unwrap(), step(&c, &x, &u, dt).unwrap());
        // (The rate form's Navigation interpolation is another Δv_b, which the
        // increments, taken with the Body formula, do not reproduce.)
        let nav = StrapdownConfig {
            interpolation: SpecificForceInterpolation::Navigation,
            ..c
        };
        assert_ne!(
            step(&nav, &x, &u, dt).unwrap().v_n,
            step(&c, &x, &u, dt).unwrap().v_n
        );
        assert_eq!(step(&nav, &x, &inc, dt).unwrap(), step(&c, &x, &inc, dt).unwrap());
        // With the Earth terms on the two forms treat the turning nav frame differently
        // (ω_nb linear over the step against a rotation by ω_in Δt): they agree to
        // third order, (|ω|Δt)² |ω_in|Δt ≈ 6.5e-4 · 7.3e-7 ≈ 5e-10 here (measured
        // 3.0e-10 rad and 1.5e-9 m/s) — the increment form being the exact one for a
        // constant ω_in (module documentation).
        let full = StrapdownConfig::full(GravityModel::Wgs84);
        let (a, b) = (
            step(&full, &x, &inc, dt).unwrap(),
            step(&full, &x, &u, dt).unwrap(),
        );
        assert!(a.q_bn.angle_to(&b.q_bn) < 1e-9, "{}", a.q_bn.angle_to(&b.q_bn));
        assert!((a.v_n - b.v_n).norm() < 5e-9, "{}", (a.v_n - b.v_n).norm());
        assert!(a.position.boxminus(&b.position).norm() < 1e-10);
    }

    #[test]
    fn exact_increments_integrate_a_fast_spin_exactly() {
        // 180 °/s about a tilted axis for 10 s at 100 Hz: exact increments keep the INS
        // still and its attitude on the truth; the rate samples' linear specific force
        // over-integrates gravity by (ωΔt)²/12 · g (module documentation).
        let c = spin_config();
        let omega = Vector3::new(0.3, 1.0, -0.2).normalize() * 180f64.to_radians();
        let dt = 0.01;
        let (mut xi, mut xr) = (level(), level());
        let mut q_true = *level().q_bn;
        for _ in 0..1000 {
            let (inc, rates) = spinning(&q_true, &omega, dt);
            xi = step(&c, &xi, &inc, dt).unwrap();
            xr = step(&c, &xr, &rates, dt).unwrap();
            q_true *= exp_so3(&(omega * dt));
        }
        assert!(xi.v_n.norm() < 1e-12, "{}", xi.v_n.norm());
        assert!(xi.q_bn.angle_to(&q_true) < 1e-12);
        assert!(xi.boxminus(&level()).norm() < 1e-10);
        assert!(xr.v_n.norm() > 1e-4, "{}", xr.v_n.norm());
    }

    /// What an integrating IMU with biases `b_g`, `b_a` outputs over `dt` on a body
    /// at rest in position turning at a constant true rate ω from attitude `q`: it
    /// integrates its own rates ω + b_g, so `Δθ̃ = (ω + b_g)Δt` and
    /// `Δṽ = ∫ Exp((ω + b_g)τ) (Exp(−ωτ) f₀ + b_a) dτ`, `f₀ = C_n^b(t_k)(−g)`
    /// (composite Simpson, 64 panels: the integrand turns by < 0.04 rad).
    fn biased_spin_increments(
        q: &UnitQuaternion<f64>,
        omega: &Vector3<f64>,
        b_g: &Vector3<f64>,
        b_a: &Vector3<f64>,
        dt: f64,
    ) -> ImuIncrements<f64> {
        let f0 = -q.inverse_transform_vector(&Vector3::new(0.0, 0.0, 9.8));
        let integrand = |tau: f64| {
            exp_so3(&((omega + b_g) * tau))
                .transform_vector(&(exp_so3(&(-omega * tau)).transform_vector(&f0) + b_a))
        };
        let n = 64;
        let h = dt / n as f64;
        let mut sum = integrand(0.0) + integrand(dt);
        for k in 1..n {
            sum += integrand(k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
        }
        ImuIncrements::new((omega + b_g) * dt, sum * (h / 3.0))
    }

    #[test]
    fn increment_bias_correction_is_second_order() {
        // A biased integrating IMU on a body spinning at 180 °/s. With the biases in
        // the state the INS follows the truth up to third-order terms r per step that
        // turn with the body, so the velocity error stays within 2|r|/(ωΔt). Negative
        // controls:
        // correcting b_a Δt without its rotation term, or not redoing the rotation
        // compensation for the gyro bias, leave errors of order ½ α × b_a Δt, resp.
        // ½ b_g Δt × Δv per step.
        let c = spin_config();
        let omega = Vector3::new(0.0, 180f64.to_radians(), 0.0);
        let (b_g, b_a) = (Vector3::new(0.02, -0.01, 0.03), Vector3::new(0.1, -0.05, 0.08));
        let dt = 0.01;
        let biased_state = |x: InsState<f64>| InsState { b_g, b_a, ..x };
        let mut x = biased_state(level());
        let (mut no_rotation, mut no_rerotation) = (level(), level());
        let mut q_true = *level().q_bn;
        let (mut worst, mut worst_a, mut worst_g) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..1000 {
            let raw = biased_spin_increments(&q_true, &omega, &b_g, &b_a, dt);
            x = step(&c, &x, &raw, dt).unwrap();
            let alpha = raw.dtheta_b - b_g * dt;
            let rerotated = raw.dv_b - (b_g * dt).cross(&raw.dv_b) * 0.5;
            let without_rotation = ImuIncrements::new(alpha, rerotated - b_a * dt);
            no_rotation = step(&c, &no_rotation, &without_rotation, dt).unwrap();
            let without_rerotation =
                ImuIncrements::new(alpha, raw.dv_b - b_a * dt - raw.dtheta_b.cross(&(b_a * dt)) * 0.5);
            no_rerotation = step(&c, &no_rerotation, &without_rerotation, dt).unwrap();
            q_true *= exp_so3(&(omega * dt));
            worst = worst.max(x.v_n.norm());
            worst_a = worst_a.max(no_rotation.v_n.norm());
            worst_g = worst_g.max(no_rerotation.v_n.norm());
        }
        // The third-order residuals per step: (1/6)[α×]² b_a Δt from the accelerometer
        // bias, and −(1/6)Δt³ (b_g × ω) × f₀ from the gyro bias (the second-order
        // BCH term of Exp((ω + b_g)τ) Exp(−ωτ)), |f₀| = g.
        let alpha = omega * dt;
        let r_a = (alpha.cross(&alpha.cross(&b_a)) * (dt / 6.0)).norm();
        let r_g = b_g.cross(&omega).norm() * 9.8 * dt.powi(3) / 6.0;
        let bound = 2.0 * (r_a + r_g) / alpha.norm();
        println!(
            "max speed {worst:e} (bound {bound:e}); without the rotation term {worst_a:e}, \
             without the re-rotation {worst_g:e}"
        );
        assert!(x.q_bn.angle_to(&q_true) < 1e-12);
        assert!(worst < 1.1 * bound, "{worst} vs {bound}");
        assert!(worst_a > 30.0 * worst, "{worst_a} vs {worst}");
        assert!(worst_g > 30.0 * worst, "{worst_g} vs {worst}");
        assert_eq!(x.b_g, b_g);
    }

    #[test]
    fn increment_inputs_are_checked_and_run_in_f32() {
        let c = StrapdownConfig::default();
        let mut bad = ImuIncrements::new(Vector3::zeros(), Vector3::new(0.0, 0.0, -0.098));
        bad.dv_b.y = f64::NAN;
        assert_eq!(
            step(&c, &level(), &bad, 0.01),
            Err(StrapdownError::NonFinite("IMU sample"))
        );
        let inc = ImuIncrements::new(Vector3::new(0.0, 1e-3f32, 0.0), Vector3::new(0.0, 0.0, -0.098));
        let x = InsState::new(
            GeodeticPosition::from_degrees(45.0f32, 7.0, 100.0),
            Vector3::new(1.0, 0.5, 0.0),
            UnitQuaternion::identity(),
        );
        let y = step(&StrapdownConfig::<f32>::full(GravityModel::Wgs84), &x, &inc, 0.01).unwrap();
        assert!(y.is_finite());
        assert!((y.q_bn.angle_to(&x.q_bn) - 1e-3).abs() < 1e-5);
        // The mean rates and the scale correction of the trait (Δθ ∥ y, Δv ∥ z: the
        // re-rotation ½(Δθ̃ − α) × Δv' is along x).
        let m = inc.mean_rates(0.01);
        assert!((m.omega_ib_b.y - 0.1).abs() < 1e-6 && (m.f_ib_b.z + 9.8).abs() < 1e-5);
        let z = Vector3::zeros();
        let s = inc.corrected(&z, &z, &Vector3::repeat(2.0), &Vector3::repeat(0.5), 0.01);
        assert_eq!(s.dtheta_b.y, 2e-3);
        assert_eq!(s.dv_b.z, -0.049);
        let expect = -(inc.dtheta_b - s.dtheta_b).cross(&Vector3::new(0.0, 0.0, -0.049)) * 0.5;
        assert!(
            (s.dv_b - Vector3::new(0.0, 0.0, -0.049) - expect).norm() < 1e-9,
            "{}",
            s.dv_b
        );
        assert!(expect.x.abs() > 2e-5);
        assert_eq!(inc.bias_corrected(&z, &z, 0.01), inc);
    }

    #[test]
    fn f32_step() {
        let c = StrapdownConfig::<f32>::full(GravityModel::Wgs84);
        let x = InsState::new(
            GeodeticPosition::from_degrees(45.0f32, 7.0, 100.0),
            Vector3::new(1.0, 0.5, 0.0),
            UnitQuaternion::identity(),
        );
        let imu = ImuInterval::constant(ImuRates::new(
            Vector3::new(0.0, 0.1, 0.0),
            Vector3::new(0.0, 0.0, -9.8),
        ));
        let y = step(&c, &x, &imu, 0.01).unwrap();
        assert!(y.is_finite());
        assert!((y.q_bn.angle_to(&x.q_bn) - 1e-3).abs() < 1e-5);
    }

    proptest::proptest! {
        /// The batched increments are the two scalar calls' to the bit, for 0–9 states
        /// (whole and partial batches of four), both interpolations and both input
        /// forms (the increments' default), f64 and f32.
        #[test]
        fn corrected_body_increments_are_the_scalar_calls(
            rates in proptest::collection::vec(-5.0..5.0f64, 12),
            biases in proptest::collection::vec(-0.5..0.5f64, 54),
            n in 0usize..=9,
            dt in 1e-3..0.05f64,
        ) {
            let v = |a: &[f64]| Vector3::new(a[0], a[1], a[2]);
            let interval = ImuInterval::new(
                ImuRates::new(v(&rates[0..3]), v(&rates[3..6]) * 3.0),
                ImuRates::new(v(&rates[6..9]), v(&rates[9..12]) * 3.0),
            );
            let b_g: Vec<_> = (0..n).map(|l| v(&biases[6 * l..6 * l + 3])).collect();
            let b_a: Vec<_> = (0..n).map(|l| v(&biases[6 * l + 3..6 * l + 6]) * 2.0).collect();
            let zero = BodyIncrements { alpha_nb: Vector3::zeros(), dv_b: Vector3::zeros() };
            fn check<T: RealField + Copy, U: StrapdownInput<T>>(
                u: &U,
                b_g: &[Vector3<T>],
                b_a: &[Vector3<T>],
                dt: T,
                zero: BodyIncrements<T>,
            ) -> Result<(), proptest::test_runner::TestCaseError> {
                for interpolation in [SpecificForceInterpolation::Body, SpecificForceInterpolation::Navigation] {
                    let mut out = vec![zero; b_g.len()];
                    u.corrected_body_increments(b_g, b_a, interpolation, dt, &mut out);
                    for (l, o) in out.iter().enumerate() {
                        let expect = u.bias_corrected(&b_g[l], &b_a[l], dt).body_increments(None, interpolation, dt);
                        proptest::prop_assert_eq!(o, &expect, "lane {} of {}, {:?}", l, b_g.len(), interpolation);
                    }
                }
                Ok(())
            }
            check(&interval, &b_g, &b_a, dt, zero)?;
            let increments = ImuIncrements::new(v(&rates[0..3]) * dt, v(&rates[3..6]) * dt);
            check(&increments, &b_g, &b_a, dt, zero)?;
            let narrow = |x: &Vector3<f64>| x.map(|c| c as f32);
            let interval32 = ImuInterval::new(
                ImuRates::new(narrow(&interval.start.omega_ib_b), narrow(&interval.start.f_ib_b)),
                ImuRates::new(narrow(&interval.end.omega_ib_b), narrow(&interval.end.f_ib_b)),
            );
            let b_g32: Vec<_> = b_g.iter().map(narrow).collect();
            let b_a32: Vec<_> = b_a.iter().map(narrow).collect();
            let zero32 = BodyIncrements { alpha_nb: Vector3::zeros(), dv_b: Vector3::zeros() };
            check(&interval32, &b_g32, &b_a32, dt as f32, zero32)?;
        }
    }
}
