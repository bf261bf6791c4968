//! The zero-velocity update (ZUPT): while the foot is in stance its velocity is zero,
//! a pseudo-measurement of the INS velocity (DESIGN §2.2, §5).
//!
//! # Measurement
//! Frames: n = local-level NED, b = the IMU's sensing axes; SI units (m/s, rad/s, m).
//! The INS state ([`InsState`]) is that of the IMU's sensing point, with the crate
//! error conventions of estim-models ([`estim_models::state`]): `δv = v − v̂`,
//! `C_b^n = Exp(φ) Ĉ_b^n` (φ global, nav frame), `δb_g = b_g − b̂_g`.
//!
//! **Plain ZUPT** (Foxlin 2005; the ZUPT-aided filter that Skog et al. 2010's detectors
//! feed, as in their OpenShoe code): the IMU is still,
//!
//! `z = 0 = h(x) + v`,  `h(x) = v^n`,  `v ~ N(0, σ² I₃)`,
//!
//! `H = [0  I  0  0  0]` over `(δp, δv, φ, δb_a, δb_g)`. DESIGN §6: σ = 0.01 m/s.
//!
//! **ZUPT with a known lever arm** (DESIGN §5, a rotating IMU): the IMU turns on a
//! platform fixed to the foot ([`Platform`]) and its sensing point sits at `r^b` from
//! the rotation axis (m, body axes, pointing *from the axis to the sensing point*).
//! In stance the axis point is still, so the sensing point moves with the rigid-body
//! velocity `u^n = C_b^n (ω_ib^b × r^b)` ([`estim_models::platform::lever_arm_velocity`];
//! Groves 2013, §14.3, with the Earth-rate term dropped). The INS velocity is that
//! sensing point's velocity, so the foot's stillness reads
//!
//! `z = 0 = h(x) + v`,  `h(x) = v^n − C_b^n ((ω̃ − b_g) × r^b)`,
//!
//! with ω̃ the raw gyro sample of the update epoch (rad/s, body axes) and the state's
//! own gyro bias. The sample is the measurement's **context** (estim-core's
//! `MeasurementModel::Context`, here `Vector3<T>`): it is passed to every update with
//! the measurement, so the model holds no per-sample state. Correcting the raw sample
//! inside `predict` makes h a function of the state (and the context) alone, so that
//! the analytic H — including its δb_g block — is the derivative of `predict`.
//! With `ω̂ = ω̃ − b̂_g`, `û = Ĉ_b^n (ω̂ × r^b)` and
//! [`LeverArmJacobians`](estim_models::platform::LeverArmJacobians)
//! (`δu = −[û×] φ + Ĉ [r×] δb_g`),
//!
//! `H = [0  I  [û×]  0  −Ĉ_b^n [r^b×]]`.
//!
//! **Declared structure** (estim-core's `Structure`, which lets the engines skip the
//! dense products with H): the plain ZUPT is the selection of the δv columns 3, 4, 5
//! (and exactly linear: the velocity error is additive), and so is a ZUPT whose lever
//! arm is exactly zero; the lever-arm ZUPT is zero on δp and δb_a and declares the
//! column block δv..δb_g (3..15).
//!
//! 10 mm at 36 °/s is |u| = 6.3 mm/s — two thirds of σ, on every stance sample: a plain
//! ZUPT on such an IMU is biased (the truth does not satisfy its measurement equation),
//! and the lever-arm ZUPT is not. The gyro noise enters the lever-arm term as
//! `C (n_g × r)`, |n_g| |r| ≈ 5·10⁻⁵ m/s for 0.3 °/s and 10 mm, negligible next to σ.
//!
//! For a lever arm that is *estimated* (18 states) use
//! [`estim_models::augmented::LeverArmZupt`] on
//! [`LeverArmState`](estim_models::augmented::LeverArmState), which has the same
//! measurement with the extra block `H_δr = −Ĉ [ω̂×]`; this type is for the 15-state
//! filter with a known (calibrated) lever arm.
//!
//! # Sources
//! - E. Foxlin, "Pedestrian tracking with shoe-mounted inertial sensors", IEEE Computer
//!   Graphics and Applications 25(6), 38–46, 2005 (ZUPT as a Kalman pseudo-measurement).
//! - I. Skog, P. Händel, J.-O. Nilsson, J. Rantakokko, "Zero-velocity detection — an
//!   algorithm evaluation", IEEE Trans. Biomed. Eng. 57(11), 2657–2666, 2010.
//! - Abdulrahim, Hide, Moore, Hill (the rotating-IMU paper): ZUPT and the
//!   observability it gives (eqs. 7–13).
//! - P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated
//!   Navigation Systems*, 2nd ed., 2013, §14.3 (lever-arm velocity).

use nalgebra::{Matrix3, RealField, SMatrix, Vector3};
use thiserror::Error;

use estim_core::{MeasurementModel, ModelError, Structure};
use estim_models::platform::{lever_arm_velocity, lever_arm_velocity_jacobians};
use estim_models::{InsState, Platform};

/// The ZUPT velocity noise σ of DESIGN §6, m/s.
pub const DEFAULT_ZUPT_SIGMA: f64 = 0.01;

/// Why a stance pseudo-measurement ([`Zupt`], [`Zaru`](crate::zaru::Zaru)) was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum StanceUpdateError {
    /// A parameter outside its domain.
    #[error("invalid {name}: {reason}")]
    InvalidParameter {
        /// Which parameter.
        name: &'static str,
        /// What it must satisfy.
        reason: &'static str,
    },
    /// An input (a gyro sample, a lever arm) is NaN or infinite.
    #[error("non-finite {0}")]
    NonFinite(&'static str),
}

impl From<StanceUpdateError> for ModelError {
    fn from(e: StanceUpdateError) -> Self {
        match e {
            StanceUpdateError::NonFinite(what) => ModelError::NonFinite(what),
            other => ModelError::Domain(other.to_string()),
        }
    }
}

/// Validate a noise standard deviation: finite and > 0.
pub(crate) fn positive_sigma<T: RealField + Copy>(
    sigma: T,
    name: &'static str,
) -> Result<T, StanceUpdateError> {
    if sigma.is_finite() && sigma > T::zero() {
        Ok(sigma)
    } else {
        Err(StanceUpdateError::InvalidParameter {
            name,
            reason: "must be finite and > 0",
        })
    }
}

fn finite3<T: RealField + Copy>(v: Vector3<T>, what: &'static str) -> Result<Vector3<T>, StanceUpdateError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(StanceUpdateError::NonFinite(what))
    }
}

/// The zero-velocity update on the 15-state [`InsState`], plain or with a known lever
/// arm (module documentation for the equations, frames, units and sources).
///
/// - plain ([`Zupt::new`]): `h(x) = v^n`, `H = [0 I 0 0 0]`;
/// - with a lever arm ([`Zupt::with_platform`]): `h(x) = v^n − C_b^n ((ω̃ − b_g) × r^b)`,
///   `H = [0  I  [û×]  0  −Ĉ[r×]]`;
///
/// and in both cases `z = 0` ([`Zupt::measurement`]), `R = σ² I₃` (m²/s²). The
/// context of each update is ω̃, the raw gyro sample of the update epoch (rad/s, body
/// axes, not bias corrected; it does not enter h without a lever arm, but a non-finite
/// one is refused either way, [`ModelError::NonFinite`]). The innovation is the vector
/// difference (estim-core's default). Declared structure: [`Structure::Selection`] of
/// δv without a lever arm (or with one exactly zero), [`Structure::Columns`] δv..δb_g
/// with one.
///
/// # Example
/// ```
/// use estim_aiding::zupt::Zupt;
/// use estim_core::MeasurementModel;
/// use estim_models::{GeodeticPosition, InsState, Platform, PlatformRate};
/// use nalgebra::{UnitQuaternion, Vector3};
///
/// let rate = 36f64.to_radians();
/// let platform = Platform::new(Vector3::y(), PlatformRate::Unknown)?
///     .with_lever_arm(Vector3::new(0.01, 0.0, 0.0))?;
/// let gyro = Vector3::new(0.0, rate, 0.0); // a still foot: the platform rate only
/// let zupt = Zupt::<f64>::default().with_platform(&platform);
/// // The sensing point of a still foot moves at C (ω × r) = (0, 0, −6.3 mm/s).
/// let truth = InsState::new(
///     GeodeticPosition::from_degrees(52.0, 0.0, 0.0),
///     Vector3::new(0.0, 0.0, -0.01 * rate),
///     UnitQuaternion::identity(),
/// );
/// assert!(zupt.predict(&truth, &gyro)?.norm() < 1e-15); // the truth satisfies z = h(x)
/// assert!((Zupt::<f64>::default().predict(&truth, &gyro)?.norm() - 0.01 * rate).abs() < 1e-15);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Zupt<T: RealField + Copy> {
    sigma: T,
    lever_arm_b: Option<Vector3<T>>,
}

impl<T: RealField + Copy> Default for Zupt<T> {
    /// A plain ZUPT with σ = [`DEFAULT_ZUPT_SIGMA`] (0.01 m/s, DESIGN §6).
    fn default() -> Self {
        Self {
            sigma: nalgebra::convert(DEFAULT_ZUPT_SIGMA),
            lever_arm_b: None,
        }
    }
}

impl<T: RealField + Copy> Zupt<T> {
    /// A plain ZUPT with velocity noise σ (m/s per NED axis).
    ///
    /// # Errors
    /// [`StanceUpdateError::InvalidParameter`] unless σ is finite and > 0.
    pub fn new(sigma: T) -> Result<Self, StanceUpdateError> {
        Ok(Self {
            sigma: positive_sigma(sigma, "ZUPT σ")?,
            ..Self::default()
        })
    }

    /// The same ZUPT with the known lever arm of `platform`
    /// ([`Platform::lever_arm_b`], from the rotation axis to the sensing point, m, body
    /// axes). Only the lever arm is taken from the platform: the rate need not be
    /// known, the gyro measures it (each update's context).
    ///
    /// Infallible: the platform's lever arm is finite by construction.
    pub fn with_platform(self, platform: &Platform<T>) -> Self {
        Self {
            lever_arm_b: Some(platform.lever_arm_b()),
            ..self
        }
    }

    /// The same ZUPT with a known lever arm `r_b` (m, body axes, from the rotation axis
    /// to the sensing point).
    ///
    /// # Errors
    /// [`StanceUpdateError::NonFinite`] for a non-finite lever arm.
    pub fn with_lever_arm(self, r_b: Vector3<T>) -> Result<Self, StanceUpdateError> {
        Ok(Self {
            lever_arm_b: Some(finite3(r_b, "lever arm")?),
            ..self
        })
    }

    /// The same ZUPT with velocity noise σ (m/s per NED axis); the lever arm is kept.
    ///
    /// # Errors
    /// [`StanceUpdateError::InvalidParameter`] unless σ is finite and > 0.
    pub fn with_sigma(self, sigma: T) -> Result<Self, StanceUpdateError> {
        Ok(Self {
            sigma: positive_sigma(sigma, "ZUPT σ")?,
            ..self
        })
    }

    /// The velocity noise σ, m/s.
    pub fn sigma(&self) -> T {
        self.sigma
    }

    /// The lever arm `r^b` (m, body axes), if the ZUPT has one.
    pub fn lever_arm_b(&self) -> Option<Vector3<T>> {
        self.lever_arm_b
    }

    /// The measurement, `z = 0` (m/s, NED).
    pub fn measurement(&self) -> Vector3<T> {
        Vector3::zeros()
    }

    /// The velocity of the sensing point a still foot implies at state `x` and raw
    /// gyro sample `omega_ib_b` (rad/s, body axes), `Ĉ_b^n ((ω̃ − b̂_g) × r^b)` (m/s,
    /// NED); zero without a lever arm.
    ///
    /// # Errors
    /// [`StanceUpdateError::NonFinite`] for a non-finite sample (with or without a
    /// lever arm).
    pub fn stance_velocity(
        &self,
        x: &InsState<T>,
        omega_ib_b: &Vector3<T>,
    ) -> Result<Vector3<T>, StanceUpdateError> {
        let omega_ib_b = finite3(*omega_ib_b, "gyro sample")?;
        Ok(match self.lever_arm_b {
            None => Vector3::zeros(),
            Some(r_b) => lever_arm_velocity(&x.c_bn(), &(omega_ib_b - x.b_g), &r_b),
        })
    }
}

impl<T: RealField + Copy> MeasurementModel<T, 15, 3> for Zupt<T> {
    type State = InsState<T>;
    type Measurement = Vector3<T>;
    /// The raw gyro sample ω̃ of the update epoch, rad/s, body axes.
    type Context = Vector3<T>;

    /// `h(x) = v^n − Ĉ_b^n ((ω̃ − b̂_g) × r^b)` (`v^n` without a lever arm), m/s.
    fn predict(&self, x: &InsState<T>, omega_ib_b: &Vector3<T>) -> Result<Vector3<T>, ModelError> {
        Ok(x.v_n - self.stance_velocity(x, omega_ib_b)?)
    }

    /// `R = σ² I₃`, m²/s².
    fn noise(&self, _: &InsState<T>, _: &Vector3<T>) -> Result<Matrix3<T>, ModelError> {
        Ok(Matrix3::from_diagonal_element(self.sigma * self.sigma))
    }

    /// `H = [0  I  [û×]  0  −Ĉ[r×]]` (the φ and δb_g blocks vanish without a lever arm).
    fn jacobian(&self, x: &InsState<T>, omega_ib_b: &Vector3<T>) -> Result<SMatrix<T, 3, 15>, ModelError> {
        let omega_ib_b = finite3(*omega_ib_b, "gyro sample")?;
        let mut h = SMatrix::<T, 3, 15>::zeros();
        h.fixed_view_mut::<3, 3>(0, InsState::<T>::VEL.start)
            .copy_from(&Matrix3::identity());
        if let Some(r_b) = self.lever_arm_b {
            let j = lever_arm_velocity_jacobians(&x.c_bn(), &(omega_ib_b - x.b_g), &r_b);
            // z = v − u: H_φ = −∂u/∂φ, H_δbg = −∂u/∂δb_g.
            h.fixed_view_mut::<3, 3>(0, InsState::<T>::ATT.start)
                .copy_from(&(-j.d_phi));
            h.fixed_view_mut::<3, 3>(0, InsState::<T>::BG.start)
                .copy_from(&(-j.d_bg));
        }
        Ok(h)
    }

    /// Plain: the δv columns, exactly linear (the velocity error is additive); so is
    /// a ZUPT whose lever arm is exactly zero (u = 0, H_φ = H_δbg = 0). With a non-zero
    /// lever arm: zero on δp and δb_a, so the column block δv..δb_g.
    fn structure(&self) -> Structure<3> {
        let v = InsState::<T>::VEL.start;
        match self.lever_arm_b {
            Some(r) if r != Vector3::zeros() => Structure::Columns {
                start: v,
                width: InsState::<T>::BG.end - v,
            },
            _ => Structure::Selection([v, v + 1, v + 2]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn rejects_bad_parameters() {
        for s in [0.0, -0.01, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                Zupt::new(s),
                Err(StanceUpdateError::InvalidParameter { name: "ZUPT σ", .. })
            ));
        }
        let z = Zupt::<f64>::default();
        let bad = Vector3::new(0.0, f64::NAN, 0.0);
        assert_eq!(
            z.with_lever_arm(bad),
            Err(StanceUpdateError::NonFinite("lever arm"))
        );
        // A non-finite gyro sample (the context) is refused by every method that takes
        // it, plain or with a lever arm.
        let x = InsState::new(
            estim_models::GeodeticPosition::new(0.9, 0.0, 0.0),
            Vector3::zeros(),
            nalgebra::UnitQuaternion::identity(),
        );
        let lever = z.with_lever_arm(Vector3::x()).unwrap();
        for m in [z, lever] {
            assert_eq!(
                m.stance_velocity(&x, &bad),
                Err(StanceUpdateError::NonFinite("gyro sample"))
            );
            assert_eq!(m.predict(&x, &bad), Err(ModelError::NonFinite("gyro sample")));
            assert_eq!(m.jacobian(&x, &bad), Err(ModelError::NonFinite("gyro sample")));
            assert!(m.predict(&x, &Vector3::y()).is_ok());
        }
        let e: ModelError = StanceUpdateError::NonFinite("gyro sample").into();
        assert_eq!(e, ModelError::NonFinite("gyro sample"));
        let e: ModelError = Zupt::new(0.0).unwrap_err().into();
        assert!(matches!(e, ModelError::Domain(_)));
    }

    #[test]
    fn default_is_the_design_sigma_and_plain() {
        let z = Zupt::<f64>::default();
        assert_relative_eq!(z.sigma(), 0.01);
        assert_eq!(z.lever_arm_b(), None);
        let r = z
            .noise(
                &InsState::new(
                    estim_models::GeodeticPosition::new(0.9, 0.0, 0.0),
                    Vector3::zeros(),
                    nalgebra::UnitQuaternion::identity(),
                ),
                &Vector3::zeros(),
            )
            .unwrap();
        assert_relative_eq!(r, Matrix3::identity() * 1e-4);
    }
}
