//! Observers: what an engine reports after each step, so that smoothing, logging, NEES
//! accumulation or a user's own bookkeeping need not wrap the engine.
//!
//! An engine `Ekf<T, S, N, O>` / `Ukf<T, S, N, O>` owns an observer `O` (default `()`,
//! which observes nothing and costs nothing) and calls it after every successful
//! predict, update (accepted or rejected) and [`Estimator::set_belief`]; a failed step
//! reports nothing. A pair `(A, B)` observes with both. The RTS smoother
//! ([`crate::RtsSmoother`]) is an observer.
//!
//! [`Estimator::set_belief`]: crate::Estimator::set_belief

use nalgebra::{DMatrixView, DVectorView, RealField, SMatrix};

use crate::estimator::Belief;
use crate::gate::GateDecision;

/// What a predict reports.
#[derive(Debug, Clone, Copy)]
pub struct PredictRecord<'a, T: RealField + Copy, S, const N: usize> {
    /// The time step.
    pub dt: T,
    /// The predicted belief `(x̂⁻_{k+1}, P⁻_{k+1})`.
    pub belief: &'a Belief<T, S, N>,
    /// Φ used by the step (EKF; `None` for the UKF, and for an EKF predict that took
    /// the model's [`fused_step`](crate::ProcessModel::fused_step) because the observer
    /// does not want Φ).
    pub transition: Option<&'a SMatrix<T, N, N>>,
    /// `C_k = Cov(δ_k, δ⁻_{k+1})` (EKF: `P_k Φᵀ`; UKF: the sigma-point cross-covariance),
    /// present when the observer asked for it ([`Observer::wants_cross_covariance`]).
    pub cross_covariance: Option<&'a SMatrix<T, N, N>>,
}

/// What an update reports, at the measurement's own dimension.
#[derive(Debug, Clone, Copy)]
pub struct UpdateRecord<'a, T: RealField + Copy, S, const N: usize> {
    /// The belief after the update (the prior when the gate rejected it).
    pub belief: &'a Belief<T, S, N>,
    /// Innovation ν (length `dof`).
    pub innovation: DVectorView<'a, T>,
    /// Innovation covariance S (`dof × dof`).
    pub innovation_covariance: DMatrixView<'a, T>,
    /// νᵀ S⁻¹ ν.
    pub nis: T,
    /// Measurement dimension.
    pub dof: usize,
    /// The gate's decision.
    pub decision: GateDecision<T>,
    /// Gauss–Newton iterations taken (0 when rejected).
    pub iterations: usize,
}

/// Watches an engine's steps. Every method defaults to doing nothing.
///
/// # Example
/// Count accepted updates and sum their NIS:
/// ```
/// use estim_core::{Observer, UpdateRecord};
/// use nalgebra::Vector1;
///
/// #[derive(Default)]
/// struct NisSum { n: usize, sum: f64 }
/// impl Observer<f64, Vector1<f64>, 1> for NisSum {
///     fn on_update(&mut self, r: &UpdateRecord<'_, f64, Vector1<f64>, 1>) {
///         if r.decision.applied() { self.n += 1; self.sum += r.nis; }
///     }
/// }
/// ```
pub trait Observer<T: RealField + Copy, S, const N: usize> {
    /// Whether predicts should compute the cross-covariance (costs one N×N product in
    /// the EKF). Default false.
    fn wants_cross_covariance(&self) -> bool {
        false
    }
    /// Whether the EKF's predicts must form Φ and report it in
    /// [`PredictRecord::transition`]. Default true; an observer that never reads Φ
    /// returns false, which lets the EKF take a model's
    /// [`fused_step`](crate::ProcessModel::fused_step) (the
    /// record's transition is then `None`). `()` returns false.
    fn wants_transition(&self) -> bool {
        true
    }
    /// After a predict.
    fn on_predict(&mut self, record: &PredictRecord<'_, T, S, N>) {
        let _ = record;
    }
    /// After an update, applied or rejected.
    fn on_update(&mut self, record: &UpdateRecord<'_, T, S, N>) {
        let _ = record;
    }
    /// After the belief was replaced from outside.
    fn on_set_belief(&mut self, belief: &Belief<T, S, N>) {
        let _ = belief;
    }
}

impl<T: RealField + Copy, S, const N: usize> Observer<T, S, N> for () {
    fn wants_transition(&self) -> bool {
        false
    }
}

impl<T: RealField + Copy, S, const N: usize, A, B> Observer<T, S, N> for (A, B)
where
    A: Observer<T, S, N>,
    B: Observer<T, S, N>,
{
    fn wants_cross_covariance(&self) -> bool {
        self.0.wants_cross_covariance() || self.1.wants_cross_covariance()
    }
    fn wants_transition(&self) -> bool {
        self.0.wants_transition() || self.1.wants_transition()
    }
    fn on_predict(&mut self, record: &PredictRecord<'_, T, S, N>) {
        self.0.on_predict(record);
        self.1.on_predict(record);
    }
    fn on_update(&mut self, record: &UpdateRecord<'_, T, S, N>) {
        self.0.on_update(record);
        self.1.on_update(record);
    }
    fn on_set_belief(&mut self, belief: &Belief<T, S, N>) {
        self.0.on_set_belief(belief);
        self.1.on_set_belief(belief);
    }
}

impl<T: RealField + Copy, S, const N: usize, O: Observer<T, S, N> + ?Sized> Observer<T, S, N> for Box<O> {
    fn wants_cross_covariance(&self) -> bool {
        (**self).wants_cross_covariance()
    }
    fn wants_transition(&self) -> bool {
        (**self).wants_transition()
    }
    fn on_predict(&mut self, record: &PredictRecord<'_, T, S, N>) {
        (**self).on_predict(record);
    }
    fn on_update(&mut self, record: &UpdateRecord<'_, T, S, N>) {
        (**self).on_update(record);
    }
    fn on_set_belief(&mut self, belief: &Belief<T, S, N>) {
        (**self).on_set_belief(belief);
    }
}
