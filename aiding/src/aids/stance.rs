//! Stance updates as aids: ZUPT (plain or with a platform lever arm) and ZARU, each
//! applied at every stance epoch, with its own χ² gate and a recovery that never
//! teleports.

use std::sync::Arc;

use estim_core::{ChiSquareGate, Estimator, FilterError, GateDecision, Manifold};
use estim_models::{InsState, InsView};

use crate::aid::{Aid, AidInput, NavEvent, RejectionCounter};
use crate::aids::{consider_update, inflate_and_retry};
use crate::lift::OnIns;
use crate::zaru::Zaru;
use crate::zupt::Zupt;

/// Default gate probability of the stance aids.
const GATE_PROBABILITY: f64 = 0.9999;
/// Default largest position correction of a recovery update, m.
const MAX_POSITION_CORRECTION: f64 = 1.0;
/// Default number of consecutive rejections before a recovery.
const RECOVERY_AFTER: usize = 10;

/// A χ² gate that never forces an update (the aids recover instead).
fn never_forcing(probability: f64) -> Result<ChiSquareGate, FilterError> {
    ChiSquareGate::new(probability, usize::MAX)
}

/// The zero-velocity update at every stance epoch ([`Zupt`]: `h(x) = v^n`, or
/// `v^n − Ĉ_b^n((ω̃ − b̂_g) × r^b)` with a platform lever arm; the epoch's raw gyro
/// sample is the update's context).
///
/// **Gate and recovery.** A χ² gate (default p = 0.9999) rejects outliers (a foot that
/// is not still). After `recovery_after` (default 10) rejections in a row, the velocity
/// — and at every further rejection until one passes on its own — the ZUPT is applied
/// anyway (as the gate's open mode would), **unless** that forced update would move the
/// position by more than `max_position_correction` (default 1 m): a forced ZUPT
/// after a long divergence moves the position by metres through the velocity–position
/// correlation (23.7 m in one sample on the x-io long walk). The update is then applied
/// as a consider update ([`consider_update`]): velocity, attitude and biases take the
/// full correction, the position keeps its value and its covariance stays honest, and a
/// [`NavEvent::Recovery`] is reported.
#[derive(Debug, Clone)]
pub struct ZuptAid {
    name: Arc<str>,
    model: Zupt<f64>,
    gate: ChiSquareGate,
    counter: RejectionCounter,
    max_position_correction: f64,
    statistic_velocity: f64,
}

impl ZuptAid {
    /// A ZUPT aid named `"zupt"` with the default gate and recovery.
    ///
    /// # Errors
    /// None in practice (the default gate probability is valid); typed for symmetry.
    pub fn new(model: Zupt<f64>) -> Result<Self, FilterError> {
        Self::with_gate(model, GATE_PROBABILITY, RECOVERY_AFTER)
    }

    /// A ZUPT aid with gate probability `probability` and recovery after
    /// `recovery_after` consecutive rejections.
    ///
    /// # Errors
    /// [`FilterError::Config`] for a probability outside (0, 1).
    pub fn with_gate(model: Zupt<f64>, probability: f64, recovery_after: usize) -> Result<Self, FilterError> {
        Ok(Self {
            name: Arc::from("zupt"),
            model,
            gate: never_forcing(probability)?,
            counter: RejectionCounter::new(recovery_after),
            max_position_correction: MAX_POSITION_CORRECTION,
            statistic_velocity: 0.0,
        })
    }

    /// The same aid under another name.
    pub fn named(mut self, name: &str) -> Self {
        self.name = Arc::from(name);
        self
    }

    /// The largest position correction a recovery update may make, m (default 1 m). On
    /// the fast-gait
    /// PyShoe trial, recoveries correct the position by up to about 1 m and those
    /// corrections are right (with PyShoe's per-file thresholds, a 0.5 m bound raised its
    /// RMSE from 0.25 m to 0.61 m); the
    /// x-io jump this guards against was 23.7 m.
    pub fn with_max_position_correction(mut self, metres: f64) -> Self {
        self.max_position_correction = metres.abs();
        self
    }

    /// The same aid with a velocity noise that follows the detector's statistic T:
    /// `σ_k² = σ² + c² T_k` (c in m/s per √(statistic unit); 0: off, the default).
    pub fn with_statistic_noise(mut self, c: f64) -> Self {
        self.statistic_velocity = if c.is_finite() { c.abs() } else { 0.0 };
        self
    }

    /// The measurement model.
    pub fn model(&self) -> &Zupt<f64> {
        &self.model
    }
}

impl<E, const N: usize> Aid<E, N> for ZuptAid
where
    E: Estimator<f64, N>,
    E::State: InsView<f64> + Manifold<f64, N>,
{
    fn name(&self) -> &str {
        &self.name
    }

    fn epoch(&mut self, input: &AidInput<'_>, engine: &mut E, events: &mut Vec<NavEvent>) {
        if !input.stance {
            return;
        }
        let z = self.model.measurement();
        let omega = input.sample.omega_ib_b;
        let c = self.statistic_velocity;
        let scaled = (c > 0.0 && input.statistic.is_finite() && input.statistic > 0.0)
            .then(|| {
                let s = self.model.sigma();
                self.model
                    .with_sigma((s * s + c * c * input.statistic).sqrt())
                    .ok()
            })
            .flatten();
        let zupt = scaled.as_ref().unwrap_or(&self.model);
        let model = OnIns::<_, E::State>::new(zupt);
        let r = engine.update(&model, &z, &omega, &mut self.gate);
        let recover = match &r {
            Ok(o) => match o.decision {
                GateDecision::Rejected { threshold } if self.counter.record(&o.decision) => Some(threshold),
                d => {
                    self.counter.record(&d);
                    None
                }
            },
            Err(_) => None,
        };
        events.push(NavEvent::from_update(self.name.clone(), r));
        if let Some(threshold) = recover {
            let run = self.counter.run();
            let pos = InsState::<f64>::POS;
            // The forced update, unless it would move the position implausibly far; then
            // the consider update, which keeps the position.
            let forced = consider_update(engine.belief(), &model, &z, &omega, 0..0, threshold, run);
            let allowed = self.max_position_correction;
            let r = match forced {
                Ok((b, d, o)) if d.rows(pos.start, pos.len()).norm() <= allowed => {
                    engine.set_belief(b);
                    Ok(o)
                }
                Ok(_) => consider_update(engine.belief(), &model, &z, &omega, pos, threshold, run).map(|(b, _, o)| {
                    engine.set_belief(b);
                    events.push(NavEvent::Recovery {
                        aid: self.name.clone(),
                        what: "forced ZUPT would have moved the position too far: applied as a consider update \
                               (velocity, attitude, biases corrected; position kept)"
                            .into(),
                        rejections: run,
                    });
                    o
                }),
                Err(e) => Err(e),
            };
            events.push(NavEvent::from_update(self.name.clone(), r));
        }
    }

    fn reset(&mut self) {
        self.counter.reset();
    }
}

/// The zero-angular-rate update at every stance epoch ([`Zaru`]: `h(x) = S b_g`
/// against `z = S ω̃`, on all axes or on those perpendicular to a platform's rotation
/// axis). Gate and recovery as [`ZuptAid`], on the gyro-bias block.
#[derive(Debug, Clone)]
pub struct ZaruAid<const M: usize> {
    name: Arc<str>,
    model: Zaru<f64, M>,
    gate: ChiSquareGate,
    counter: RejectionCounter,
    max_statistic: f64,
}

impl<const M: usize> ZaruAid<M> {
    /// A ZARU aid named `"zaru"` with the default gate and recovery.
    ///
    /// # Errors
    /// As [`ZuptAid::new`].
    pub fn new(model: Zaru<f64, M>) -> Result<Self, FilterError> {
        Self::with_gate(model, GATE_PROBABILITY, RECOVERY_AFTER)
    }

    /// A ZARU aid with gate probability `probability` and recovery after
    /// `recovery_after` consecutive rejections.
    ///
    /// # Errors
    /// [`FilterError::Config`] for a probability outside (0, 1).
    pub fn with_gate(
        model: Zaru<f64, M>,
        probability: f64,
        recovery_after: usize,
    ) -> Result<Self, FilterError> {
        Ok(Self {
            name: Arc::from("zaru"),
            model,
            gate: never_forcing(probability)?,
            counter: RejectionCounter::new(recovery_after),
            max_statistic: f64::INFINITY,
        })
    }

    /// The same aid applied only at stance epochs whose detector statistic is below
    /// `max_statistic` (same units as the detector's statistic; default ∞: every
    /// stance epoch). A foot in stance can still roll a few °/s; the rate is zero
    /// only when the statistic sits near its noise floor.
    pub fn with_max_statistic(mut self, max_statistic: f64) -> Self {
        self.max_statistic = if max_statistic.is_nan() {
            f64::INFINITY
        } else {
            max_statistic
        };
        self
    }

    /// The same aid under another name.
    pub fn named(mut self, name: &str) -> Self {
        self.name = Arc::from(name);
        self
    }
}

impl<E, const N: usize, const M: usize> Aid<E, N> for ZaruAid<M>
where
    E: Estimator<f64, N>,
    E::State: InsView<f64> + Manifold<f64, N>,
{
    fn name(&self) -> &str {
        &self.name
    }

    fn epoch(&mut self, input: &AidInput<'_>, engine: &mut E, events: &mut Vec<NavEvent>) {
        // A NaN statistic is not below the gate either.
        let still = input.statistic.partial_cmp(&self.max_statistic) == Some(core::cmp::Ordering::Less);
        if !input.stance || !still {
            return;
        }
        let z = self.model.measurement(&input.sample.omega_ib_b);
        let model = OnIns::<_, E::State>::new(&self.model);
        let r = engine.update(&model, &z, &(), &mut self.gate);
        let recover = match &r {
            Ok(o) => self.counter.record(&o.decision),
            Err(_) => false,
        };
        events.push(NavEvent::from_update(self.name.clone(), r));
        if recover {
            // The residual is S(ω̃ − b̂_g); raise every gyro-bias axis by its largest square.
            let d = (input.sample.omega_ib_b - engine.state().ins().b_g).amax();
            let gate = &mut self.gate;
            inflate_and_retry::<_, _, N>(
                engine,
                &self.name,
                InsState::<f64>::BG,
                &[d * d; 3],
                self.counter.run(),
                "gyro-bias variance raised by the squared residual",
                |e| e.update(&model, &z, &(), gate),
                events,
            );
        }
    }

    fn reset(&mut self) {
        self.counter.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use estim_core::Ekf;
    use estim_models::GeodeticPosition;
    use estim_sensors::ImuSample;
    use nalgebra::{SMatrix, UnitQuaternion, Vector3};

    fn engine() -> Ekf<f64, InsState<f64>, 15> {
        let x0 = InsState::new(
            GeodeticPosition::from_degrees(45.0, 10.0, 0.0),
            Vector3::new(0.05, 0.0, 0.0),
            UnitQuaternion::identity(),
        );
        Ekf::new(x0, SMatrix::<f64, 15, 15>::identity() * 1e-2).unwrap()
    }

    fn input(sample: &ImuSample, statistic: f64) -> AidInput<'_> {
        AidInput {
            index: 0,
            t: 0.0,
            sample,
            dt: 0.01,
            stance: true,
            statistic,
            threshold: 1e6,
            stance_start: false,
            stance_end: false,
        }
    }

    #[test]
    fn zupt_noise_follows_the_statistic() {
        let sample = ImuSample::new(0.0, Vector3::zeros(), Vector3::new(0.0, 0.0, -9.81));
        let nis = |c: f64, statistic: f64| {
            let mut aid = ZuptAid::new(Zupt::new(0.01).unwrap())
                .unwrap()
                .with_statistic_noise(c);
            let mut events = Vec::new();
            aid.epoch(&input(&sample, statistic), &mut engine(), &mut events);
            events.iter().find_map(NavEvent::nis).unwrap()
        };
        // Off (c = 0) the statistic is ignored; on, σ² = σ² + c² T enlarges S.
        assert_eq!(nis(0.0, 1e4), nis(0.0, 1.0));
        assert!(nis(1e-3, 1e4) < 0.9 * nis(0.0, 1e4));
        // A non-finite scale is off.
        assert_eq!(nis(f64::NAN, 1e4), nis(0.0, 1e4));
    }

    #[test]
    fn zaru_gate_skips_a_rolling_foot() {
        let sample = ImuSample::new(0.0, Vector3::new(0.01, 0.0, 0.0), Vector3::new(0.0, 0.0, -9.81));
        let zaru = Zaru::all_axes(0.01).unwrap();
        let run = |statistic: f64| {
            let mut aid = ZaruAid::new(zaru).unwrap().with_max_statistic(100.0);
            let mut events = Vec::new();
            aid.epoch(&input(&sample, statistic), &mut engine(), &mut events);
            events.len()
        };
        assert_eq!(run(50.0), 1);
        assert_eq!(run(150.0), 0);
        assert_eq!(run(f64::NAN), 0);
    }
}
