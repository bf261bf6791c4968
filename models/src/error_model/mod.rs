//! The phi-angle INS error model as an estim-core process model: the strapdown step
//! as the nominal propagation, an analytic error-state transition Φ, the discrete
//! process noise Q_d, and a structure-exploiting covariance step.
//!
//! # Error state and sign convention
//! The 15 error states are those of [`InsState`] (estim-core's `x_true = x̂ ⊞ δx`):
//! `δx = (δp, δv, φ, δb_a, δb_g)` — δp the NED displacement of the truth from the
//! estimate, m; `δv = v − v̂`, m/s (NED); φ the attitude error resolved in n with
//! `C_b^n = Exp(φ) Ĉ_b^n`, rad; `δb = b − b̂` in body axes (m/s², rad/s). The IMU
//! reads `ω̃ = ω_ib + b_g + n_g`, `f̃ = f_ib + b_a + n_a`, and the mechanization uses
//! `ω̂ = ω̃ − b̂_g`, `f̂ = f̃ − b̂_a`, so
//!
//! `ω_ib − ω̂_ib = −δb_g − n_g`,  `f − f̂ = −δb_a − n_a`.
//!
//! # Continuous error dynamics (derivation)
//! **Attitude.** With `C ≈ (I + [φ×]) Ĉ`, `Ċ = C[ω_ib×] − [ω_in×]C` for truth and
//! estimate, the terms in Ĉ cancel and `[φ̇×] = [(Ĉ δω_ib)×] − [(ω_in × φ)×] − [δω_in×]`,
//! i.e.
//!
//! `φ̇ = −ω_in × φ − δω_in − Ĉ δb_g − Ĉ n_g`,
//!
//! with `δω_in = ω_in(x) − ω_in(x̂) = (∂ω_ie/∂δp + ∂ω_en/∂δp) δp + ∂ω_en/∂v δv`.
//!
//! **Velocity.** `v̇ = C f + g − (2ω_ie + ω_en) × v` and `C f ≈ Ĉf̂ − (Ĉf̂) × φ + Ĉ(f − f̂)`:
//!
//! `δv̇ = −(Ĉ f̂) × φ − Ĉ δb_a − (2ω_ie + ω_en) × δv − (2δω_ie + δω_en) × v + δg − Ĉ n_a`.
//!
//! **Position.** With [`GeodeticPosition`](crate::position::GeodeticPosition)'s ⊞, `δN = δL (R_N + h)`,
//! `δE = δλ (R_E + h) cos L`, `δD = −δh`, differentiating along `L̇ = v_N/(R_N+h)`,
//! `λ̇ = v_E/((R_E+h) cos L)`, `ḣ = −v_D` (the metric scale moves with the estimate):
//!
//! ```text
//! δṄ = δv_N − (v_D δN − v_N δD)/(R_N + h)                       (∂R_N/∂L cancels)
//! δĖ = δv_E + (R_E'/(R_E + h) − tan L)(v_N δE − v_E δN)/(R_N + h)
//!           − (v_D δE − v_E δD)/(R_E + h)                       (R_E' = dR_E/dL)
//! δḊ = δv_D
//! ```
//!
//! **Biases**, per sensor ([`BiasModel`]): random constant `δḃ = 0`; random walk
//! `δḃ = w`, PSD `q`; first-order Gauss–Markov `δḃ = −δb/τ + w`, PSD `2σ²/τ` for a
//! stationary standard deviation σ (the nominal bias decays as `e^{−Δt/τ}` in
//! [`ProcessModel::propagate`], so that the error obeys the same law).
//!
//! The Full model ([`ErrorModelTerms::Full`]) writes these as `F` blocks (see
//! [`CoreBlocks`]): (F1) the position terms above, (F2) `F_φφ = −[ω_in×]`,
//! `F_φp = −∂ω_in/∂δp`, `F_φv = −∂ω_en/∂v`, (F3) `F_vv = −[(2ω_ie+ω_en)×] + [v×]∂ω_en/∂v`,
//! `F_vp = [v×](2∂ω_ie/∂δp + ∂ω_en/∂δp)`, (F4) `F_vp += ∂g/∂δp`
//! ([`normal_gravity_gradient`]), all at the start of the step and only for the
//! terms the mechanization enables ([`StrapdownConfig`]) — it is the linearisation
//! of exactly the configured mechanization. The rate partials are exact, including
//! the ellipsoid's `∂R/∂L`, which textbooks drop (a relative 0.7 % effect).
//!
//! **Low-cost model** ([`ErrorModelTerms::LowCost`], the paper's eqs. 5 and 11):
//! Earth rate, transport rate, Coriolis, gravity error and position curvature dropped,
//!
//! `δṗ = δv`,  `δv̇ = −f^n × φ − Ĉ δb_a − Ĉ n_a`,  `φ̇ = −Ĉ δb_g − Ĉ n_g`.
//!
//! Pair it with a mechanization that has the Earth terms off
//! ([`StrapdownConfig::default`], as [`PhiAngleModel::low_cost`] does); with the
//! Earth terms on, use the Full model.
//!
//! # Relation to the sources
//! The paper (Abdulrahim, Hide, Moore, Hill; their eqs. 1–2) and Titterton & Weston
//! (2004, §12.3) use the same φ (their ψ angle, `Ĉ = (I − [φ×])C`) but the errors
//! *estimate − truth* for velocity, position and the sensor errors: `δv_paper = −δv`,
//! `δp_paper = −δp`, `δω_in,paper = −δω_in`, while their sensor errors
//! `δf = f̂ − f` and `δω_ib = ω̂ − ω` equal our `δb_a`, `δb_g` (plus noise). Their
//!
//! `δv̇ = C δf + (C f) × φ − (2ω_ie + ω_en) × δv − (2δω_ie + δω_en) × v + δg`,
//! `φ̇ = −ω_in × φ + δω_in − C δω_ib`
//!
//! therefore become ours on negating δv, δω_in (and δp, δg): the specific-force
//! term, the bias terms and the δω_in term change sign; the terms linear in the
//! navigation errors alone (`−ω_in × φ`, Coriolis, `δg`) keep their form.
//! Groves (2013, §14.2.4, local-navigation-frame model, F blocks eqs. 14.64–14.71)
//! takes *every* error as estimate − truth, including the attitude
//! (`Ĉ = (I + [δψ×])C`, so `φ = −δψ`) and the biases (`δb_Groves = −δb`): his F
//! equals ours in the navigation blocks (with position converted from curvilinear to
//! NED metres, and up to the `∂R/∂L` terms, which he drops, and the normal-gravity
//! gradient, which he approximates by its radial `2g₀/r_eS` term) and has the opposite
//! sign in the bias columns (`+Ĉ` where we have `−Ĉ`). Every sign here is checked
//! against finite differences of the nonlinear step (`tests/error_model.rs`).
//!
//! # Linearisation point
//! F is evaluated once per step ([`Linearisation`]): attitude at the **middle** of
//! the interval, `Ĉ(t_k) Exp(α/2)` with α the bias-corrected attitude increment (the
//! coning rotation vector of the bias-corrected gyro samples, or `Δθ̃ − b̂_g Δt` for
//! increments, [`crate::strapdown`]); specific force as the mechanization's own
//! interval-mean nav-frame value `f̄^n = Ĉ(t_k) Δv_b / Δt` (which gives the δv–φ
//! block of the nonlinear step exactly); position, velocity and Earth rates at the
//! start, as the mechanization uses them. On a rotating IMU this matters: with the
//! start-of-interval attitude the bias columns would be wrong by ½ωΔt relative
//! (5 % at 600 °/s and 100 Hz); at the midpoint the error is `(ωΔt)²/24`. What
//! remains between Φ and the finite-difference Jacobian of the step is (a) the
//! variation of F within the step that a single F cannot represent, the second Magnus
//! term `[ΔF, F]Δt²/12` — e.g. with the nav-frame specific force going linearly from
//! `f₀^n` to `f₁^n` (Ĉ held fixed) the δv–δb_g block of the step is
//! `[(f₀^n/6 + f₁^n/3)×] Ĉ Δt²` where a constant F gives `[((f₀^n + f₁^n)/4)×] Ĉ Δt²`
//! — and (b) the mechanization's own third-order terms (its trapezoidal position
//! update); `tests/error_model.rs` bounds both and shows that a sign error in any
//! block of F exceeds the bound.
//!
//! # Noise
//! Gyro angle random walk `σ_arw` (rad/s/√Hz = rad/√s) and accelerometer velocity
//! random walk `σ_vrw` (m/s²/√Hz = m/s/√s), per axis ([`ImuNoise`]), and the bias
//! driving noises. `w = (n_a, n_g, w_a, w_g)`, `G = [0; −Ĉ 0 0 0; 0 −Ĉ 0 0; 0 0 I 0;
//! 0 0 0 I]`, and `Q_c = G Q Gᵀ` has blocks `Ĉ diag(σ_vrw²) Ĉᵀ` (δv),
//! `Ĉ diag(σ_arw²) Ĉᵀ` (φ) and the diagonal bias PSDs. Q_d follows from Q_c by the
//! selected [`Discretisation`] ([`discretise`]), so it is consistent with the
//! continuous densities: a white-noise sample per step of standard deviation
//! `σ/√Δt` integrates to the same Q_d, as does a noise of `σ√Δt` on each Δθ or Δv
//! increment of an integrating IMU.
//!
//! # Error injection and reset
//! [`InsState`]'s ⊞ injects δp (through the geodetic chart), δv and the biases
//! additively and φ multiplicatively on the left, `q⁺ = Exp(φ̂) ⊗ q̂`. Its reset
//! Jacobian is block-diagonal: `diag((R_N(L⁺)+h⁺)/(R_N(L)+h), (R_E(L⁺)+h⁺)cos L⁺ /
//! ((R_E(L)+h) cos L), 1)` for δp (the chart's metric moves with the latitude; within
//! 1.6·10⁻⁷ per metre injected of I), I for δv and the biases, and `J_l(φ̂)` for φ;
//! it is tested against `estim_core::jacobian::numerical_reset_jacobian` in
//! `state.rs` (`reset_jacobian_matches_definition`) and `position.rs`.
//!
//! # Designed for augmentation
//! Nothing here assumes N = 15. [`Linearisation`] holds the nominal quantities of a
//! step (including the mean body-frame rates an augmentation needs); [`CoreBlocks`]
//! builds the 3×3 blocks of F and Q_c and writes them into any `SMatrix<T, N, N>` at
//! the offsets of a [`CoreLayout`]; [`discretise`] works for any N (with `M = 2N` for
//! Van Loan) and [`structured_covariance_step`] for any N. A 21-state model with
//! gyro and accelerometer scale factors s_g, s_a (`ω̃ = (I + S_g)ω + b_g + …`) calls
//! `CoreBlocks::write_dynamics` with `CoreLayout::INS`, then adds its own columns
//! `F_φ,sg = −Ĉ diag(ω̄_ib^b)`, `F_v,sa = −Ĉ diag(f̄_ib^b)` from the same
//! [`Linearisation`] and its scale-factor rows; a lever-arm (+3) or platform model
//! adds its blocks the same way, and the structured covariance step picks up the new
//! zero blocks automatically.
//!
//! # References
//! - Abdulrahim, Hide, Moore, Hill, rotating-IMU foot-mounted INS paper: eqs. 1–2
//!   (full phi-angle model), 5 and 11 (low-cost simplification).
//! - P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated
//!   Navigation Systems*, 2nd ed., 2013: §3.2.3 (discretisation, Van Loan), §14.2
//!   (INS error models, local navigation frame).
//! - D. H. Titterton, J. L. Weston, *Strapdown Inertial Navigation Technology*, 2nd
//!   ed., 2004, §12.3 (phi-angle error equations).
//! - C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE
//!   Trans. Automatic Control 23(3), 1978.

mod covariance;
mod discretise;
mod dynamics;
mod low_cost;

use core::marker::PhantomData;

use nalgebra::{RealField, SMatrix, Vector3};
use thiserror::Error;

use estim_core::{Discrete, ModelError, ProcessModel};

use crate::earth::GravityModel;
use crate::state::InsState;
use crate::strapdown::{
    check_step, step, step_corrected, ImuInterval, StrapdownConfig, StrapdownError, StrapdownInput,
};

pub(crate) use covariance::structured_discrete;
pub use covariance::{
    block_covariance_step, classify_block, covariance_step_cost, dense_covariance_step,
    partitioned_covariance_step, structured_covariance_step, BlockKind, CovarianceStepCost,
};
pub use discretise::discretise;
pub use dynamics::{normal_gravity_gradient, CoreBlocks, CoreLayout, Linearisation};
pub use low_cost::low_cost_covariance_step;

/// Which terms of the phi-angle error model are kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ErrorModelTerms {
    /// The paper's eqs. 1–2 with everything the configured mechanization contains:
    /// Earth rate, transport rate, Coriolis (as enabled), gravity gradient and the
    /// curvilinear position terms.
    Full,
    /// The paper's eqs. 5 and 11: `δṗ = δv`, `δv̇ = −f^n × φ − Ĉ δb_a`,
    /// `φ̇ = −Ĉ δb_g` (plus bias dynamics). For a mechanization with the Earth terms
    /// off.
    #[default]
    LowCost,
}

/// How F and Q_c are turned into Φ and Q_d over a step ([`discretise`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Discretisation {
    /// `Φ = I + FΔt`, `Q_d = Q_c Δt`.
    FirstOrder,
    /// `Φ = I + FΔt + ½F²Δt²`, `Q_d = ½(Φ Q_c Φᵀ + Q_c)Δt` (trapezoidal, PSD).
    #[default]
    SecondOrder,
    /// Exact for constant F over the step: Van Loan's 2N×2N matrix exponential.
    VanLoan,
}

/// The stochastic model of one sensor triad's bias (body axes, per axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BiasModel<T> {
    /// `ḃ = 0`: an unknown constant (turn-on bias).
    RandomConstant,
    /// `ḃ = w`, w white with the given density per axis (gyro: rad/s/√s, accel:
    /// m/s²/√s); the PSD is `density²`.
    RandomWalk {
        /// Driving-noise density per axis.
        density: Vector3<T>,
    },
    /// `ḃ = −b/τ + w`, stationary standard deviation σ, PSD `2σ²/τ`.
    GaussMarkov {
        /// Stationary standard deviation per axis (rad/s or m/s²).
        sigma: Vector3<T>,
        /// Correlation time per axis, s (> 0).
        tau: Vector3<T>,
    },
}

impl<T: RealField + Copy> BiasModel<T> {
    fn validate(&self) -> Result<(), ErrorModelError> {
        let ok = |v: &Vector3<T>| v.iter().all(|x| x.is_finite() && *x >= T::zero());
        match self {
            BiasModel::RandomConstant => Ok(()),
            BiasModel::RandomWalk { density } if ok(density) => Ok(()),
            BiasModel::GaussMarkov { sigma, tau }
                if ok(sigma) && tau.iter().all(|t| t.is_finite() && *t > T::zero()) =>
            {
                Ok(())
            }
            _ => Err(ErrorModelError::InvalidParameter(
                "bias model: densities and σ must be finite and ≥ 0, τ finite and > 0",
            )),
        }
    }
}

/// The IMU noise model: white-noise densities and the bias models.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuNoise<T> {
    /// Gyro angle random walk per axis, rad/s/√Hz (= rad/√s).
    pub gyro_arw: Vector3<T>,
    /// Accelerometer velocity random walk per axis, m/s²/√Hz (= m/s/√s).
    pub accel_vrw: Vector3<T>,
    /// Gyro bias model (rad/s).
    pub gyro_bias: BiasModel<T>,
    /// Accelerometer bias model (m/s²).
    pub accel_bias: BiasModel<T>,
}

impl<T: RealField + Copy> ImuNoise<T> {
    /// The same densities on all three axes of each triad.
    pub fn isotropic(gyro_arw: T, accel_vrw: T, gyro_bias: BiasModel<T>, accel_bias: BiasModel<T>) -> Self {
        Self {
            gyro_arw: Vector3::repeat(gyro_arw),
            accel_vrw: Vector3::repeat(accel_vrw),
            gyro_bias,
            accel_bias,
        }
    }

    fn validate(&self) -> Result<(), ErrorModelError> {
        let ok = |v: &Vector3<T>| v.iter().all(|x| x.is_finite() && *x >= T::zero());
        if !(ok(&self.gyro_arw) && ok(&self.accel_vrw)) {
            return Err(ErrorModelError::InvalidParameter(
                "noise densities must be finite and ≥ 0",
            ));
        }
        self.gyro_bias.validate()?;
        self.accel_bias.validate()
    }
}

/// Why the error model refused its input or configuration.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ErrorModelError {
    /// A configuration value outside its domain.
    #[error("invalid error-model parameter: {0}")]
    InvalidParameter(&'static str),
    /// The time step is zero, negative or not finite (its value, as f64).
    #[error("invalid time step {0} (must be positive and finite)")]
    InvalidTimeStep(f64),
    /// An input or an intermediate result is NaN or infinite.
    #[error("non-finite {0}")]
    NonFinite(&'static str),
    /// The state is outside the model's domain (e.g. at a pole).
    #[error("outside the error model's domain: {0}")]
    Domain(&'static str),
    /// A core block does not fit in the error vector.
    #[error("block {block} at {start} does not fit in an error vector of dimension {dim}")]
    Layout {
        /// Which block.
        block: &'static str,
        /// Its first index.
        start: usize,
        /// The error-vector dimension.
        dim: usize,
    },
    /// Mis-sized generic parameters.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    Dimension {
        /// What was mis-sized.
        what: &'static str,
        /// The expected size.
        expected: usize,
        /// The size given.
        got: usize,
    },
    /// The mechanization step failed.
    #[error("mechanization: {0}")]
    Strapdown(#[from] StrapdownError),
}

impl From<ErrorModelError> for ModelError {
    fn from(e: ErrorModelError) -> Self {
        match e {
            ErrorModelError::NonFinite(what) => ModelError::NonFinite(what),
            ErrorModelError::Dimension { what, expected, got } => {
                ModelError::Dimension { what, expected, got }
            }
            ErrorModelError::Strapdown(s) => s.into(),
            other => ModelError::Domain(other.to_string()),
        }
    }
}

/// The 15-state phi-angle INS error model as an estim-core [`ProcessModel`] over
/// [`InsState`] with an IMU input `U` (module documentation for the equations, frames
/// and units).
///
/// The input form is a type parameter, [`ImuInterval`] rate samples by default (so
/// `PhiAngleModel<f64>` is the rate-sample model); `PhiAngleModel<T,
/// `[`ImuIncrements`](crate::strapdown::ImuIncrements)`<T>>` takes the Δθ, Δv
/// increments of an integrating IMU ([`crate::strapdown`], "Two input forms"). The
/// constructors build the rate-sample model; [`PhiAngleModel::with_input`] switches
/// the form. The error dynamics are the same for both — only the nominal step and the
/// linearisation point ([`Linearisation`]: mid-interval attitude, mean specific force,
/// mean rates) come from the input — and the white-noise densities keep their meaning:
/// an angle random walk σ_arw adds `σ_arw √Δt` (rad) of noise to each Δθ, exactly as
/// a rate-sample noise of `σ_arw/√Δt` integrates to.
///
/// - `propagate`: the strapdown step ([`step`]) with this model's mechanization
///   configuration, then the Gauss–Markov bias decay `b̂ ← e^{−Δt/τ} b̂`;
/// - `discretise`: Φ from the analytic F and Q_d from `Q_c = G Q Gᵀ` by the selected
///   [`Discretisation`], from one linearisation (and, with Van Loan, one 30×30
///   exponential; [`PhiAngleModel::discrete`]), with [`structured_covariance_step`] as
///   the declared covariance step.
///
/// # Example
/// ```
/// use estim_core::{Ekf, Estimator, ProcessModel};
/// use estim_models::error_model::{BiasModel, ImuNoise, PhiAngleModel};
/// use estim_models::{GeodeticPosition, ImuInterval, ImuRates, InsState};
/// use nalgebra::{SMatrix, UnitQuaternion, Vector3};
///
/// let noise = ImuNoise::isotropic(1e-3, 1e-2, BiasModel::RandomConstant, BiasModel::RandomConstant);
/// let model = PhiAngleModel::low_cost(noise).unwrap();
/// let x0 = InsState::new(GeodeticPosition::from_degrees(52.0, 0.0, 0.0), Vector3::zeros(), UnitQuaternion::identity());
/// let imu = ImuInterval::constant(ImuRates::new(Vector3::zeros(), Vector3::new(0.0, 0.0, -9.81)));
/// let mut ekf = Ekf::new(x0, SMatrix::<f64, 15, 15>::identity() * 1e-4).unwrap();
/// ekf.predict(&model, &imu, 0.01).unwrap();
/// // Position variance grows by the velocity variance × Δt² (and a little noise).
/// assert!(ekf.covariance()[(0, 0)] > 1e-4);
/// let phi = estim_core::jacobian::transition(&model, &x0, &imu, 0.01).unwrap();
/// assert!((phi[(0, 3)] - 0.01).abs() < 1e-15); // δp ← δv Δt
///
/// // The same model on the increments of an integrating IMU.
/// use estim_models::ImuIncrements;
/// let increments_model = model.with_input::<ImuIncrements<f64>>();
/// let still = ImuIncrements::new(Vector3::zeros(), Vector3::new(0.0, 0.0, -9.81 * 0.01));
/// let phi_inc = estim_core::jacobian::transition(&increments_model, &x0, &still, 0.01).unwrap();
/// assert!((phi_inc - phi).amax() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhiAngleModel<T: RealField + Copy, U = ImuInterval<T>> {
    mechanization: StrapdownConfig<T>,
    terms: ErrorModelTerms,
    noise: ImuNoise<T>,
    discretisation: Discretisation,
    input: PhantomData<fn() -> U>,
}

/// The constructors build the rate-sample model ([`ImuInterval`] input, the default);
/// [`PhiAngleModel::with_input`] turns it into a model of another input form.
impl<T: RealField + Copy> PhiAngleModel<T> {
    /// A model for `mechanization` with the given terms, noise and discretisation.
    ///
    /// # Errors
    /// [`ErrorModelError::InvalidParameter`] for negative or non-finite densities or σ,
    /// or a non-positive τ; [`ErrorModelError::NonFinite`] for a non-finite constant
    /// gravity.
    pub fn new(
        mechanization: StrapdownConfig<T>,
        terms: ErrorModelTerms,
        noise: ImuNoise<T>,
        discretisation: Discretisation,
    ) -> Result<Self, ErrorModelError> {
        noise.validate()?;
        if let GravityModel::Constant(g) = mechanization.gravity {
            if !g.is_finite() {
                return Err(ErrorModelError::NonFinite("gravity"));
            }
        }
        Ok(Self {
            mechanization,
            terms,
            noise,
            discretisation,
            input: PhantomData,
        })
    }

    /// The paper's low-cost model: Earth terms off in the mechanization
    /// ([`StrapdownConfig::default`], WGS-84 gravity), [`ErrorModelTerms::LowCost`],
    /// second-order discretisation.
    pub fn low_cost(noise: ImuNoise<T>) -> Result<Self, ErrorModelError> {
        Self::new(
            StrapdownConfig::default(),
            ErrorModelTerms::LowCost,
            noise,
            Discretisation::SecondOrder,
        )
    }

    /// The full model: Earth rate, transport rate and Coriolis on
    /// ([`StrapdownConfig::full`]), [`ErrorModelTerms::Full`], second-order
    /// discretisation.
    pub fn full(gravity: GravityModel<T>, noise: ImuNoise<T>) -> Result<Self, ErrorModelError> {
        Self::new(
            StrapdownConfig::full(gravity),
            ErrorModelTerms::Full,
            noise,
            Discretisation::SecondOrder,
        )
    }
}

impl<T: RealField + Copy, U> PhiAngleModel<T, U> {
    /// The same model with another discretisation.
    pub fn with_discretisation(self, discretisation: Discretisation) -> Self {
        Self {
            discretisation,
            ..self
        }
    }

    /// The mechanization configuration `propagate` runs.
    pub fn mechanization(&self) -> &StrapdownConfig<T> {
        &self.mechanization
    }

    /// The error-model terms.
    pub fn terms(&self) -> ErrorModelTerms {
        self.terms
    }

    /// The noise model.
    pub fn noise(&self) -> &ImuNoise<T> {
        &self.noise
    }

    /// The discretisation.
    pub fn discretisation(&self) -> Discretisation {
        self.discretisation
    }

    /// The same model (mechanization, terms, noise, discretisation) on the IMU input
    /// form `V`, e.g. `model.with_input::<ImuIncrements<f64>>()` for an integrating
    /// IMU's Δθ, Δv increments.
    pub fn with_input<V: StrapdownInput<T>>(self) -> PhiAngleModel<T, V> {
        PhiAngleModel {
            mechanization: self.mechanization,
            terms: self.terms,
            noise: self.noise,
            discretisation: self.discretisation,
            input: PhantomData,
        }
    }
}

impl<T: RealField + Copy, U: StrapdownInput<T>> PhiAngleModel<T, U> {
    /// The nominal biases' Gauss–Markov decay over `dt` s (1 for the other bias
    /// models).
    fn decay_biases(&self, mut next: InsState<T>, dt: T) -> InsState<T> {
        Self::apply_decays(&mut next, &self.decays(dt));
        next
    }

    /// The accelerometer and gyro bias decays over `dt` s.
    fn decays(&self, dt: T) -> (Vector3<T>, Vector3<T>) {
        (self.noise.accel_bias.decay(dt), self.noise.gyro_bias.decay(dt))
    }

    /// `x`'s nominal biases times the decays `(accelerometer, gyro)`.
    fn apply_decays(x: &mut InsState<T>, (decay_a, decay_g): &(Vector3<T>, Vector3<T>)) {
        x.b_a = x.b_a.component_mul(decay_a);
        x.b_g = x.b_g.component_mul(decay_g);
    }

    /// The linearisation point of a step from `x` over `imu`, `dt` s.
    pub fn linearise(&self, x: &InsState<T>, imu: &U, dt: T) -> Result<Linearisation<T>, ErrorModelError> {
        Linearisation::new(&self.mechanization, x, imu, dt)
    }

    /// The continuous-time `F` and noise density `Q_c = G Q Gᵀ` (15×15) of a step.
    #[allow(clippy::type_complexity)]
    pub fn continuous(
        &self,
        x: &InsState<T>,
        imu: &U,
        dt: T,
    ) -> Result<(SMatrix<T, 15, 15>, SMatrix<T, 15, 15>), ErrorModelError> {
        let lin = self.linearise(x, imu, dt)?;
        let blocks = CoreBlocks::new(&lin, self.terms, &self.mechanization, &self.noise)?;
        let mut f = SMatrix::<T, 15, 15>::zeros();
        let mut q_c = SMatrix::<T, 15, 15>::zeros();
        blocks.write_dynamics(&mut f, &CoreLayout::INS)?;
        blocks.write_noise_density(&mut q_c, &CoreLayout::INS)?;
        Ok((f, q_c))
    }

    /// Φ and Q_d of a step, from one linearisation (and, with Van Loan, one
    /// exponential).
    ///
    /// The low-cost terms with the first- or second-order discretisation take the
    /// block-wise closed form (equal to [`discretise`] of [`continuous`](Self::continuous)
    /// to rounding; the fast path's module documentation, `low_cost.rs`); everything
    /// else is `discretise(continuous(…))`.
    #[allow(clippy::type_complexity)]
    pub fn discrete(
        &self,
        x: &InsState<T>,
        imu: &U,
        dt: T,
    ) -> Result<(SMatrix<T, 15, 15>, SMatrix<T, 15, 15>), ErrorModelError> {
        let mut phi = SMatrix::<T, 15, 15>::zeros();
        let mut q_d = SMatrix::<T, 15, 15>::zeros();
        self.discrete_into(x, imu, dt, &mut phi, &mut q_d)?;
        Ok((phi, q_d))
    }

    /// [`discrete`](Self::discrete) written into `phi` and `q_d` (every entry).
    fn discrete_into(
        &self,
        x: &InsState<T>,
        imu: &U,
        dt: T,
        phi: &mut SMatrix<T, 15, 15>,
        q_d: &mut SMatrix<T, 15, 15>,
    ) -> Result<(), ErrorModelError> {
        if self.terms == ErrorModelTerms::LowCost {
            let lin = self.linearise(x, imu, dt)?;
            if low_cost::low_cost_discrete_into(self.discretisation, &lin, &self.noise, phi, q_d)? {
                return Ok(());
            }
        }
        let (f, q_c) = self.continuous(x, imu, dt)?;
        (*phi, *q_d) = discretise::<T, 15, 30>(self.discretisation, &f, &q_c, dt)?;
        Ok(())
    }
}

impl<T: RealField + Copy, U: StrapdownInput<T>> ProcessModel<T, 15> for PhiAngleModel<T, U> {
    type State = InsState<T>;
    type Input = U;

    fn propagate(&self, x: &InsState<T>, u: &U, dt: T) -> Result<InsState<T>, ModelError> {
        let next = step(&self.mechanization, x, u, dt)?;
        Ok(self.decay_biases(next, dt))
    }

    /// [`propagate`](Self::propagate) with the bias decays `e^{−Δt/τ}` evaluated once.
    fn propagator<'a>(
        &'a self,
        u: &'a U,
        dt: T,
    ) -> impl Fn(&InsState<T>) -> Result<InsState<T>, ModelError> + 'a {
        let decays = self.decays(dt);
        move |x| {
            let mut next = step(&self.mechanization, x, u, dt)?;
            Self::apply_decays(&mut next, &decays);
            Ok(next)
        }
    }

    /// Four states at a time where the mechanization's vector form applies (f64 on a
    /// CPU with AVX2, Earth and transport rates off; `strapdown/avx2.rs`), the same as
    /// [`propagate`](Self::propagate) to rounding; a batch it declines, and every other
    /// case, one state at a time (so the errors are `propagate`'s).
    fn propagate_many(&self, xs: &mut [InsState<T>], u: &U, dt: T) -> Result<(), ModelError> {
        let decays = self.decays(dt);
        for xs in xs.chunks_mut(crate::strapdown::LANES) {
            if !crate::strapdown::steps_in_lanes(&self.mechanization, xs, u, dt) {
                for x in xs.iter_mut() {
                    *x = step(&self.mechanization, x, u, dt)?;
                }
            }
            for x in xs.iter_mut() {
                Self::apply_decays(x, &decays);
            }
        }
        Ok(())
    }

    /// Φ and Q_d from one linearisation ([`Self::discrete`]), with the structured
    /// covariance step: [`low_cost_covariance_step`] for the low-cost terms,
    /// [`structured_covariance_step`] otherwise.
    fn discretise(&self, x: &InsState<T>, u: &U, dt: T) -> Result<Discrete<T, 15>, ModelError> {
        // Built in place: Φ and Q_d are written straight into the returned step.
        let mut step = Discrete::analytic(SMatrix::zeros(), SMatrix::zeros());
        let Discrete {
            transition: Some(phi),
            noise,
            ..
        } = &mut step
        else {
            return Err(ModelError::Domain("unreachable: the step holds Φ".into()));
        };
        self.discrete_into(x, u, dt, phi, noise)?;
        step.covariance_step = Some(match self.terms {
            ErrorModelTerms::LowCost => low_cost_covariance_step::<T>,
            ErrorModelTerms::Full => structured_covariance_step::<T, 15>,
        });
        Ok(step)
    }

    /// Q_d of [`discretise`](Self::discretise) (the same to the bit) without forming
    /// Φ, for the low-cost terms with the first- or second-order discretisation.
    fn process_noise(&self, x: &InsState<T>, u: &U, dt: T) -> Result<SMatrix<T, 15, 15>, ModelError> {
        if self.terms == ErrorModelTerms::LowCost {
            let lin = self.linearise(x, u, dt)?;
            let mut q_d = SMatrix::<T, 15, 15>::zeros();
            if low_cost::low_cost_noise_into(self.discretisation, &lin, &self.noise, &mut q_d)? {
                return Ok(q_d);
            }
        }
        Ok(self.discretise(x, u, dt)?.noise)
    }

    /// The low-cost terms with the first- or second-order discretisation: `Φ P Φᵀ +
    /// Q_d` straight from the blocks of Φ and Q_d (`low_cost.rs`, "The fused step"),
    /// from the same linearisation and blocks as [`discretise`](Self::discretise), and
    /// the state of [`propagate`](Self::propagate), the two from one bias correction
    /// (and, with the Earth and transport rates off, one set of body increments);
    /// `None` for the full terms and for Van Loan.
    fn fused_step(
        &self,
        x: &InsState<T>,
        u: &U,
        dt: T,
        p: &SMatrix<T, 15, 15>,
        out: &mut SMatrix<T, 15, 15>,
    ) -> Result<Option<InsState<T>>, ModelError> {
        if self.terms != ErrorModelTerms::LowCost || self.discretisation == Discretisation::VanLoan {
            return Ok(None);
        }
        let config = &self.mechanization;
        // The mechanization's checks include the linearisation's (dt, state, input).
        check_step(config, x, u, dt)?;
        let corrected = u.bias_corrected(&x.b_g, &x.b_a, dt);
        let inc = corrected.body_increments(None, config.interpolation, dt);
        let lin = Linearisation::from_corrected(x, &corrected, &inc, dt)?;
        if !low_cost::low_cost_fused_step(self.discretisation, &lin, &self.noise, p, out)? {
            return Ok(None);
        }
        let next = step_corrected(config, x, &corrected, Some(&inc), dt)?;
        Ok(Some(self.decay_biases(next, dt)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use estim_core::Manifold;

    #[test]
    fn rejects_bad_parameters() {
        let good = ImuNoise::isotropic(1e-3, 1e-2, BiasModel::RandomConstant, BiasModel::RandomConstant);
        assert!(PhiAngleModel::low_cost(good).is_ok());
        let mut bad = good;
        bad.gyro_arw.x = -1.0;
        assert!(matches!(
            PhiAngleModel::low_cost(bad),
            Err(ErrorModelError::InvalidParameter(_))
        ));
        let mut bad = good;
        bad.accel_bias = BiasModel::GaussMarkov {
            sigma: Vector3::repeat(0.1),
            tau: Vector3::new(1.0, 0.0, 1.0),
        };
        assert!(PhiAngleModel::low_cost(bad).is_err());
        let mut bad = good;
        bad.gyro_bias = BiasModel::RandomWalk {
            density: Vector3::new(f64::NAN, 0.0, 0.0),
        };
        assert!(PhiAngleModel::low_cost(bad).is_err());
        assert!(matches!(
            PhiAngleModel::full(GravityModel::Constant(f64::INFINITY), good),
            Err(ErrorModelError::NonFinite("gravity"))
        ));
        let e: ModelError = ErrorModelError::InvalidTimeStep(0.0).into();
        assert!(matches!(e, ModelError::Domain(_)));
    }

    #[test]
    fn the_propagator_batches_and_noise_are_propagates_and_discretises() {
        use crate::strapdown::ImuRates;
        use estim_core::ProcessModel;
        let x = InsState {
            b_a: Vector3::new(0.02, -0.01, 0.03),
            b_g: Vector3::new(1e-3, -2e-3, 5e-4),
            ..InsState::new(
                crate::position::GeodeticPosition::new(0.9, 0.1, 50.0),
                Vector3::new(1.0, 0.5, 0.0),
                nalgebra::UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
            )
        };
        let u = ImuInterval::constant(ImuRates::new(
            Vector3::new(0.1, 0.6, 0.0),
            Vector3::new(0.5, 0.2, -9.8),
        ));
        let markov = BiasModel::GaussMarkov {
            sigma: Vector3::repeat(1e-3),
            tau: Vector3::new(100.0, 300.0, 100.0),
        };
        let walk = BiasModel::RandomWalk {
            density: Vector3::repeat(1e-4),
        };
        for (accel, gyro) in [(markov, walk), (walk, markov), (markov, markov)] {
            let noise = ImuNoise::isotropic(1e-3, 1e-2, accel, gyro);
            for model in [
                PhiAngleModel::low_cost(noise).unwrap(),
                PhiAngleModel::full(GravityModel::Wgs84, noise).unwrap(),
            ] {
                let f = model.propagator(&u, 0.01);
                assert_eq!(f(&x).unwrap(), model.propagate(&x, &u, 0.01).unwrap());
                for d in [
                    Discretisation::FirstOrder,
                    Discretisation::SecondOrder,
                    Discretisation::VanLoan,
                ] {
                    let m = model.with_discretisation(d);
                    assert_eq!(
                        m.process_noise(&x, &u, 0.01).unwrap(),
                        m.discretise(&x, &u, 0.01).unwrap().noise,
                        "{d:?}"
                    );
                }
                assert!(model.process_noise(&x, &u, -0.01).is_err());
                let mut bad = x;
                bad.v_n.y = f64::NAN;
                assert!(f(&bad).is_err());
                // Seven states (a batch of four and one of three) as `propagate` steps
                // them, to rounding (the full model's Earth terms take the scalar path).
                let states: Vec<InsState<f64>> = (0..7)
                    .map(|k| {
                        let mut s = x;
                        s.position.lat += k as f64 * 1e-7;
                        s.v_n.x += 0.1 * k as f64;
                        s.b_g.z -= 1e-4 * k as f64;
                        s
                    })
                    .collect();
                let mut many = states.clone();
                model.propagate_many(&mut many, &u, 0.01).unwrap();
                for (s, m) in states.iter().zip(&many) {
                    let want = model.propagate(s, &u, 0.01).unwrap();
                    assert!((m.boxminus(&want)).amax() < 1e-9, "{m:?} vs {want:?}");
                    assert_eq!((m.b_a, m.b_g), (want.b_a, want.b_g));
                }
                // A failing state fails the batch with `propagate`'s error.
                let mut failing = states.clone();
                failing[5] = bad;
                assert_eq!(
                    model.propagate_many(&mut failing, &u, 0.01),
                    Err(model.propagate(&bad, &u, 0.01).unwrap_err())
                );
            }
        }
    }

    #[test]
    fn runs_in_f32() {
        use crate::strapdown::ImuRates;
        use estim_core::ProcessModel;
        let noise = ImuNoise::isotropic(
            1e-3f32,
            1e-2,
            BiasModel::GaussMarkov {
                sigma: Vector3::repeat(1e-3),
                tau: Vector3::repeat(100.0),
            },
            BiasModel::RandomWalk {
                density: Vector3::repeat(1e-4),
            },
        );
        let x = InsState::new(
            crate::position::GeodeticPosition::new(0.9f32, 0.1, 50.0),
            Vector3::new(1.0, 0.5, 0.0),
            nalgebra::UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        );
        let u = ImuInterval::constant(ImuRates::new(
            Vector3::new(0.1, 0.6, 0.0),
            Vector3::new(0.5, 0.2, -9.8),
        ));
        for model in [
            PhiAngleModel::low_cost(noise).unwrap(),
            PhiAngleModel::full(GravityModel::Wgs84, noise).unwrap(),
        ] {
            let mut last: Option<SMatrix<f32, 15, 15>> = None;
            for d in [
                Discretisation::FirstOrder,
                Discretisation::SecondOrder,
                Discretisation::VanLoan,
            ] {
                let (phi, q) = model.with_discretisation(d).discrete(&x, &u, 0.01).unwrap();
                assert!(phi.iter().chain(q.iter()).all(|v| v.is_finite()));
                assert!((phi[(0, 3)] - 0.01).abs() < 1e-6);
                if let Some(prev) = last {
                    assert!((phi - prev).amax() < 1e-3);
                }
                last = Some(phi);
            }
            assert!(model.propagate(&x, &u, 0.01).unwrap().is_finite());
        }
    }

    #[test]
    fn discretise_is_one_discretisation_with_the_structured_step() {
        use crate::strapdown::{ImuIncrements, ImuRates};
        let noise = ImuNoise::isotropic(1e-3, 1e-2, BiasModel::RandomConstant, BiasModel::RandomConstant);
        let model = PhiAngleModel::full(GravityModel::Wgs84, noise)
            .unwrap()
            .with_discretisation(Discretisation::VanLoan);
        let x = InsState::new(
            crate::position::GeodeticPosition::new(0.9, 0.1, 50.0),
            Vector3::new(1.0, 0.5, 0.0),
            nalgebra::UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        );
        let u = ImuInterval::new(
            ImuRates::new(Vector3::new(0.1, 0.6, 0.0), Vector3::new(0.5, 0.2, -9.8)),
            ImuRates::new(Vector3::new(0.2, 0.5, 0.1), Vector3::new(0.4, 0.3, -9.7)),
        );
        let step = model.discretise(&x, &u, 0.01).unwrap();
        let (phi, q) = model.discrete(&x, &u, 0.01).unwrap();
        assert_eq!(step.transition, Some(phi));
        assert_eq!(step.noise, q);
        assert_eq!(
            estim_core::jacobian::transition(&model, &x, &u, 0.01).unwrap(),
            phi
        );
        // The declared covariance step is the structured one.
        let p = SMatrix::<f64, 15, 15>::from_fn(|i, j| if i == j { 1e-2 } else { 1e-4 });
        assert!(step.covariance_step.is_some());
        assert_eq!(
            step.propagate_covariance(&p, &phi),
            structured_covariance_step(&p, &phi, &q)
        );
        let inc = ImuIncrements::from_interval(&u, 0.01);
        let m = model.with_input::<ImuIncrements<f64>>();
        let step = m.discretise(&x, &inc, 0.01).unwrap();
        let (phi, q) = m.discrete(&x, &inc, 0.01).unwrap();
        assert_eq!((step.transition, step.noise), (Some(phi), q));
    }

    #[test]
    fn gauss_markov_psd_gives_the_stationary_sigma() {
        // Stationary variance of ḃ = −b/τ + w is q τ / 2 = σ².
        let m = BiasModel::GaussMarkov {
            sigma: Vector3::new(0.1f64, 0.2, 0.3),
            tau: Vector3::new(10.0, 20.0, 5.0),
        };
        let psd = m.psd();
        let rate = m.decay_rate();
        for i in 0..3 {
            let stationary = psd[i] / (-2.0 * rate[i]);
            assert!((stationary.sqrt() - [0.1, 0.2, 0.3][i]).abs() < 1e-15);
        }
        assert!((m.decay(2.0)[2] - (-0.4f64).exp()).abs() < 1e-16);
    }
}
