//! What every engine shares: the belief, the common interface, the update record, and
//! the final correction step (⊞ injection, reset, validation).

use nalgebra::allocator::Allocator;
use nalgebra::{Const, DefaultAllocator, Dim, Dyn, OMatrix, OVector, RealField, SMatrix, SVector};

use crate::dynamic::DynMeasurement;
use crate::error::FilterError;
use crate::gate::{Gate, GateDecision};
use crate::linalg::{sanity_check_covariance, symmetrize, validate_covariance};
use crate::manifold::Manifold;
use crate::model::{MeasurementModel, ProcessModel};

/// A Gaussian belief on a manifold: nominal state `x̂` and covariance `P` of the
/// error δ, with `x = x̂ ⊞ δ`, `δ ~ N(0, P)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Belief<T: RealField + Copy, S, const N: usize> {
    x: S,
    p: SMatrix<T, N, N>,
}

impl<T: RealField + Copy, S: Manifold<T, N>, const N: usize> Belief<T, S, N> {
    /// A belief, validated: finite state, and `P` finite, symmetric (to a relative
    /// `√ε`) and positive semi-definite (see [`validate_covariance`]).
    ///
    /// Singular P is legal, including `P = 0` (a state known exactly): every engine
    /// runs it (the UKF through a semi-definite factor). Refused, with a typed error:
    /// a non-finite state or covariance, an asymmetric one, and one with an eigenvalue
    /// below `−√ε · max|P|`. No magnitude is "absurd" by itself — a covariance of
    /// 1e12 m² is a valid (uninformative) prior.
    pub fn new(x: S, p: SMatrix<T, N, N>) -> Result<Self, FilterError> {
        if !x.is_finite() {
            return Err(FilterError::NonFinite("state"));
        }
        validate_covariance(&p, "P")?;
        Ok(Self { x, p: symmetrize(&p) })
    }

    /// The nominal state x̂.
    pub fn state(&self) -> &S {
        &self.x
    }

    /// The error covariance P.
    pub fn covariance(&self) -> &SMatrix<T, N, N> {
        &self.p
    }

    /// Replace the belief only if the new one passes the cheap post-step checks.
    pub(crate) fn commit(&mut self, x: S, p: &SMatrix<T, N, N>) -> Result<(), FilterError> {
        if !x.is_finite() {
            return Err(FilterError::NonFinite("state after step"));
        }
        sanity_check_covariance(p, "P after step")?;
        self.x = x;
        self.p = *p;
        Ok(())
    }
}

/// The record every update returns, whether or not it was applied, at the
/// measurement's dimension `D` (`Const<M>` for fixed-size models, [`Dyn`] for
/// [`DynMeasurement`]s).
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome<T: RealField + Copy, D: Dim>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    /// Innovation ν = z ⊟ ẑ at the prior (for the UKF, relative to the sigma-point mean).
    pub innovation: OVector<T, D>,
    /// Innovation covariance S.
    pub innovation_covariance: OMatrix<T, D, D>,
    /// Normalised innovation squared νᵀ S⁻¹ ν.
    pub nis: T,
    /// Degrees of freedom (the measurement dimension).
    pub dof: usize,
    /// The gate's decision.
    pub decision: GateDecision<T>,
    /// Gauss–Newton iterations taken (1 for EKF and UKF; 0 when rejected).
    pub iterations: usize,
}

/// The outcome of a fixed-size update of dimension M.
pub type UpdateOutcome<T, const M: usize> = Outcome<T, Const<M>>;

/// The outcome of a run-time-dimension update ([`Estimator::update_dyn`]).
pub type DynUpdateOutcome<T> = Outcome<T, Dyn>;

impl<T: RealField + Copy, D: Dim> Outcome<T, D>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    /// Whether the update changed the belief.
    pub fn applied(&self) -> bool {
        self.decision.applied()
    }

    /// The same outcome with run-time dimension (e.g. to keep outcomes of several
    /// models in one list).
    pub fn to_dyn(&self) -> DynUpdateOutcome<T> {
        let m = self.dof;
        Outcome::<T, Dyn> {
            innovation: OVector::<T, Dyn>::from_column_slice(self.innovation.as_slice()),
            innovation_covariance: OMatrix::<T, Dyn, Dyn>::from_column_slice(
                m,
                m,
                self.innovation_covariance.as_slice(),
            ),
            nis: self.nis,
            dof: self.dof,
            decision: self.decision,
            iterations: self.iterations,
        }
    }
}

/// The interface every engine implements, so that user code (navigators, Monte-Carlo
/// harnesses) runs any engine on any model. [`crate::AnyEngine`] implements it by
/// dispatching to an engine chosen at run time.
///
/// Every method either succeeds or returns an error **with the belief unchanged**.
///
/// # Example
/// The same helper drives an EKF and a UKF:
/// ```
/// use estim_core::{Discrete, Ekf, Estimator, ModelError, NoGate, ProcessModel, MeasurementModel, Ukf};
/// use nalgebra::{Matrix1, Vector1};
///
/// struct Walk;
/// impl ProcessModel<f64, 1> for Walk {
///     type State = Vector1<f64>;
///     type Input = ();
///     fn propagate(&self, x: &Vector1<f64>, _: &(), _: f64) -> Result<Vector1<f64>, ModelError> { Ok(*x) }
///     fn discretise(&self, _: &Vector1<f64>, _: &(), dt: f64) -> Result<Discrete<f64, 1>, ModelError> {
///         Ok(Discrete::analytic(Matrix1::identity(), Matrix1::new(0.01 * dt)))
///     }
/// }
/// struct Direct;
/// impl MeasurementModel<f64, 1, 1> for Direct {
///     type State = Vector1<f64>;
///     type Measurement = Vector1<f64>;
///     type Context = ();
///     fn predict(&self, x: &Vector1<f64>, _: &()) -> Result<Vector1<f64>, ModelError> { Ok(*x) }
///     fn noise(&self, _: &Vector1<f64>, _: &()) -> Result<Matrix1<f64>, ModelError> { Ok(Matrix1::new(0.25)) }
/// }
///
/// fn run<E: Estimator<f64, 1, State = Vector1<f64>>>(mut e: E) -> f64 {
///     for z in [1.0, 1.2, 0.9] {
///         e.predict(&Walk, &(), 1.0).unwrap();
///         e.update(&Direct, &Vector1::new(z), &(), &mut NoGate).unwrap();
///     }
///     e.state()[0]
/// }
///
/// let (x0, p0) = (Vector1::new(0.0), Matrix1::new(1.0));
/// let a = run(Ekf::new(x0, p0).unwrap());
/// let b = run(Ukf::new(x0, p0).unwrap());
/// assert!((a - b).abs() < 1e-12); // linear-Gaussian: identical
/// ```
pub trait Estimator<T: RealField + Copy, const N: usize> {
    /// The state type.
    type State: Manifold<T, N>;
    /// The engine's observer ([`crate::Observer`]; `()` for none).
    type Observer;

    /// The current belief.
    fn belief(&self) -> &Belief<T, Self::State, N>;

    /// Replace the belief (e.g. after initial alignment); the observer is told.
    fn set_belief(&mut self, belief: Belief<T, Self::State, N>);

    /// The observer.
    fn observer(&self) -> &Self::Observer;

    /// The observer, mutably (e.g. to take a recorded pass).
    fn observer_mut(&mut self) -> &mut Self::Observer;

    /// The nominal state x̂.
    fn state(&self) -> &Self::State {
        self.belief().state()
    }

    /// The error covariance P.
    fn covariance(&self) -> &SMatrix<T, N, N> {
        self.belief().covariance()
    }

    /// Propagate the belief over `dt` with input `u`.
    fn predict<P>(&mut self, model: &P, u: &P::Input, dt: T) -> Result<(), FilterError>
    where
        P: ProcessModel<T, N, State = Self::State>;

    /// Update with measurement `z` of context `ctx`; the gate decides whether it is
    /// applied.
    fn update<H, G, const M: usize>(
        &mut self,
        model: &H,
        z: &H::Measurement,
        ctx: &H::Context,
        gate: &mut G,
    ) -> Result<UpdateOutcome<T, M>, FilterError>
    where
        H: MeasurementModel<T, N, M, State = Self::State>,
        G: Gate<T>;

    /// Update with a measurement of run-time dimension (one model, or a
    /// [`Stack`](crate::Stack) of several); same equations as [`update`](Self::update).
    fn update_dyn<D, G>(&mut self, measurement: &D, gate: &mut G) -> Result<DynUpdateOutcome<T>, FilterError>
    where
        D: DynMeasurement<T, N, State = Self::State> + ?Sized,
        G: Gate<T>;
}

/// Validate a time step: finite, non-negative, and within the model's stated limit.
pub(crate) fn check_dt<T: RealField + Copy>(dt: T, max: Option<T>) -> Result<(), FilterError> {
    let as_f64 = |v: T| nalgebra::try_convert(v).unwrap_or(f64::NAN);
    if !dt.is_finite() || dt < T::zero() {
        return Err(FilterError::InvalidTimeStep(as_f64(dt)));
    }
    if let Some(max) = max {
        if dt > max {
            return Err(FilterError::TimeStepTooLong {
                dt: as_f64(dt),
                max: as_f64(max),
            });
        }
    }
    Ok(())
}

/// Validate a model-supplied noise matrix (Q_d or R) of any dimension: finite,
/// non-negative diagonal, and symmetric to `√ε` relative to the matrix's own scale
/// (noise matrices can be tiny, e.g. 1e-12 rad²).
pub(crate) fn check_noise<T: RealField + Copy, D: Dim>(
    q: &OMatrix<T, D, D>,
    what: &'static str,
) -> Result<(), FilterError>
where
    DefaultAllocator: Allocator<D, D>,
{
    // Finiteness (`0 · v` is NaN for NaN and ±∞) and the scale max |q| in eight
    // independent lanes, so that the pass vectorises (Q_d is checked at every predict).
    let values = q.as_slice();
    let mut nan = [T::zero(); 8];
    let mut big = [T::zero(); 8];
    let mut chunks = values.chunks_exact(8);
    for chunk in &mut chunks {
        for ((s, b), &v) in nan.iter_mut().zip(big.iter_mut()).zip(chunk) {
            *s += v * T::zero();
            *b = b.max(v.abs());
        }
    }
    for (k, &v) in chunks.remainder().iter().enumerate() {
        nan[k] += v * T::zero();
        big[k] = big[k].max(v.abs());
    }
    if nan.iter().fold(T::zero(), |a, &s| a + s) != T::zero() {
        return Err(FilterError::NonFinite(what));
    }
    let scale = big.iter().fold(T::zero(), |a, &b| a.max(b));
    let n = q.nrows();
    if (0..n).any(|i| q[(i, i)] < T::zero()) {
        return Err(FilterError::NotPositiveDefinite { what });
    }
    // Symmetry to √ε · scale: a branch-free test per pair, the measure only on failure.
    let tol = T::default_epsilon().sqrt() * scale;
    let mut asymmetric = false;
    for j in 0..n {
        for i in (j + 1)..n {
            asymmetric |= (q[(i, j)] - q[(j, i)]).abs() > tol;
        }
    }
    if asymmetric && scale > T::zero() {
        let mut asym = T::zero();
        for j in 0..n {
            for i in (j + 1)..n {
                asym = asym.max((q[(i, j)] - q[(j, i)]).abs());
            }
        }
        return Err(FilterError::NotSymmetric {
            what,
            asymmetry: nalgebra::try_convert(asym / scale).unwrap_or(f64::NAN),
        });
    }
    Ok(())
}

/// Inject δ̂ into the prior nominal and apply the reset in place: `x⁺ = x̂ ⊞ δ̂`,
/// `P⁺ ← G P⁺ Gᵀ` with G = [`Manifold::reset_jacobian`] (via
/// [`Manifold::reset_covariance_mut`], which takes an exactly symmetric P⁺ and keeps it
/// so; the engines' P⁺ is).
pub(crate) fn inject<T: RealField + Copy, S: Manifold<T, N>, const N: usize>(
    x: &S,
    delta: &SVector<T, N>,
    p_post: &mut SMatrix<T, N, N>,
    apply_reset: bool,
) -> S {
    let x_new = x.boxplus(delta);
    if apply_reset {
        x.reset_covariance_mut(delta, p_post);
    }
    x_new
}
