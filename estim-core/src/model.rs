//! Process and measurement models: the plug-in points every engine runs.
//!
//! A process model has one primary method besides [`ProcessModel::propagate`]:
//! [`ProcessModel::discretise`], which returns Q_d and, when the model has it, the
//! analytic Φ from one linearisation (the engine takes central differences of
//! `propagate` otherwise) and optionally a structure-exploiting covariance step.
//!
//! A measurement model sees the measurement's **context** (a per-update value of the
//! model's choosing: a fix's reported accuracy, the gyro sample a lever-arm ZUPT needs,
//! `()` when there is none) in `predict`, `jacobian` and `noise`, so no model needs
//! mutable per-sample state. It may declare the structure of H
//! ([`MeasurementModel::structure`]) so that the engines' update is cheap.

use nalgebra::{RealField, SMatrix, SVector};

use crate::error::ModelError;
use crate::jacobian;
use crate::manifold::Manifold;

/// A covariance step `P ← Φ P Φᵀ + Q_d` that exploits a model's known structure of Φ.
/// It must agree with the dense product to rounding.
pub type CovarianceStep<T, const N: usize> =
    fn(&SMatrix<T, N, N>, &SMatrix<T, N, N>, &SMatrix<T, N, N>) -> SMatrix<T, N, N>;

/// One discretised step of a process model, from one linearisation at the prior
/// nominal state x̂_k: the error-state transition Φ (if the model has it analytically),
/// the discrete process noise Q_d, and an optional structured covariance step.
#[derive(Debug, Clone, Copy)]
pub struct Discrete<T: RealField + Copy, const N: usize> {
    /// Φ = ∂(f(x̂ ⊞ δ) ⊟ f(x̂))/∂δ at δ = 0, or `None` for the engine to take central
    /// differences of [`ProcessModel::propagate`] ([`jacobian::numerical_transition`]).
    pub transition: Option<SMatrix<T, N, N>>,
    /// Q_d over the step, in the tangent space at the propagated state.
    pub noise: SMatrix<T, N, N>,
    /// A structure-exploiting `P ← Φ P Φᵀ + Q_d`; `None` for the dense product.
    pub covariance_step: Option<CovarianceStep<T, N>>,
}

impl<T: RealField + Copy, const N: usize> Discrete<T, N> {
    /// Analytic Φ and Q_d.
    pub fn analytic(transition: SMatrix<T, N, N>, noise: SMatrix<T, N, N>) -> Self {
        Self {
            transition: Some(transition),
            noise,
            covariance_step: None,
        }
    }

    /// Q_d only: the engine differentiates `propagate` for Φ.
    pub fn numerical(noise: SMatrix<T, N, N>) -> Self {
        Self {
            transition: None,
            noise,
            covariance_step: None,
        }
    }

    /// Use `step` instead of the dense covariance product.
    pub fn with_covariance_step(mut self, step: CovarianceStep<T, N>) -> Self {
        self.covariance_step = Some(step);
        self
    }

    /// `Φ P Φᵀ + Q_d` through the declared step (dense when none is declared).
    pub fn propagate_covariance(&self, p: &SMatrix<T, N, N>, phi: &SMatrix<T, N, N>) -> SMatrix<T, N, N> {
        match self.covariance_step {
            Some(step) => step(p, phi, &self.noise),
            None => phi * p * phi.transpose() + self.noise,
        }
    }
}

/// A discrete-time process model over a manifold state with an input.
///
/// The nominal state moves by `x_{k+1} = f(x_k, u_k, Δt)`; the error state
/// (`x = x̂ ⊞ δ`) obeys `δ_{k+1} ≈ Φ_k δ_k + w_k`, `w_k ~ N(0, Q_d)`, where Φ and Q_d
/// are evaluated at the prior nominal state `x̂_k`. A model implements
/// [`propagate`](Self::propagate) and [`discretise`](Self::discretise); returning
/// [`Discrete::numerical`] there lets the engine take Φ by central differences on the
/// manifold, [`Discrete::analytic`] supplies it from the model's own linearisation.
/// A model whose discretisation holds only for short steps states the limit in
/// [`max_dt`](Self::max_dt); engines refuse longer steps with
/// [`FilterError::TimeStepTooLong`](crate::FilterError::TimeStepTooLong).
///
/// # Example
/// A 1-D constant-velocity model with white-acceleration noise of PSD `q`
/// (Bar-Shalom, Li & Kirubarajan 2001, §6.2.2):
/// ```
/// use estim_core::{Discrete, ModelError, ProcessModel};
/// use nalgebra::{Matrix2, Vector2};
///
/// struct ConstantVelocity { q: f64 }
///
/// impl ProcessModel<f64, 2> for ConstantVelocity {
///     type State = Vector2<f64>;
///     type Input = ();
///     fn propagate(&self, x: &Vector2<f64>, _: &(), dt: f64) -> Result<Vector2<f64>, ModelError> {
///         Ok(Vector2::new(x[0] + dt * x[1], x[1]))
///     }
///     fn discretise(&self, _: &Vector2<f64>, _: &(), dt: f64) -> Result<Discrete<f64, 2>, ModelError> {
///         let (dt2, dt3) = (dt * dt, dt * dt * dt);
///         Ok(Discrete::numerical(Matrix2::new(dt3 / 3.0, dt2 / 2.0, dt2 / 2.0, dt) * self.q))
///     }
/// }
///
/// let m = ConstantVelocity { q: 0.1 };
/// let phi = estim_core::jacobian::transition(&m, &Vector2::new(0.0, 1.0), &(), 0.5).unwrap();
/// assert!((phi - Matrix2::new(1.0, 0.5, 0.0, 1.0)).norm() < 1e-9);
/// ```
pub trait ProcessModel<T: RealField + Copy, const N: usize> {
    /// The state the model propagates.
    type State: Manifold<T, N>;
    /// The input (control, IMU sample, …); `()` when there is none.
    type Input;

    /// Nominal propagation `x_{k+1} = f(x_k, u_k, Δt)`.
    fn propagate(&self, x: &Self::State, u: &Self::Input, dt: T) -> Result<Self::State, ModelError>;

    /// Q_d, and Φ when the model has it analytically, from one linearisation at `x`.
    fn discretise(&self, x: &Self::State, u: &Self::Input, dt: T) -> Result<Discrete<T, N>, ModelError>;

    /// Q_d alone, for an engine that does not use Φ (the UKF): it must equal
    /// [`discretise`](Self::discretise)'s noise, and validate what `discretise`
    /// validates. The default takes it from [`discretise`](Self::discretise); a model
    /// that forms Φ there overrides it to skip Φ.
    fn process_noise(&self, x: &Self::State, u: &Self::Input, dt: T) -> Result<SMatrix<T, N, N>, ModelError> {
        Ok(self.discretise(x, u, dt)?.noise)
    }

    /// The longest step for which the discretisation is valid, if there is one.
    fn max_dt(&self) -> Option<T> {
        None
    }

    /// `x ↦ f(x, u, Δt)` for many states over one input and step (the sigma points of
    /// an unscented transform). It must give exactly what [`Self::propagate`] gives; a
    /// model whose propagation evaluates something that depends on `u` and `dt` only
    /// (a bias decay `e^{−Δt/τ}`) overrides it to evaluate that once. The default calls
    /// [`Self::propagate`]. (`Self: Sized` keeps the trait usable as `dyn
    /// ProcessModel`.)
    fn propagator<'a>(
        &'a self,
        u: &'a Self::Input,
        dt: T,
    ) -> impl Fn(&Self::State) -> Result<Self::State, ModelError> + 'a
    where
        Self: Sized,
    {
        move |x| self.propagate(x, u, dt)
    }

    /// `x ← f(x, u, Δt)` in place for each of many states over one input and step (the
    /// sigma points of an unscented transform). It must give what [`Self::propagate`]
    /// gives, to rounding, and its first error; a model may override it to step
    /// several states at a time (in vector lanes). The default calls
    /// [`Self::propagator`] on each. On an error the states before the failing one
    /// may be stepped and the others not. (`Self: Sized`, as for
    /// [`Self::propagator`].)
    fn propagate_many(&self, xs: &mut [Self::State], u: &Self::Input, dt: T) -> Result<(), ModelError>
    where
        Self: Sized,
    {
        let f = self.propagator(u, dt);
        for x in xs {
            *x = f(x)?;
        }
        Ok(())
    }

    /// A fused step: the propagated state, and `Φ P Φᵀ + Q_d` of the step from `x`
    /// over `u`, `dt` computed from the model's own block structure without forming Φ
    /// and Q_d as N×N matrices, written into every entry of `out` and exactly symmetric
    /// (the engine stores `out` as `P⁻` as it is, without symmetrising it again), so
    /// that the two can share their work; `Ok(None)` (the default), `out` untouched,
    /// when the model has none. `out` holds stale numbers on entry (the engine's
    /// scratch): none may be read.
    ///
    /// The EKF takes it when its observer needs neither Φ nor the cross-covariance
    /// ([`Observer::wants_transition`](crate::Observer::wants_transition),
    /// [`Observer::wants_cross_covariance`](crate::Observer::wants_cross_covariance)),
    /// and [`propagate`](Self::propagate) with [`discretise`](Self::discretise)
    /// otherwise, so an implementation must return the state of `propagate`, equal
    /// `Φ P Φᵀ + Q_d` of `discretise` to rounding, and validate what both validate
    /// (non-finite blocks are a [`ModelError`]).
    fn fused_step(
        &self,
        x: &Self::State,
        u: &Self::Input,
        dt: T,
        p: &SMatrix<T, N, N>,
        out: &mut SMatrix<T, N, N>,
    ) -> Result<Option<Self::State>, ModelError> {
        let _ = (x, u, dt, p, out);
        Ok(None)
    }
}

/// The declared structure of a measurement Jacobian H (M×N), which lets the engines
/// replace the dense products `H P` and `P Hᵀ` (O(N²·M)) by row and column selections
/// (O(N·M)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Structure<const M: usize> {
    /// No structure declared: dense products.
    Dense,
    /// Row i of H is the unit row `e_{cols[i]}ᵀ` **and** the measurement is exactly
    /// linear in the error: `h(x̂ ⊞ δ) ⊟ h(x̂) = H δ` for every δ (e.g. a ZUPT
    /// `H = [0 I 0 0 0]` on a velocity kept in a vector space). Engines then skip
    /// [`MeasurementModel::jacobian`], and the UKF applies the exact linear update.
    Selection([usize; M]),
    /// H is zero outside columns `start..start + width` (the values come from
    /// [`MeasurementModel::jacobian`]; no linearity is implied).
    Columns {
        /// First non-zero column.
        start: usize,
        /// Number of non-zero columns.
        width: usize,
    },
}

/// A measurement model of dimension M over a manifold state of dimension N.
///
/// `z = h(x; c) ⊞ v`, `v ~ N(0, R(x; c))`, where `c` is the measurement's
/// [`Context`](Self::Context) — whatever the model needs to know about this particular
/// measurement besides its value (a reported accuracy, the current gyro sample, …; `()`
/// when nothing). The innovation `ν = z ⊟ h(x̂)` is computed by
/// [`innovation`](Self::innovation) so that angles wrap and manifold-valued
/// measurements work. `H = ∂ ν(h(x̂ ⊞ δ), h(x̂)) / ∂δ` at δ = 0 defaults to central
/// finite differences; [`structure`](Self::structure) may declare its shape.
///
/// # Example
/// Range and bearing from the origin to a planar point `(x, y)`, bearing wrapped, with
/// the range accuracy reported per measurement as the context:
/// ```
/// use estim_core::{manifold::wrap_angle, MeasurementModel, ModelError};
/// use nalgebra::{Matrix2, Vector2};
///
/// struct RangeBearing { sigma_b: f64 }
///
/// impl MeasurementModel<f64, 2, 2> for RangeBearing {
///     type State = Vector2<f64>;
///     type Measurement = Vector2<f64>;
///     type Context = f64; // σ of this range, m
///     fn predict(&self, x: &Vector2<f64>, _: &f64) -> Result<Vector2<f64>, ModelError> {
///         Ok(Vector2::new(x.norm(), x[1].atan2(x[0])))
///     }
///     fn noise(&self, _: &Vector2<f64>, sigma_r: &f64) -> Result<Matrix2<f64>, ModelError> {
///         Ok(Matrix2::from_diagonal(&Vector2::new(sigma_r.powi(2), self.sigma_b.powi(2))))
///     }
///     fn innovation(&self, z: &Vector2<f64>, z_pred: &Vector2<f64>) -> Vector2<f64> {
///         Vector2::new(z[0] - z_pred[0], wrap_angle(z[1] - z_pred[1]))
///     }
/// }
///
/// let m = RangeBearing { sigma_b: 0.01 };
/// let h = m.jacobian(&Vector2::new(3.0, 4.0), &0.1).unwrap();
/// assert!((h[(0, 0)] - 0.6).abs() < 1e-8); // ∂r/∂x = x/r
/// ```
pub trait MeasurementModel<T: RealField + Copy, const N: usize, const M: usize> {
    /// The state the model observes.
    type State: Manifold<T, N>;
    /// The measurement value (a vector for most sensors).
    type Measurement: Manifold<T, M>;
    /// Per-measurement context seen by `predict`, `jacobian` and `noise`; `()` if none.
    type Context;

    /// Predicted measurement `h(x; c)`.
    fn predict(&self, x: &Self::State, ctx: &Self::Context) -> Result<Self::Measurement, ModelError>;

    /// Measurement noise covariance `R(x; c)`.
    fn noise(&self, x: &Self::State, ctx: &Self::Context) -> Result<SMatrix<T, M, M>, ModelError>;

    /// Innovation `z ⊟ z_pred`. Default: the measurement manifold's ⊟.
    fn innovation(&self, z: &Self::Measurement, z_pred: &Self::Measurement) -> SVector<T, M> {
        z.boxminus(z_pred)
    }

    /// Jacobian `H` with respect to the error state. Default: central finite
    /// differences ([`jacobian::numerical_measurement_jacobian`]).
    fn jacobian(&self, x: &Self::State, ctx: &Self::Context) -> Result<SMatrix<T, M, N>, ModelError> {
        jacobian::numerical_measurement_jacobian(self, x, ctx, jacobian::default_step())
    }

    /// The structure of H. Default [`Structure::Dense`]. A declaration must be true of
    /// [`jacobian`](Self::jacobian) everywhere ([`jacobian::check_structure`] tests it).
    fn structure(&self) -> Structure<M> {
        Structure::Dense
    }

    /// This model with one measurement and its context, as a run-time-dimension
    /// [`DynMeasurement`](crate::DynMeasurement) (for stacking several models into one
    /// update with [`Stack`](crate::Stack)).
    fn bind<'a>(
        &'a self,
        z: &'a Self::Measurement,
        ctx: &'a Self::Context,
    ) -> crate::dynamic::Bound<'a, T, Self, N, M>
    where
        Self: Sized,
    {
        crate::dynamic::Bound::new(self, z, ctx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    struct Drift;

    impl ProcessModel<f64, 2> for Drift {
        type State = Vector2<f64>;
        type Input = f64;
        fn propagate(&self, x: &Vector2<f64>, u: &f64, dt: f64) -> Result<Vector2<f64>, ModelError> {
            Ok(Vector2::new(x[0] + dt * x[1], x[1] + dt * u))
        }
        fn discretise(&self, _: &Vector2<f64>, _: &f64, dt: f64) -> Result<Discrete<f64, 2>, ModelError> {
            Ok(Discrete::numerical(Matrix2::identity() * dt))
        }
    }

    #[test]
    fn a_process_model_stays_usable_as_a_trait_object() {
        let model: &dyn ProcessModel<f64, 2, State = Vector2<f64>, Input = f64> = &Drift;
        let x = Vector2::new(1.0, 2.0);
        assert_eq!(model.propagate(&x, &0.5, 0.1).unwrap(), Vector2::new(1.2, 2.05));
        assert_eq!(Drift.propagator(&0.5, 0.1)(&x).unwrap(), Vector2::new(1.2, 2.05));
        assert_eq!(
            model.process_noise(&x, &0.5, 0.1).unwrap(),
            Matrix2::identity() * 0.1
        );
        let mut xs = [x, -x];
        Drift.propagate_many(&mut xs, &0.5, 0.1).unwrap();
        assert_eq!(xs, [Vector2::new(1.2, 2.05), Vector2::new(-1.2, -1.95)]);
    }
}
