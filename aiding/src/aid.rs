//! The plug-in point of the navigator: an [`Aid`] sees every epoch and applies any
//! number of updates through the engine.
//!
//! At each epoch (one IMU sample, after the predict to it) the navigator calls every
//! aid in the user's order with an [`AidInput`] — the sample, the stance decision and
//! its statistic, the time step — and mutable access to the engine, from which the aid
//! reads the belief (state and covariance) and to which it applies its updates. What
//! an aid needs to remember between epochs (the last stance position, a rejection
//! count, a step history) it keeps itself. Each aid owns its gate(s) and reports what
//! it did as [`NavEvent`]s carrying its name and, for updates, the outcome at the
//! measurement's own dimension. An aid never aborts the navigation: a failed update is
//! an event, and the engine's belief is unchanged by it.
//!
//! The shipped aids ([`crate::aids`]) — ZUPT, ZARU, building heading, heading and
//! position fixes — are aids like any other; the navigator has no special knowledge of
//! them.
//!
//! # Example
//! A flat-floor constraint (the height stays where it was at the first stance):
//! ```
//! use estim_aiding::aid::{Aid, AidInput, NavEvent};
//! use estim_core::{ChiSquareGate, Estimator, MeasurementModel, ModelError};
//! use estim_models::InsState;
//! use nalgebra::{Matrix1, SMatrix, Vector1};
//!
//! /// h(x) = height above the ellipsoid (m); δh = −δp_D.
//! struct Height(f64);
//! impl MeasurementModel<f64, 15, 1> for Height {
//!     type State = InsState<f64>;
//!     type Measurement = Vector1<f64>;
//!     type Context = ();
//!     fn predict(&self, x: &InsState<f64>, _: &()) -> Result<Vector1<f64>, ModelError> {
//!         Ok(Vector1::new(x.position.h))
//!     }
//!     fn noise(&self, _: &InsState<f64>, _: &()) -> Result<Matrix1<f64>, ModelError> {
//!         Ok(Matrix1::new(self.0 * self.0))
//!     }
//! }
//!
//! struct FlatFloor { model: Height, floor: Option<f64>, gate: ChiSquareGate }
//! impl<E: Estimator<f64, 15, State = InsState<f64>>> Aid<E, 15> for FlatFloor {
//!     fn name(&self) -> &str { "flat-floor" }
//!     fn epoch(&mut self, input: &AidInput<'_>, engine: &mut E, events: &mut Vec<NavEvent>) {
//!         if !input.stance { return; }
//!         let floor = *self.floor.get_or_insert(engine.state().position.h);
//!         let r = engine.update(&self.model, &Vector1::new(floor), &(), &mut self.gate);
//!         events.push(NavEvent::from_update("flat-floor", r));
//!     }
//! }
//! ```

use std::sync::Arc;

use nalgebra::RealField;

use estim_core::{AnyOutcome, FilterError, GateDecision, Outcome};
use estim_sensors::ImuSample;

/// What an aid sees of one epoch besides the engine.
#[derive(Debug, Clone, Copy)]
pub struct AidInput<'a> {
    /// Index of the sample (from 0, counted over the navigator's input).
    pub index: usize,
    /// Time of the epoch, s.
    pub t: f64,
    /// The IMU sample of the epoch: ω̃_ib^b (rad/s) and f̃_ib^b (m/s²), body axes, as
    /// measured (biases not removed). For an integrating IMU, the mean rates over the
    /// interval ending at `t` (Δθ/Δt, Δv/Δt).
    pub sample: &'a ImuSample<f64>,
    /// The time step of the predict that led to this epoch, s (0 at the first epoch).
    pub dt: f64,
    /// The detector's stance (zero-velocity) decision for this sample.
    pub stance: bool,
    /// The detector's statistic for this sample (below its threshold = stance).
    pub statistic: f64,
    /// The detector's threshold.
    pub threshold: f64,
    /// Whether this epoch starts a stance phase (stance now, not at the previous epoch).
    pub stance_start: bool,
    /// Whether the previous epoch was the last of a stance phase (swing now, stance
    /// before): the moment a completed stance can be used (e.g. for a step vector).
    pub stance_end: bool,
}

/// A plug-in aid of the navigator (module documentation).
///
/// `E` is the navigator's engine type and `N` its error-state dimension; an aid usually
/// implements `Aid<E, N>` for every `E: Estimator<f64, N, State = S>` of the states it
/// understands, so that it runs with the EKF, the iterated EKF and the UKF alike.
pub trait Aid<E, const N: usize> {
    /// The aid's name, carried by its events.
    fn name(&self) -> &str;

    /// One epoch: read the belief from `engine`, apply any updates through it, and
    /// report them in `events`.
    fn epoch(&mut self, input: &AidInput<'_>, engine: &mut E, events: &mut Vec<NavEvent>);

    /// Forget what the aid remembers of the stream (called when a new stream starts).
    fn reset(&mut self) {}
}

impl<E, const N: usize, A: Aid<E, N> + ?Sized> Aid<E, N> for Box<A> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn epoch(&mut self, input: &AidInput<'_>, engine: &mut E, events: &mut Vec<NavEvent>) {
        (**self).epoch(input, engine, events);
    }
    fn reset(&mut self) {
        (**self).reset();
    }
}

/// Something the navigator or an aid did at an epoch.
#[derive(Debug, Clone, PartialEq)]
pub enum NavEvent {
    /// An update was attempted and assessed by the aid's gate (applied or rejected).
    Update {
        /// The aid's name.
        aid: Arc<str>,
        /// The outcome at the measurement's own dimension (held inline, without an
        /// allocation, up to [`estim_core::INLINE_OUTCOME_DIM`] rows).
        outcome: AnyOutcome<f64>,
    },
    /// An update failed (model or numerical error); the belief is unchanged.
    Failed {
        /// The aid's name.
        aid: Arc<str>,
        /// What failed.
        error: FilterError,
    },
    /// An aid's recovery after a run of rejections: it changed the belief's covariance
    /// (and said which states and by what rule in `what`) so that its measurements can
    /// be accepted again without a jump in the other states.
    Recovery {
        /// The aid's name.
        aid: Arc<str>,
        /// What was done.
        what: String,
        /// How many consecutive rejections preceded it.
        rejections: usize,
    },
    /// The predict to this epoch spanned more than the navigator's gap limit.
    Gap {
        /// The time step, s.
        dt: f64,
        /// The nominal sample interval, s.
        nominal: f64,
    },
    /// The sample reached the sensor's range on at least one axis (flags per body
    /// axis: gyro x, y, z, accelerometer x, y, z).
    Saturated {
        /// Gyro axes at or beyond the range.
        gyro: [bool; 3],
        /// Accelerometer axes at or beyond the range.
        accel: [bool; 3],
    },
}

impl NavEvent {
    /// The event of an update attempt: [`NavEvent::Update`] or [`NavEvent::Failed`].
    pub fn from_update<D: nalgebra::Dim>(
        aid: impl Into<Arc<str>>,
        result: Result<Outcome<f64, D>, FilterError>,
    ) -> Self
    where
        nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<D> + nalgebra::allocator::Allocator<D, D>,
    {
        let aid = aid.into();
        match result {
            Ok(o) => NavEvent::Update {
                aid,
                outcome: o.to_any(),
            },
            Err(error) => NavEvent::Failed { aid, error },
        }
    }

    /// The aid that produced the event, if any (gaps and saturation are the
    /// navigator's).
    pub fn aid(&self) -> Option<&str> {
        match self {
            NavEvent::Update { aid, .. } | NavEvent::Failed { aid, .. } | NavEvent::Recovery { aid, .. } => {
                Some(aid)
            }
            _ => None,
        }
    }

    /// Whether the event is an applied update.
    pub fn applied(&self) -> bool {
        matches!(self, NavEvent::Update { outcome, .. } if outcome.applied())
    }

    /// Whether the event is an update the gate rejected.
    pub fn rejected(&self) -> bool {
        matches!(
            self,
            NavEvent::Update {
                outcome: AnyOutcome {
                    decision: GateDecision::Rejected { .. },
                    ..
                },
                ..
            }
        )
    }

    /// The normalised innovation squared of an update event.
    pub fn nis(&self) -> Option<f64> {
        match self {
            NavEvent::Update { outcome, .. } => Some(outcome.nis),
            _ => None,
        }
    }
}

/// Counts an aid's consecutive gate rejections and says when to recover.
///
/// The χ² gate of an aid should not force updates (a forced ZUPT after a long
/// divergence moves the position by metres through the velocity–position
/// correlation); instead the aid counts rejections here and, after `limit` in a row,
/// runs its own recovery (e.g. [`crate::aids::inflate_block`]) before
/// updating again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RejectionCounter {
    limit: usize,
    run: usize,
}

impl RejectionCounter {
    /// Recover after `limit` consecutive rejections (`limit ≥ 1`; 0 is taken as 1).
    pub fn new(limit: usize) -> Self {
        Self {
            limit: limit.max(1),
            run: 0,
        }
    }

    /// Record an update outcome; returns true when the run of rejections has reached
    /// the limit — and for every rejection after that, until an update passes the gate
    /// on its own (so a long divergence is recovered at every epoch, as the gate's own
    /// open mode would, but without a forced update).
    pub fn record<T: RealField + Copy>(&mut self, decision: &GateDecision<T>) -> bool {
        if decision.applied() {
            self.run = 0;
            return false;
        }
        self.run += 1;
        self.run >= self.limit
    }

    /// Rejections in a row so far.
    pub fn run(&self) -> usize {
        self.run
    }

    /// The limit.
    pub fn limit(&self) -> usize {
        self.limit
    }

    /// Forget the run.
    pub fn reset(&mut self) {
        self.run = 0;
    }
}
