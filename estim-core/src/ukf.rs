//! Unscented Kalman filter on manifolds (scaled unscented transform).
//!
//! Sigma points are drawn in the tangent space and mapped with ⊞ (Hertzberg et al.
//! 2013, §4.2; Brossard, Barrau & Bonnabel, "A code for unscented Kalman filtering on
//! manifolds", ICRA 2020). With `c = α²(N + κ)`, `λ = c − N`, `L Lᵀ = P`:
//! `X₀ = x̂`, `X_{±j} = x̂ ⊞ (±√c L)_j`; weights `w₀ᵐ = λ/c`,
//! `w₀ᶜ = λ/c + 1 − α² + β`, `wⱼ = 1/(2c)` (Van der Merwe 2004, §3.2.2).
//!
//! **Predict.** `Y_i = f(X_i, u, Δt)`; the mean is found iteratively on the manifold,
//! `ȳ ← ȳ ⊞ Σ wᵢᵐ (Y_i ⊟ ȳ)` from `ȳ = Y₀` (never by averaging the raw parameters, so
//! angles near ±π and negative centre weights are safe);
//! `P⁻ = Σ wᵢᶜ (Y_i ⊟ ȳ)(Y_i ⊟ ȳ)ᵀ + Q_d`.
//!
//! **Update.** The sigma points are **redrawn** from the predicted belief (ȳ, P⁻), so the
//! update sees Q_d. `Z_i = h(X_i)`, deviations `d_i = ν(Z_i, Z₀)` through the model's
//! innovation function, `d̄ = Σ wᵢᵐ d_i`, innovation `ν = ν(z, Z₀) − d̄`,
//! `S = Σ wᵢᶜ (d_i − d̄)(d_i − d̄)ᵀ + R`, `P_xz = Σ wᵢᶜ (X_i ⊟ ȳ)(d_i − d̄)ᵀ`,
//! `K = P_xz S⁻¹`, `x̂⁺ = ȳ ⊞ K ν`, `P⁺ = P⁻ − K S Kᵀ`, then the reset `G P⁺ Gᵀ`.
//!
//! A measurement declared [`Structure::Selection`](crate::Structure) is exactly linear
//! in the error, for which the unscented transform is exact and equals the Kalman
//! update; the UKF then applies that update directly (`S = H P Hᵀ + R`,
//! `P_xz = P Hᵀ`) without propagating sigma points through h.

use nalgebra::allocator::Allocator;
use nalgebra::{Const, DefaultAllocator, Dim, OMatrix, OVector, RealField, SMatrix, SVector};

use crate::dynamic::DynMeasurement;
use crate::ekf::report_update;
use crate::error::FilterError;
use crate::estimator::{
    check_dt, check_noise, inject, Belief, DynUpdateOutcome, Estimator, Outcome, UpdateOutcome,
};
use crate::gate::Gate;
use crate::linalg::{cholesky_factor, mirror_upper, psd_cholesky_factor, symmetrize_mut};
use crate::manifold::Manifold;
use crate::model::{MeasurementModel, ProcessModel};
use crate::observer::{Observer, PredictRecord};
use crate::source::{cholesky_of, fixed, nis_of, symmetrize_d, HOp, Layout, Runtime, Source};

#[cfg(target_arch = "x86_64")]
mod avx;

/// Configuration of the [`Ukf`] engine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UkfConfig<T> {
    /// Spread α (default 1: with κ = 0 the centre mean weight is 0, none negative).
    pub alpha: T,
    /// β (default 2, optimal for Gaussian priors).
    pub beta: T,
    /// κ (default 0).
    pub kappa: T,
    /// Maximum iterations of the manifold mean (default 20).
    pub mean_max_iterations: usize,
    /// Stop the mean iteration when the tangent correction is at most this times the
    /// sigma-point spread (the largest `‖yᵢ ⊟ mean‖`; default √ε ≈ 1.5e-8), or when a
    /// correction is more than half the previous one: Gauss–Newton on the mean contracts
    /// much faster than that until it reaches the precision the state's representation
    /// allows (e.g. a geodetic position in radians cannot move by 1e-10 m), where the
    /// correction stagnates. Relative to the spread, the test means the same for a
    /// state in metres and one in kilometres.
    pub mean_relative_tolerance: T,
    /// Apply the reset Jacobian after injection (default true).
    pub reset: bool,
}

impl<T: RealField + Copy> Default for UkfConfig<T> {
    fn default() -> Self {
        Self {
            alpha: T::one(),
            beta: nalgebra::convert(2.0),
            kappa: T::zero(),
            mean_max_iterations: 20,
            mean_relative_tolerance: T::default_epsilon().sqrt(),
            reset: true,
        }
    }
}

/// Unscented-transform weights for dimension N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SigmaWeights<T> {
    /// Scale `c = α²(N + κ)`; sigma offsets are `±√c` times the columns of `L`.
    pub c: T,
    /// Centre mean weight `λ/c`.
    pub mean0: T,
    /// Centre covariance weight `λ/c + 1 − α² + β`.
    pub cov0: T,
    /// Weight of every other point, `1/(2c)`.
    pub other: T,
}

impl<T: RealField + Copy> SigmaWeights<T> {
    /// Weights for an N-dimensional tangent space.
    pub fn new(config: &UkfConfig<T>, n: usize) -> Result<Self, FilterError> {
        let n: T = nalgebra::convert(n as f64);
        let c = config.alpha * config.alpha * (n + config.kappa);
        if !c.is_finite() || c <= T::zero() {
            return Err(FilterError::Config("UKF needs α²(N + κ) > 0".into()));
        }
        let lambda = c - n;
        let mean0 = lambda / c;
        Ok(Self {
            c,
            mean0,
            cov0: mean0 + T::one() - config.alpha * config.alpha + config.beta,
            other: T::one() / (c + c),
        })
    }
}

/// UKF over any [`ProcessModel`] and [`MeasurementModel`], reporting every step to its
/// observer `O` ([`Observer`]; `()` by default).
#[derive(Debug, Clone)]
pub struct Ukf<T: RealField + Copy, S, const N: usize, O = ()> {
    belief: Belief<T, S, N>,
    config: UkfConfig<T>,
    weights: SigmaWeights<T>,
    observer: O,
}

impl<T: RealField + Copy, S: Manifold<T, N>, const N: usize> Ukf<T, S, N, ()> {
    /// A UKF with the default configuration.
    pub fn new(x0: S, p0: SMatrix<T, N, N>) -> Result<Self, FilterError> {
        Self::with_config(x0, p0, UkfConfig::default())
    }

    /// A UKF with the given configuration.
    pub fn with_config(x0: S, p0: SMatrix<T, N, N>, config: UkfConfig<T>) -> Result<Self, FilterError> {
        Self::from_belief(Belief::new(x0, p0)?, config)
    }

    /// A UKF from a belief.
    pub fn from_belief(belief: Belief<T, S, N>, config: UkfConfig<T>) -> Result<Self, FilterError> {
        let weights = SigmaWeights::new(&config, N)?;
        if config.mean_max_iterations == 0 {
            return Err(FilterError::Config(
                "mean_max_iterations must be at least 1".into(),
            ));
        }
        let tol = config.mean_relative_tolerance;
        if !(tol.is_finite() && tol >= T::zero()) {
            return Err(FilterError::Config(
                "mean_relative_tolerance must be finite and non-negative".into(),
            ));
        }
        Ok(Self {
            belief,
            config,
            weights,
            observer: (),
        })
    }
}

impl<T: RealField + Copy, S: Manifold<T, N>, const N: usize, O: Observer<T, S, N>> Ukf<T, S, N, O> {
    /// The same engine reporting to `observer` (which is told the current belief).
    pub fn with_observer<O2: Observer<T, S, N>>(self, mut observer: O2) -> Ukf<T, S, N, O2> {
        observer.on_set_belief(&self.belief);
        Ukf {
            belief: self.belief,
            config: self.config,
            weights: self.weights,
            observer,
        }
    }

    /// The engine's parts: belief and observer.
    pub fn into_parts(self) -> (Belief<T, S, N>, O) {
        (self.belief, self.observer)
    }

    /// The configuration.
    pub fn config(&self) -> &UkfConfig<T> {
        &self.config
    }

    /// The sigma-point weights.
    pub fn weights(&self) -> &SigmaWeights<T> {
        &self.weights
    }

    /// Scaled square root `√c L` of the current covariance.
    ///
    /// A singular but PSD P (a state known exactly) is a valid belief, yet has no
    /// Cholesky factor; it then falls back to the semi-definite factor, whose zero
    /// columns put the sigma points of that direction on the mean — exact for the
    /// unscented transform. (Previously the UKF refused such a belief with
    /// `Factorisation { what: "P" }` while the EKF ran it.)
    fn sigma_offsets(&self, what: &'static str) -> Result<SMatrix<T, N, N>, FilterError> {
        Self::sigma_offsets_of(self.belief.covariance(), &self.weights, what)
    }

    /// The sigma offsets of `p`: its Cholesky factor (or the PSD one) times `√c`.
    fn sigma_offsets_of(
        p: &SMatrix<T, N, N>,
        weights: &SigmaWeights<T>,
        what: &'static str,
    ) -> Result<SMatrix<T, N, N>, FilterError> {
        let l = match cholesky_factor(p, what) {
            Ok(l) => l,
            Err(FilterError::Factorisation { .. }) => psd_cholesky_factor(p, what)?,
            Err(e) => return Err(e),
        };
        Ok(l * weights.c.sqrt())
    }

    /// Iterative weighted mean on the manifold of `y0` (centre) and the ± points, with
    /// every point's deviation `y ⊟ mean` from it. Each Gauss–Newton step `mean ←
    /// mean ⊞ Σ wᵢ (yᵢ ⊟ mean)` needs the deviations from the current mean; a step of
    /// at most `mean_relative_tolerance` times the spread, or one more than half the
    /// previous step (stagnation, [`UkfConfig::mean_relative_tolerance`]), ends the
    /// iteration without being applied, so that the deviations it was computed from are
    /// those from the returned mean (the covariance reuses them instead of a further
    /// pass of ⊟).
    ///
    /// The deviations of the ± points are written into `dp`, `dm` (caller-owned, so
    /// that the 2N vectors are not copied out).
    fn manifold_mean(
        w: &SigmaWeights<T>,
        config: &UkfConfig<T>,
        y0: &S,
        plus: &[S; N],
        minus: &[S; N],
        dp: &mut [SVector<T, N>; N],
        dm: &mut [SVector<T, N>; N],
    ) -> (S, SVector<T, N>) {
        let mut mean = y0.clone();
        let deviations = |mean: &S, dp: &mut [SVector<T, N>; N], dm: &mut [SVector<T, N>; N]| {
            let from_mean = mean.boxminus_from();
            for j in 0..N {
                dp[j] = from_mean(&plus[j]);
                dm[j] = from_mean(&minus[j]);
            }
            from_mean(y0)
        };
        let half = nalgebra::convert::<f64, T>(0.5);
        let mut previous: Option<T> = None;
        for _ in 0..config.mean_max_iterations {
            let d0 = deviations(&mean, dp, dm);
            // d = w₀ d₀ + w Σ_j (d⁺_j + d⁻_j), entry by entry in the order of j, over
            // contiguous runs.
            let mut d = d0 * w.mean0;
            for (p, m) in dp.iter().zip(dm.iter()) {
                for ((o, &a), &b) in d.as_mut_slice().iter_mut().zip(p.as_slice()).zip(m.as_slice()) {
                    *o += (a + b) * w.other;
                }
            }
            let norm = d.norm();
            let mut spread2 = d0.norm_squared();
            for (p, m) in dp.iter().zip(dm.iter()) {
                spread2 = spread2.max(p.norm_squared()).max(m.norm_squared());
            }
            let converged = norm <= config.mean_relative_tolerance * spread2.sqrt();
            if converged || previous.is_some_and(|p| norm > p * half) {
                return (mean, d0);
            }
            previous = Some(norm);
            mean = mean.boxplus(&d);
        }
        let d0 = deviations(&mean, dp, dm);
        (mean, d0)
    }

    /// The predicted mean and, when `with_cross`, the cross-covariance `P_{x,x⁺}`; the
    /// predicted covariance is written into the belief's scratch (committed by the
    /// caller).
    fn step_prediction<P>(
        &mut self,
        model: &P,
        u: &P::Input,
        dt: T,
        with_cross: bool,
    ) -> Result<(S, Option<SMatrix<T, N, N>>), FilterError>
    where
        P: ProcessModel<T, N, State = S>,
    {
        check_dt(dt, model.max_dt())?;
        let Self {
            belief,
            config,
            weights,
            ..
        } = self;
        let (x, p, out) = belief.with_scratch();
        let offsets = Self::sigma_offsets_of(p, weights, "P")?;
        let q_d = model.process_noise(x, u, dt)?;
        check_noise(&q_d, "Q_d")?;
        let y0 = model.propagate(x, u, dt)?;
        let at_x = x.boxplus_at();
        let mut plus: [S; N] = core::array::from_fn(|j| at_x(&offsets.column(j).into_owned()));
        let mut minus: [S; N] = core::array::from_fn(|j| at_x(&-offsets.column(j)));
        // The 2N points propagated in place, as batches (the model may step several at
        // once).
        model.propagate_many(&mut plus, u, dt)?;
        model.propagate_many(&mut minus, u, dt)?;
        let mut dev_plus = [SVector::<T, N>::zeros(); N];
        let mut dev_minus = [SVector::<T, N>::zeros(); N];
        let (mean, d0) =
            Self::manifold_mean(weights, config, &y0, &plus, &minus, &mut dev_plus, &mut dev_minus);
        if !mean.is_finite() {
            return Err(FilterError::NonFinite("sigma-point mean"));
        }
        let w = &*weights;
        // P = Q_d + w₀ d₀ d₀ᵀ + w Σ_j (d⁺_j d⁺_jᵀ + d⁻_j d⁻_jᵀ) on the upper triangle,
        // mirrored: exactly symmetric.
        out.copy_from(&q_d);
        accumulate_deviations(out, &d0, w.cov0, &dev_plus, &dev_minus, w.other);
        mirror_upper(out);
        let cross = with_cross.then(|| {
            let mut cross = SMatrix::<T, N, N>::zeros();
            for j in 0..N {
                let col: SVector<T, N> = offsets.column(j).into_owned();
                cross += col * (dev_plus[j] - dev_minus[j]).transpose() * w.other;
            }
            cross
        });
        Ok((mean, cross))
    }

    fn correct<Src, G>(&mut self, src: &Src, gate: &mut G) -> Result<Outcome<T, Src::D>, FilterError>
    where
        Src: Source<T, S, N>,
        G: Gate<T>,
        DefaultAllocator: Allocator<Src::D>
            + Allocator<Src::D, Src::D>
            + Allocator<Src::D, Const<N>>
            + Allocator<Const<N>, Src::D>
            + Allocator<Const<1>, Src::D>,
    {
        if !src.finite() {
            return Err(FilterError::NonFinite("measurement"));
        }
        let d = src.dim();
        let x = self.belief.state();
        let p = *self.belief.covariance();
        let r = src.noise(x)?;
        let (nu, s, p_xz) = if let Layout::Selection(_) = src.layout() {
            // Exactly linear: the unscented transform reproduces S = H P Hᵀ + R and
            // P_xz = P Hᵀ; apply them directly.
            let op = HOp {
                h: None,
                layout: src.layout(),
                d,
            };
            let p_ht: OMatrix<T, Const<N>, Src::D> = op.mul_ht::<Const<N>>(&p);
            let s = op.mul_ht::<Src::D>(&p_ht.transpose()) + &r;
            (src.residual(x)?, s, p_ht)
        } else {
            let offsets = self.sigma_offsets("P")?;
            let reference = src.reference(x)?;
            let mut d_plus = OMatrix::<T, Src::D, Const<N>>::zeros_generic(d, Const::<N>);
            let mut d_minus = OMatrix::<T, Src::D, Const<N>>::zeros_generic(d, Const::<N>);
            let at_x = x.boxplus_at();
            for j in 0..N {
                let col: SVector<T, N> = offsets.column(j).into_owned();
                d_plus.set_column(j, &src.deviation(&reference, x, &at_x(&col))?);
                d_minus.set_column(j, &src.deviation(&reference, x, &at_x(&(-col)))?);
            }
            let w = &self.weights;
            // Centre deviation is 0 by construction, so its mean weight drops out.
            let mut d_bar = OVector::<T, Src::D>::zeros_generic(d, Const::<1>);
            for j in 0..N {
                d_bar += (d_plus.column(j) + d_minus.column(j)) * w.other;
            }
            let nu = src.reference_residual(&reference, x)? - &d_bar;
            if !nu.iter().all(|v| v.is_finite()) {
                return Err(FilterError::NonFinite("innovation"));
            }
            let mut s = &d_bar * d_bar.transpose() * w.cov0 + &r;
            let mut p_xz = OMatrix::<T, Const<N>, Src::D>::zeros_generic(Const::<N>, d);
            for j in 0..N {
                let ep = d_plus.column(j) - &d_bar;
                let em = d_minus.column(j) - &d_bar;
                s += (&ep * ep.transpose() + &em * em.transpose()) * w.other;
                p_xz += offsets.column(j) * (ep - em).transpose() * w.other;
            }
            (nu, s, p_xz)
        };
        let s = symmetrize_d(&s);
        let chol = cholesky_of(s.clone(), "S")?;
        let nis = nis_of(&chol, &nu)?;
        let decision = gate.assess(nis, d.value())?;
        let outcome = Outcome {
            innovation: nu,
            innovation_covariance: s,
            nis,
            dof: d.value(),
            decision,
            iterations: if decision.applied() { 1 } else { 0 },
        };
        if decision.applied() {
            let k: OMatrix<T, Const<N>, Src::D> = chol.solve(&p_xz.transpose()).transpose();
            let delta = &k * &outcome.innovation;
            let mut p_post = p - &k * &outcome.innovation_covariance * k.transpose();
            symmetrize_mut(&mut p_post);
            let x_new = inject(x, &delta, &mut p_post, self.config.reset);
            self.belief.commit(x_new, &p_post)?;
        }
        report_update(&mut self.observer, &self.belief, &outcome);
        Ok(outcome)
    }
}

/// `P ← P + w₀ d₀ d₀ᵀ + w Σ_j (d⁺_j d⁺_jᵀ + d⁻_j d⁻_jᵀ)` on the upper triangle (the
/// caller mirrors it), column by column: column c gains `d (d_c w)` per deviation d,
/// the terms in that order. In f64 on an x86-64 CPU with AVX2 (checked once, at run
/// time), for N ≤ 16, four rows at a time, the same numbers to the bit.
fn accumulate_deviations<T: RealField + Copy, const N: usize>(
    p: &mut SMatrix<T, N, N>,
    d0: &SVector<T, N>,
    w0: T,
    plus: &[SVector<T, N>; N],
    minus: &[SVector<T, N>; N],
    w: T,
) {
    #[cfg(target_arch = "x86_64")]
    if avx::accumulate_upper(p, d0, w0, plus, minus, w) {
        return;
    }
    accumulate_deviations_portable(p, d0, w0, plus, minus, w);
}

/// [`accumulate_deviations`] in portable code: each column over all N rows in a
/// register-held N-vector (a loop of fixed length, which vectorises, where the upper
/// part alone would be a short loop of varying length), without the N×N temporaries
/// of each outer product.
fn accumulate_deviations_portable<T: RealField + Copy, const N: usize>(
    p: &mut SMatrix<T, N, N>,
    d0: &SVector<T, N>,
    w0: T,
    plus: &[SVector<T, N>; N],
    minus: &[SVector<T, N>; N],
    w: T,
) {
    for c in 0..N {
        let column = &mut p.as_mut_slice()[c * N..(c + 1) * N];
        let mut acc = [T::zero(); N];
        acc.copy_from_slice(column);
        let mut add = |d: &SVector<T, N>, weight: T| {
            let f = d[c] * weight;
            for (o, &v) in acc.iter_mut().zip(d.as_slice()) {
                *o += v * f;
            }
        };
        add(d0, w0);
        for (dp, dm) in plus.iter().zip(minus) {
            add(dp, w);
            add(dm, w);
        }
        column.copy_from_slice(&acc);
    }
}

impl<T: RealField + Copy, S: Manifold<T, N>, const N: usize, O: Observer<T, S, N>> Estimator<T, N>
    for Ukf<T, S, N, O>
{
    type State = S;
    type Observer = O;

    fn belief(&self) -> &Belief<T, S, N> {
        &self.belief
    }

    fn set_belief(&mut self, belief: Belief<T, S, N>) {
        self.belief = belief;
        self.observer.on_set_belief(&self.belief);
    }

    fn observer(&self) -> &O {
        &self.observer
    }

    fn observer_mut(&mut self) -> &mut O {
        &mut self.observer
    }

    fn predict<P>(&mut self, model: &P, u: &P::Input, dt: T) -> Result<(), FilterError>
    where
        P: ProcessModel<T, N, State = S>,
    {
        let wants = self.observer.wants_cross_covariance();
        let (x, cross) = self.step_prediction(model, u, dt, wants)?;
        self.belief.commit_scratch(x)?;
        self.observer.on_predict(&PredictRecord {
            dt,
            belief: &self.belief,
            transition: None,
            cross_covariance: cross.as_ref(),
        });
        Ok(())
    }

    fn update<H, G, const M: usize>(
        &mut self,
        model: &H,
        z: &H::Measurement,
        ctx: &H::Context,
        gate: &mut G,
    ) -> Result<UpdateOutcome<T, M>, FilterError>
    where
        H: MeasurementModel<T, N, M, State = S>,
        G: Gate<T>,
    {
        self.correct(&fixed(model, z, ctx)?, gate)
    }

    fn update_dyn<D, G>(&mut self, measurement: &D, gate: &mut G) -> Result<DynUpdateOutcome<T>, FilterError>
    where
        D: DynMeasurement<T, N, State = S> + ?Sized,
        G: Gate<T>,
    {
        self.correct(&Runtime::new(measurement)?, gate)
    }
}
