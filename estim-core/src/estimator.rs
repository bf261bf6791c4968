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
///
/// It holds a second N×N buffer beside P: the engines write the next step's P there
/// and a step that passes its checks makes it the live one, so a step copies no
/// covariance into the belief and a failed one leaves P as it was. Equality and the
/// debug form see only x̂ and P.
#[derive(Clone)]
pub struct Belief<T: RealField + Copy, S, const N: usize> {
    x: S,
    /// `p[live]` is P; the other is scratch (stale, never read before written).
    p: [SMatrix<T, N, N>; 2],
    live: bool,
}

impl<T: RealField + Copy, S: PartialEq, const N: usize> PartialEq for Belief<T, S, N> {
    fn eq(&self, other: &Self) -> bool {
        self.x == other.x && self.p[usize::from(self.live)] == other.p[usize::from(other.live)]
    }
}

impl<T: RealField + Copy, S: core::fmt::Debug, const N: usize> core::fmt::Debug for Belief<T, S, N> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Belief")
            .field("x", &self.x)
            .field("p", &self.p[usize::from(self.live)])
            .finish()
    }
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
        let p = symmetrize(&p);
        Ok(Self {
            x,
            p: [p, p],
            live: false,
        })
    }

    /// The nominal state x̂.
    pub fn state(&self) -> &S {
        &self.x
    }

    /// The error covariance P.
    pub fn covariance(&self) -> &SMatrix<T, N, N> {
        &self.p[usize::from(self.live)]
    }

    /// The state, P, and the scratch buffer the next P is written into (its contents
    /// are stale) before [`Self::commit_scratch`].
    pub(crate) fn with_scratch(&mut self) -> (&S, &SMatrix<T, N, N>, &mut SMatrix<T, N, N>) {
        let (first, second) = self.p.split_at_mut(1);
        let (live, scratch) = if !self.live {
            (&first[0], &mut second[0])
        } else {
            (&second[0], &mut first[0])
        };
        (&self.x, live, scratch)
    }

    /// Replace the belief only if the new one passes the cheap post-step checks.
    pub(crate) fn commit(&mut self, x: S, p: &SMatrix<T, N, N>) -> Result<(), FilterError> {
        if !x.is_finite() {
            return Err(FilterError::NonFinite("state after step"));
        }
        sanity_check_covariance(p, "P after step")?;
        self.x = x;
        self.p[usize::from(self.live)] = *p;
        Ok(())
    }

    /// [`Self::commit`] of `x` and the scratch buffer's P (see [`Self::with_scratch`]),
    /// which becomes the live one without a copy; on an error the belief is unchanged.
    pub(crate) fn commit_scratch(&mut self, x: S) -> Result<(), FilterError> {
        if !x.is_finite() {
            return Err(FilterError::NonFinite("state after step"));
        }
        sanity_check_covariance(&self.p[usize::from(!self.live)], "P after step")?;
        self.x = x;
        self.live = !self.live;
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

/// The measurement dimension up to which an [`AnyOutcome`] holds its innovation and
/// innovation covariance inline, without a heap allocation.
pub const INLINE_OUTCOME_DIM: usize = 3;

/// Entries of the inline buffer of an [`AnyOutcome`]: ν, then S column by column.
const INLINE_VALUES: usize = INLINE_OUTCOME_DIM + INLINE_OUTCOME_DIM * INLINE_OUTCOME_DIM;

/// An update's outcome with its dimension erased, to keep the outcomes of models of
/// different dimensions in one list (a navigator's event log): the record of
/// [`Outcome`], with the innovation and its covariance held inline up to
/// [`INLINE_OUTCOME_DIM`] rows — so that making one allocates nothing — and on the heap
/// above. [`Outcome::to_any`] makes one; [`Self::to_dyn`] gives back the owned form.
#[derive(Debug, Clone, PartialEq)]
pub struct AnyOutcome<T: RealField + Copy> {
    /// ν followed by S column by column: `dof + dof²` entries.
    values: OutcomeValues<T>,
    /// The measurement dimension (the length of `values` follows from it, so it is not
    /// public).
    dof: usize,
    /// Normalised innovation squared νᵀ S⁻¹ ν.
    pub nis: T,
    /// The gate's decision.
    pub decision: GateDecision<T>,
    /// Gauss–Newton iterations taken (1 for EKF and UKF; 0 when rejected).
    pub iterations: usize,
}

/// The storage of an [`AnyOutcome`]'s innovation and covariance.
#[derive(Debug, Clone, PartialEq)]
enum OutcomeValues<T> {
    /// Up to [`INLINE_OUTCOME_DIM`] rows; the entries past `dof + dof²` are zero.
    Inline([T; INLINE_VALUES]),
    Heap(Vec<T>),
}

impl<T: RealField + Copy> AnyOutcome<T> {
    fn values(&self) -> &[T] {
        let used = self.dof + self.dof * self.dof;
        match &self.values {
            OutcomeValues::Inline(v) => &v[..used],
            OutcomeValues::Heap(v) => v,
        }
    }

    /// Degrees of freedom (the measurement dimension).
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// Innovation ν = z ⊟ ẑ (length [`dof`](Self::dof)).
    pub fn innovation(&self) -> nalgebra::DVectorView<'_, T> {
        nalgebra::DVectorView::from_slice(&self.values()[..self.dof], self.dof)
    }

    /// Innovation covariance S (`dof × dof`).
    pub fn innovation_covariance(&self) -> nalgebra::DMatrixView<'_, T> {
        nalgebra::DMatrixView::from_slice(&self.values()[self.dof..], self.dof, self.dof)
    }

    /// Whether the update changed the belief.
    pub fn applied(&self) -> bool {
        self.decision.applied()
    }

    /// The outcome with owned run-time-dimension innovation and covariance.
    pub fn to_dyn(&self) -> DynUpdateOutcome<T> {
        Outcome::<T, Dyn> {
            innovation: self.innovation().into_owned(),
            innovation_covariance: self.innovation_covariance().into_owned(),
            nis: self.nis,
            dof: self.dof,
            decision: self.decision,
            iterations: self.iterations,
        }
    }
}

impl<T: RealField + Copy, D: Dim> Outcome<T, D>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    /// The same outcome with its dimension erased ([`AnyOutcome`]): no allocation up to
    /// [`INLINE_OUTCOME_DIM`] rows. Its dimension is the innovation's length; an
    /// innovation covariance of another size (an outcome not made by an engine) is
    /// kept as NaN.
    pub fn to_any(&self) -> AnyOutcome<T> {
        let nu = self.innovation.as_slice();
        let m = nu.len();
        let s = self.innovation_covariance.as_slice();
        let nan = T::zero() / T::zero();
        let values = match (m <= INLINE_OUTCOME_DIM, s.len() == m * m) {
            (true, true) => {
                let mut v = [T::zero(); INLINE_VALUES];
                v[..m].copy_from_slice(nu);
                v[m..m + m * m].copy_from_slice(s);
                OutcomeValues::Inline(v)
            }
            (true, false) => {
                let mut v = [T::zero(); INLINE_VALUES];
                v[..m].copy_from_slice(nu);
                v[m..m + m * m].fill(nan);
                OutcomeValues::Inline(v)
            }
            (false, true) => OutcomeValues::Heap(nu.iter().chain(s).copied().collect()),
            (false, false) => OutcomeValues::Heap(
                nu.iter()
                    .copied()
                    .chain(core::iter::repeat_n(nan, m * m))
                    .collect(),
            ),
        };
        AnyOutcome {
            values,
            nis: self.nis,
            dof: m,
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
/// [`Manifold::boxplus_and_reset_mut`], which takes an exactly symmetric P⁺ and keeps it
/// so; the engines' P⁺ is).
pub(crate) fn inject<T: RealField + Copy, S: Manifold<T, N>, const N: usize>(
    x: &S,
    delta: &SVector<T, N>,
    p_post: &mut SMatrix<T, N, N>,
    apply_reset: bool,
) -> S {
    if apply_reset {
        x.boxplus_and_reset_mut(delta, p_post)
    } else {
        x.boxplus(delta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    fn outcome(m: usize, decision: GateDecision<f64>) -> DynUpdateOutcome<f64> {
        Outcome {
            innovation: DVector::from_fn(m, |i, _| i as f64 - 0.5),
            innovation_covariance: DMatrix::from_fn(m, m, |i, j| 10.0 * i as f64 + j as f64 + 1.0),
            nis: 2.5,
            dof: m,
            decision,
            iterations: 1,
        }
    }

    /// Inline (1–3 rows) and on the heap (4, 7): the same record back, through the
    /// views and through `to_dyn`.
    /// The scratch becomes P only through a commit that passes its checks; a failed
    /// one leaves the belief as it was, and equality sees x̂ and P only.
    #[test]
    fn the_scratch_is_committed_only_when_it_passes() {
        let p0 = SMatrix::<f64, 2, 2>::new(2.0, 0.5, 0.5, 1.0);
        let x0 = SVector::<f64, 2>::new(1.0, -1.0);
        let mut b = Belief::new(x0, p0).unwrap();
        let before = b.clone();
        for bad in [f64::NAN, -1.0] {
            let (_, _, scratch) = b.with_scratch();
            *scratch = SMatrix::from_diagonal_element(bad);
            assert!(b.commit_scratch(SVector::<f64, 2>::new(3.0, 4.0)).is_err());
            assert_eq!(b, before);
            assert_eq!(b.covariance(), &p0);
            assert_eq!(b.state(), &x0);
        }
        let (_, _, scratch) = b.with_scratch();
        *scratch = SMatrix::from_diagonal_element(0.25);
        assert!(b.commit_scratch(SVector::from_element(f64::INFINITY)).is_err());
        assert_eq!(b, before);
        // Twice, so that both buffers take the live role.
        for v in [0.25, 0.5] {
            let (x, p, scratch) = b.with_scratch();
            assert_eq!((x, p), (&x0, &p0));
            *scratch = SMatrix::from_diagonal_element(v);
            b.commit_scratch(x0).unwrap();
            assert_eq!(b.covariance(), &SMatrix::<f64, 2, 2>::from_diagonal_element(v));
            assert_ne!(b, before);
            b.commit(x0, &p0).unwrap();
            assert_eq!(b, before);
        }
    }

    #[test]
    fn any_outcome_keeps_the_record() {
        for m in [1, 2, 3, 4, 7] {
            let o = outcome(m, GateDecision::Rejected { threshold: 9.0 });
            let a = o.to_any();
            assert_eq!(
                matches!(a.values, OutcomeValues::Inline(_)),
                m <= INLINE_OUTCOME_DIM
            );
            assert_eq!(a.dof, m);
            assert_eq!(
                a.innovation(),
                o.innovation.as_view::<Dyn, Const<1>, Const<1>, Dyn>()
            );
            assert_eq!(a.innovation_covariance().into_owned(), o.innovation_covariance);
            assert_eq!(a.to_dyn(), o);
            assert!(!a.applied());
            assert_eq!(a.nis, 2.5);
        }
        let fixed = UpdateOutcome::<f64, 3> {
            innovation: nalgebra::Vector3::new(1.0, 2.0, 3.0),
            innovation_covariance: nalgebra::Matrix3::from_fn(|i, j| (i * 3 + j) as f64),
            nis: 0.5,
            dof: 3,
            decision: GateDecision::Accepted,
            iterations: 1,
        };
        let a = fixed.to_any();
        assert!(a.applied());
        assert_eq!(a.to_dyn(), fixed.to_dyn());
        assert_eq!(a.innovation_covariance()[(2, 1)], 7.0);
    }

    /// `check_noise` finds an asymmetry at every off-diagonal pair (above and below the
    /// tolerance √ε · max |q|), a NaN anywhere and a negative diagonal entry.
    #[test]
    fn check_noise_finds_every_asymmetric_pair() {
        fn run<const N: usize>() {
            let a = SMatrix::<f64, N, N>::from_fn(|i, j| ((i * N + j) as f64 * 0.41).sin());
            let q = a * a.transpose() + SMatrix::<f64, N, N>::identity();
            assert!(check_noise(&q, "Q").is_ok());
            let scale = q.amax();
            for i in 0..N {
                for j in 0..N {
                    if i == j {
                        continue;
                    }
                    let mut bad = q;
                    bad[(i, j)] += 1e-6 * scale;
                    assert!(
                        matches!(
                            check_noise(&bad, "Q"),
                            Err(FilterError::NotSymmetric { what: "Q", .. })
                        ),
                        "N = {N}, ({i}, {j})"
                    );
                    let mut fine = q;
                    fine[(i, j)] += 1e-10 * scale;
                    assert!(check_noise(&fine, "Q").is_ok(), "N = {N}, ({i}, {j})");
                    let mut nan = q;
                    nan[(i, j)] = f64::NAN;
                    assert!(matches!(check_noise(&nan, "Q"), Err(FilterError::NonFinite("Q"))));
                }
                let mut negative = q;
                negative[(i, i)] = -1.0;
                assert!(matches!(
                    check_noise(&negative, "Q"),
                    Err(FilterError::NotPositiveDefinite { what: "Q" })
                ));
            }
        }
        run::<1>();
        run::<2>();
        run::<5>();
        run::<15>();
    }

    /// An outcome whose covariance does not match its innovation keeps ν and a NaN S.
    #[test]
    fn any_outcome_of_an_inconsistent_record() {
        for m in [2, 5] {
            let mut o = outcome(m, GateDecision::Accepted);
            o.innovation_covariance = DMatrix::zeros(m + 1, m);
            let a = o.to_any();
            assert_eq!(a.innovation().into_owned(), o.innovation);
            assert_eq!(a.innovation_covariance().shape(), (m, m));
            assert!(a.innovation_covariance().iter().all(|v| v.is_nan()));
        }
    }
}
