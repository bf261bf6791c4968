//! The named criterion benchmarks of the 15-state pedestrian INS (issue 11), whose IDs
//! stay fixed so that results compare over time:
//!
//! | ID | what one iteration is |
//! | --- | --- |
//! | `ins15/predict` | one IMU sample through [`Ekf::predict`] with the navigator's observer `()`: mechanization and the low-cost model's fused step (the state and `Φ P Φᵀ + Q_d` in one call, from the blocks of Φ with Q_c folded in; the navigator's default second-order discretisation, [`NavigatorConfig::default`]'s noise), checks |
//! | `ins15/zupt_update` | one ZUPT ([`Zupt`], the navigator's model, declared selection) through [`Ekf::update`] with a χ² gate, Joseph form, reset |
//! | `ins15/heading_update` | one absolute heading fix ([`HeadingFix`], 1-D, column block on φ) |
//! | `ukf/ins15_step` | [`Ukf`] predict + ZUPT |
//! | `iekf/ins15_zupt_update` | the iterated EKF (≤ 5 Gauss–Newton steps) on the ZUPT |
//! | `dense/ins15_predict` | the generic dense path of the same predict: F and Q_c written as 15×15 matrices, [`discretise`] with dense products, dense `Φ P Φᵀ + Q_d` — the "before" of the structured pair |
//! | `pipeline/paper_trial` (`benches/pipeline.rs`) | the simulated paper protocol (20 laps, ≈ 1290 s at 100 Hz, gx3-25 errors, 36 °/s rotation for 10 laps) through the navigator with its committed setup ([`setups::rotating_gx3_25`]: detector, ZUPT, ZARU), simulation excluded |
//! | `pipeline/openshoe` (`benches/pipeline.rs`) | the real 820 Hz OpenShoe log through the navigator at OpenShoe's settings (skipped with a message when `../shared/data` is absent) |
//! | `pipeline/{paper_trial,openshoe}_stream` (`benches/pipeline.rs`) | the same walks streamed through `push_into` into one reused epoch, without building the trajectory |
//!
//! The pipelines report `Throughput::Elements(samples)`, so criterion prints IMU
//! samples per second.
//!
//! Scenario of the per-operation benches: stance at 52° N, rotating about body y at
//! 36 °/s, 100 Hz; P is the covariance after 1 s of predicts and ZUPTs from the
//! navigator's P0, so it is dense and correlated as in use. Each operation runs on one
//! engine kept hot in cache, as in a navigator's loop, its belief restored to the scene's
//! every 64 calls (`hot`).
//!
//! Run (the integrator's quiet-machine figures):
//! `cargo bench --bench ins15 -- --warm-up-time 1 --measurement-time 3` and
//! `cargo bench --bench pipeline`; a quick look: `cargo bench --bench ins15 -- --quick`.

use std::hint::black_box;
use std::time::Duration;

mod support;

use criterion::{criterion_group, criterion_main, Bencher, Criterion};
use estim_aiding::aids::HeadingFix;
use estim_aiding::navigator::NavigatorConfig;
use estim_aiding::zupt::Zupt;
use estim_core::{
    ChiSquareGate, CovarianceForm, Discrete, Ekf, EkfConfig, Estimator, ModelError, ProcessModel, Ukf,
};
use estim_models::error_model::{
    dense_covariance_step, discretise, low_cost_covariance_step, structured_covariance_step, PhiAngleModel,
};
use estim_models::{EulerAngles, GeodeticPosition, ImuInterval, ImuRates, InsState};
use nalgebra::{SMatrix, Vector1, Vector3};
use support::Clock;

type M15 = SMatrix<f64, 15, 15>;

/// IMU interval, s (100 Hz).
const DT: f64 = 0.01;
const DEG: f64 = std::f64::consts::PI / 180.0;
/// Platform rotation rate about body y, rad/s.
const OMEGA_R: f64 = 36.0 * DEG;

/// The generic dense path of the low-cost model: F and Q_c written into 15×15
/// matrices, [`discretise`] (dense `I + FΔt + ½F²Δt²` and `½(Φ Q_c Φᵀ + Q_c)Δt`), and
/// no declared covariance step (the engine's dense `Φ P Φᵀ + Q_d`).
struct DenseReference<'a>(&'a PhiAngleModel<f64>);

impl ProcessModel<f64, 15> for DenseReference<'_> {
    type State = InsState<f64>;
    type Input = ImuInterval<f64>;

    fn propagate(
        &self,
        x: &InsState<f64>,
        u: &ImuInterval<f64>,
        dt: f64,
    ) -> Result<InsState<f64>, ModelError> {
        self.0.propagate(x, u, dt)
    }

    fn discretise(
        &self,
        x: &InsState<f64>,
        u: &ImuInterval<f64>,
        dt: f64,
    ) -> Result<Discrete<f64, 15>, ModelError> {
        let (f, q_c) = self.0.continuous(x, u, dt)?;
        let (phi, q_d) = discretise::<f64, 15, 30>(self.0.discretisation(), &f, &q_c, dt)?;
        Ok(Discrete::analytic(phi, q_d))
    }
}

/// Everything the per-operation benches share.
struct Scene {
    model: PhiAngleModel<f64>,
    x: InsState<f64>,
    imu: ImuInterval<f64>,
    gyro: Vector3<f64>,
    p: M15,
    zupt: Zupt<f64>,
}

/// The IMU interval of a stance step rotating about body y at `OMEGA_R`.
fn stance_interval(q_bn: &nalgebra::UnitQuaternion<f64>) -> ImuInterval<f64> {
    let g_n = Vector3::new(0.0, 0.0, 9.81);
    let omega = Vector3::new(0.0, OMEGA_R, 0.0);
    let q_end = q_bn * nalgebra::UnitQuaternion::from_scaled_axis(omega * DT);
    ImuInterval::new(
        ImuRates::new(omega, q_bn.inverse_transform_vector(&-g_n)),
        ImuRates::new(omega, q_end.inverse_transform_vector(&-g_n)),
    )
}

/// One operation on an engine kept hot in cache, as in the navigator's loop. The belief
/// is restored every 64 calls (inside the timing: 1/64 of a 2 kB copy per call) so that
/// every call starts within 63 steps of the scene's belief.
fn hot<E, R>(b: &mut Bencher<'_, Clock>, engine: &E, mut op: impl FnMut(&mut E) -> R)
where
    E: Estimator<f64, 15> + Clone,
{
    let mut e = engine.clone();
    let mut k = 0u32;
    b.iter(|| {
        k += 1;
        if k == 64 {
            k = 0;
            e.set_belief(engine.belief().clone());
        }
        op(&mut e)
    });
}

fn gate() -> ChiSquareGate {
    ChiSquareGate::new(0.9999, usize::MAX).expect("valid gate")
}

fn scene() -> Scene {
    let config = NavigatorConfig::default();
    let model = PhiAngleModel::low_cost(config.noise).expect("valid noise model");
    let mut x = InsState::new(
        GeodeticPosition::from_degrees(52.0, -1.2, 80.0),
        Vector3::new(0.03, -0.02, 0.01),
        EulerAngles::new(2.0 * DEG, -3.0 * DEG, 40.0 * DEG).to_quaternion(),
    );
    x.b_a = Vector3::new(0.02, -0.01, 0.03);
    x.b_g = Vector3::new(0.1, -0.05, 0.08) * DEG;
    let zupt = Zupt::new(config.zupt_sigma).expect("valid σ");
    let gyro = Vector3::new(0.0, OMEGA_R, 0.0);
    let mut ekf = Ekf::new(x, config.initial.covariance()).expect("valid initial belief");
    let mut g = gate();
    for _ in 0..100 {
        let imu = stance_interval(&ekf.state().q_bn);
        ekf.predict(&model, &imu, DT).expect("predict");
        ekf.update(&zupt, &Vector3::zeros(), &gyro, &mut g).expect("ZUPT");
    }
    Scene {
        model,
        x,
        imu: stance_interval(&x.q_bn),
        gyro,
        p: *ekf.covariance(),
        zupt,
    }
}

fn per_operation(c: &mut Criterion<Clock>, s: &Scene) {
    let ekf = Ekf::new(s.x, s.p).expect("valid belief");
    let z = Vector3::zeros();
    let mut g = c.benchmark_group("ins15");
    g.bench_function("predict", |b| {
        hot(b, &ekf, |e| e.predict(&s.model, black_box(&s.imu), DT))
    });
    g.bench_function("zupt_update", |b| {
        let mut gate = gate();
        hot(b, &ekf, |e| e.update(&s.zupt, black_box(&z), &s.gyro, &mut gate))
    });
    let yaw = s.x.euler().yaw + 0.5 * DEG;
    g.bench_function("heading_update", |b| {
        let mut gate = gate();
        hot(b, &ekf, |e| {
            e.update(
                &HeadingFix,
                black_box(&Vector1::new(yaw)),
                &(2.0 * DEG),
                &mut gate,
            )
        })
    });
    g.finish();

    // The parts of `ins15/predict` and the ZUPT under the engine's cheaper options, for
    // the profile (not stable IDs).
    let mut g = c.benchmark_group("ins15_parts");
    g.bench_function("mechanization", |b| {
        b.iter(|| s.model.propagate(black_box(&s.x), black_box(&s.imu), DT))
    });
    g.bench_function("phi_qd", |b| {
        b.iter(|| s.model.discrete(black_box(&s.x), black_box(&s.imu), DT))
    });
    // The ZUPT under the engine's cheaper options (what the Joseph form and the reset
    // cost): the standard form `(I − K H) P`, and without the reset Jacobian.
    for (name, form, reset) in [
        ("zupt_update/standard", CovarianceForm::Standard, true),
        ("zupt_update/joseph_no_reset", CovarianceForm::Joseph, false),
        ("zupt_update/standard_no_reset", CovarianceForm::Standard, false),
    ] {
        let config = EkfConfig {
            covariance_form: form,
            reset,
            ..EkfConfig::default()
        };
        let ekf = Ekf::with_config(s.x, s.p, config).expect("valid config");
        let z = Vector3::zeros();
        g.bench_function(name, |b| {
            let mut gate = gate();
            hot(b, &ekf, |e| e.update(&s.zupt, black_box(&z), &s.gyro, &mut gate))
        });
    }
    let (phi, q_d) = s.model.discrete(&s.x, &s.imu, DT).expect("discretise");
    g.bench_function("covariance_step/low_cost", |b| {
        b.iter(|| low_cost_covariance_step(black_box(&s.p), black_box(&phi), black_box(&q_d)))
    });
    g.bench_function("covariance_step/partitioned", |b| {
        b.iter(|| structured_covariance_step(black_box(&s.p), black_box(&phi), black_box(&q_d)))
    });
    g.finish();

    let mut g = c.benchmark_group("ukf");
    let ukf = Ukf::new(s.x, s.p).expect("valid belief");
    g.bench_function("ins15_step", |b| {
        let mut gate = gate();
        hot(b, &ukf, |e| {
            e.predict(&s.model, black_box(&s.imu), DT)?;
            e.update(&s.zupt, black_box(&z), &s.gyro, &mut gate)
        })
    });
    g.finish();

    let mut g = c.benchmark_group("iekf");
    let iekf = Ekf::with_config(s.x, s.p, EkfConfig::iterated(5, 1e-10)).expect("valid config");
    g.bench_function("ins15_zupt_update", |b| {
        let mut gate = gate();
        hot(b, &iekf, |e| e.update(&s.zupt, black_box(&z), &s.gyro, &mut gate))
    });
    g.finish();

    let mut g = c.benchmark_group("dense");
    let dense = DenseReference(&s.model);
    // The pair is only a before/after if both compute the same thing.
    let (mut a, mut d) = (ekf.clone(), ekf.clone());
    a.predict(&s.model, &s.imu, DT).expect("predict");
    d.predict(&dense, &s.imu, DT).expect("predict");
    let scale = d.covariance().amax();
    assert!(
        (a.covariance() - d.covariance()).amax() <= 1e-12 * scale,
        "structured and dense predicts differ"
    );
    g.bench_function("ins15_predict", |b| {
        hot(b, &ekf, |e| e.predict(&dense, black_box(&s.imu), DT))
    });
    // The dense covariance product alone, for the flop-rate figure.
    let (phi, q_d) = s.model.discrete(&s.x, &s.imu, DT).expect("discretise");
    g.bench_function("ins15_covariance_step", |b| {
        b.iter(|| dense_covariance_step(black_box(&s.p), black_box(&phi), black_box(&q_d)))
    });
    g.finish();
}

fn benches(c: &mut Criterion<Clock>) {
    let s = scene();
    per_operation(c, &s);
}

criterion_group! {
    name = ins15;
    config = Criterion::default().with_measurement(Clock::from_env())
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = benches
}
criterion_main!(ins15);
