//! ZUPT and ZARU on the 15-state INS: analytic Jacobians against finite differences,
//! and estim-core's EKF with estim-models' low-cost phi-angle model on a still foot —
//! not rotating, rotating about body y, and rotating with a lever arm.
//!
//! # Data
//! A still foot (position fixed, Earth rate neglected as in the low-cost mechanization).
//! The IMU turns about body y at the platform rate Ω (0 or 36 °/s, DESIGN §6), its
//! sensing point at `r^b` from the axis: `C_b^n(t) = C_f^n Exp(Ω t y)`,
//! `ω_ib^b = Ω y`, the sensing point at `p_axis ⊞ C_b^n r^b` with velocity
//! `v^n = C_b^n (ω × r)` and specific force `f^b = ω × (ω × r) − C_n^b g^n` (WGS-84
//! gravity, the mechanization's). Per run the biases are drawn from the prior (random
//! constants), the initial estimate is `x̂₀ = x₀ ⊞ (−δ₀)`, `δ₀ ~ N(0, P₀)`, and each IMU
//! sample gets white noise of σ/√Δt (σ the DESIGN §6 densities, 0.03 °/s/√Hz and
//! 80 µg/√Hz) at 100 Hz; the filter's intervals are consecutive samples. ZUPT and ZARU
//! are applied at every sample (the foot is still throughout), with the sample of the
//! update epoch.

use estim_aiding::{Zaru, ZaruAllAxes, ZaruPerpendicular, Zupt};
use estim_core::consistency::nees_of;
use estim_core::gate::chi2_quantile;
use estim_core::jacobian::{
    check_jacobian, check_measurement_jacobian, check_structure, default_step, numerical_measurement_jacobian,
};
use estim_core::lie::{exp_so3, skew};
use estim_core::{Ekf, Estimator, Manifold, MeasurementModel, ModelError, NoGate, Structure};
use estim_models::error_model::{BiasModel, ImuNoise, PhiAngleModel};
use estim_models::{
    EulerAngles, GeodeticPosition, GravityModel, ImuInterval, ImuRates, InsState, Platform, PlatformRate,
};
use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

type M15 = SMatrix<f64, 15, 15>;
type V15 = SVector<f64, 15>;
type Filter = Ekf<f64, InsState<f64>, 15>;

const DEG: f64 = std::f64::consts::PI / 180.0;
const DT: f64 = 0.01;
/// Gyro angle random walk, rad/s/√Hz (DESIGN §6: 0.03 °/s/√Hz).
const ARW: f64 = 0.03 * DEG;
/// Accelerometer velocity random walk, m/s²/√Hz (DESIGN §6: 80 µg/√Hz).
const VRW: f64 = 80e-6 * 9.80665;
/// The per-sample gyro noise, rad/s: the ZARU's σ_ω.
const SIGMA_W: f64 = ARW / 0.1; // ARW/√Δt, Δt = 0.01 s
/// The platform rate of DESIGN §6, rad/s.
const OMEGA_P: f64 = 36.0 * DEG;

fn model() -> PhiAngleModel<f64> {
    let noise = ImuNoise::isotropic(ARW, VRW, BiasModel::RandomConstant, BiasModel::RandomConstant);
    PhiAngleModel::low_cost(noise).unwrap()
}

/// DESIGN §6 priors: tilt 0.5°, yaw 1°, accelerometer bias 0.05 m/s², gyro bias 0.2 °/s.
fn p0() -> M15 {
    let sd = [
        0.01,
        0.01,
        0.01, // position, m
        0.01,
        0.01,
        0.01, // velocity, m/s
        0.5 * DEG,
        0.5 * DEG,
        1.0 * DEG, // tilt, heading
        0.05,
        0.05,
        0.05, // accelerometer bias, m/s²
        0.2 * DEG,
        0.2 * DEG,
        0.2 * DEG, // gyro bias, rad/s
    ];
    M15::from_diagonal(&V15::from_iterator(sd.iter().map(|s| s * s)))
}

/// A still foot with the IMU turning about body y at `rate` (rad/s), sensing point at
/// `r_b` (m) from the axis.
#[derive(Clone, Copy)]
struct StillFoot {
    rate: f64,
    r_b: Vector3<f64>,
    q_fn: UnitQuaternion<f64>,
    p_axis: GeodeticPosition<f64>,
}

impl StillFoot {
    fn new(rate: f64, r_b: Vector3<f64>) -> Self {
        Self {
            rate,
            r_b,
            // Level foot, heading 30°: the axis (body y at θ = 0) is horizontal.
            q_fn: EulerAngles::from_degrees(0.0, 0.0, 30.0).to_quaternion(),
            p_axis: GeodeticPosition::from_degrees(52.2, 0.1, 30.0),
        }
    }

    fn omega_b(&self) -> Vector3<f64> {
        Vector3::y() * self.rate
    }

    fn q_bn(&self, t: f64) -> UnitQuaternion<f64> {
        self.q_fn * exp_so3(&(self.omega_b() * t))
    }

    fn truth(&self, t: f64, b_a: Vector3<f64>, b_g: Vector3<f64>) -> InsState<f64> {
        let q = self.q_bn(t);
        let mut x = InsState::new(
            self.p_axis.boxplus(&q.transform_vector(&self.r_b)),
            q.transform_vector(&self.omega_b().cross(&self.r_b)),
            q,
        );
        x.b_a = b_a;
        x.b_g = b_g;
        x
    }

    fn perfect(&self, t: f64) -> ImuRates<f64> {
        let w = self.omega_b();
        let g_n = GravityModel::Wgs84.gravity_n(&self.p_axis);
        let f_b = w.cross(&w.cross(&self.r_b)) - self.q_bn(t).inverse_transform_vector(&g_n);
        ImuRates::new(w, f_b)
    }
}

fn normal3(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::from_fn(|_, _| StandardNormal.sample(rng))
}

/// One run's data: truth and noisy samples at t_k = k Δt, k = 0..=steps.
struct Run {
    x_hat0: InsState<f64>,
    truth: Vec<InsState<f64>>,
    samples: Vec<ImuRates<f64>>,
}

fn make_run(foot: &StillFoot, seed: u64, steps: usize) -> Run {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let l0 = p0().cholesky().unwrap().l();
    let delta0 = l0 * V15::from_fn(|_, _| StandardNormal.sample(&mut rng));
    let b_a = delta0.fixed_rows::<3>(InsState::<f64>::BA.start).into_owned();
    let b_g = delta0.fixed_rows::<3>(InsState::<f64>::BG.start).into_owned();
    let x_hat0 = foot.truth(0.0, b_a, b_g).boxplus(&(-delta0));
    let (sg, sa) = (SIGMA_W, VRW / DT.sqrt());
    let mut truth = Vec::with_capacity(steps + 1);
    let mut samples = Vec::with_capacity(steps + 1);
    for k in 0..=steps {
        let t = k as f64 * DT;
        truth.push(foot.truth(t, b_a, b_g));
        let p = foot.perfect(t);
        samples.push(ImuRates::new(
            p.omega_ib_b + b_g + normal3(&mut rng) * sg,
            p.f_ib_b + b_a + normal3(&mut rng) * sa,
        ));
    }
    Run {
        x_hat0,
        truth,
        samples,
    }
}

/// Which stance updates a run applies at every sample.
#[derive(Clone, Copy)]
enum Aid<'a> {
    None,
    Zupt(&'a Zupt<f64>),
    Zaru3(&'a ZaruAllAxes<f64>),
    Zaru2(&'a ZaruPerpendicular<f64>),
}

/// Per epoch after the updates: velocity error (truth − estimate, NED) and the ZUPT
/// innovations (body axes) of the run.
struct Track {
    filter: Filter,
    vel_err_n: Vec<Vector3<f64>>,
    zupt_innovation_b: Vec<Vector3<f64>>,
}

fn apply<const M: usize, H>(ekf: &mut Filter, m: &H, z: &SVector<f64, M>, ctx: &H::Context) -> SVector<f64, M>
where
    H: MeasurementModel<f64, 15, M, State = InsState<f64>, Measurement = SVector<f64, M>>,
{
    let outcome = ekf.update(m, z, ctx, &mut NoGate).unwrap();
    assert!(outcome.applied());
    outcome.innovation
}

fn run_filter(run: &Run, aids: &[Aid]) -> Track {
    let m = model();
    let mut ekf = Ekf::new(run.x_hat0, p0()).unwrap();
    let mut track = Track {
        filter: ekf.clone(),
        vel_err_n: Vec::new(),
        zupt_innovation_b: Vec::new(),
    };
    for k in 0..run.samples.len() - 1 {
        let u = ImuInterval::new(run.samples[k], run.samples[k + 1]);
        ekf.predict(&m, &u, DT).unwrap();
        let gyro = run.samples[k + 1].omega_ib_b;
        for aid in aids {
            match aid {
                Aid::None => {}
                Aid::Zupt(z) => {
                    let c_nb = ekf.state().q_bn.inverse();
                    let nu = apply(&mut ekf, *z, &z.measurement(), &gyro);
                    track.zupt_innovation_b.push(c_nb.transform_vector(&nu));
                }
                Aid::Zaru3(z) => {
                    apply(&mut ekf, *z, &z.measurement(&gyro), &());
                }
                Aid::Zaru2(z) => {
                    apply(&mut ekf, *z, &z.measurement(&gyro), &());
                }
            }
        }
        track.vel_err_n.push(run.truth[k + 1].v_n - ekf.state().v_n);
    }
    track.filter = ekf;
    track
}

fn var(f: &Filter, i: usize) -> f64 {
    f.covariance()[(i, i)]
}

fn err(run: &Run, f: &Filter) -> V15 {
    run.truth[run.truth.len() - 1].boxminus(f.state())
}

const ATT: usize = 6;
const BA: usize = 9;
const BG: usize = 12;

// ---------------------------------------------------------------------------------
// Jacobians
// ---------------------------------------------------------------------------------

fn state() -> impl Strategy<Value = InsState<f64>> {
    (
        (-1.3..1.3f64, -3.1..3.1f64, -100.0..3000.0f64),
        prop::array::uniform3(-3.0..3.0f64),
        prop::array::uniform3(-3.0..3.0f64),
        prop::array::uniform3(-0.5..0.5f64),
        prop::array::uniform3(-0.05..0.05f64),
    )
        .prop_map(|((l, o, h), v, a, ba, bg)| InsState {
            position: GeodeticPosition::new(l, o, h),
            v_n: Vector3::from(v),
            q_bn: exp_so3(&Vector3::from(a)).into(),
            b_a: Vector3::from(ba),
            b_g: Vector3::from(bg),
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Analytic H of the plain and lever-arm ZUPT and of both ZARUs against central
    /// differences of `predict` on the manifold, at random states, gyro samples (a
    /// platform rate about body y up to 10 rad/s plus foot motion) and lever arms.
    #[test]
    fn analytic_jacobians_match_finite_differences(
        x in state(),
        rate in -10.0..10.0f64,
        foot in prop::array::uniform3(-5.0..5.0f64),
        r in prop::array::uniform3(-0.05..0.05f64),
    ) {
        let gyro = Vector3::y() * rate + Vector3::from(foot);
        let platform = Platform::new(Vector3::y(), PlatformRate::Unknown).unwrap()
            .with_lever_arm(Vector3::from(r)).unwrap();
        let plain = Zupt::<f64>::default();
        let lever = plain.with_platform(&platform);
        for m in [plain, lever] {
            let check = check_measurement_jacobian(&m, &x, &gyro).unwrap();
            prop_assert!(check.is_ok(), "{}", check.unwrap_err());
        }
        let zaru3 = ZaruAllAxes::all_axes(SIGMA_W).unwrap();
        let check = check_measurement_jacobian(&zaru3, &x, &()).unwrap();
        prop_assert!(check.is_ok(), "{}", check.unwrap_err());
        let zaru2 = ZaruPerpendicular::perpendicular(&platform, SIGMA_W).unwrap();
        let check = check_measurement_jacobian(&zaru2, &x, &()).unwrap();
        prop_assert!(check.is_ok(), "{}", check.unwrap_err());

        // The check can fail: where the sensing point moves, the plain ZUPT's H (no φ,
        // δb_g blocks) is not the derivative of the lever-arm prediction, and neither is
        // the lever-arm H with the sign of its φ block flipped.
        let u = x.c_bn() * (gyro - x.b_g).cross(&Vector3::from(r));
        if u.norm() > 1e-3 {
            let step = default_step::<f64>();
            let numerical = numerical_measurement_jacobian(&lever, &x, &gyro, step).unwrap();
            prop_assert!(check_jacobian(&plain.jacobian(&x, &gyro).unwrap(), &numerical, step).is_err());
            let mut flipped = lever.jacobian(&x, &gyro).unwrap();
            flipped.fixed_view_mut::<3, 3>(0, ATT).copy_from(&(-skew(&u)));
            prop_assert!(check_jacobian(&flipped, &numerical, step).is_err());
        }
    }
}

#[test]
fn jacobian_blocks_have_the_documented_structure() {
    let x = InsState {
        b_g: Vector3::new(1e-3, -2e-3, 3e-3),
        ..InsState::new(
            GeodeticPosition::from_degrees(52.0, 0.0, 0.0),
            Vector3::new(0.1, 0.2, 0.3),
            EulerAngles::from_degrees(10.0, -20.0, 30.0).to_quaternion(),
        )
    };
    let gyro = Vector3::new(0.1, OMEGA_P, -0.2);
    let plain = Zupt::<f64>::default().jacobian(&x, &gyro).unwrap();
    let mut expected = SMatrix::<f64, 3, 15>::zeros();
    expected
        .fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&Matrix3::identity());
    assert_eq!(plain, expected);
    // ZARU: H = [0 0 0 0 S]; the perpendicular ZARU has a zero column for b_gy.
    let zaru2 = ZaruPerpendicular::perpendicular(&Platform::default(), SIGMA_W).unwrap();
    let h2 = zaru2.jacobian(&x, &()).unwrap();
    assert_eq!(h2.columns(0, BG).amax(), 0.0);
    assert_eq!(h2.column(BG + 1).amax(), 0.0);
    assert_eq!(h2.fixed_view::<2, 3>(0, BG), *zaru2.selection());
    let zaru1 = Zaru::with_selection(nalgebra::Matrix1x3::new(0.0, 0.0, 1.0), SIGMA_W).unwrap();
    assert_eq!(zaru1.jacobian(&x, &()).unwrap()[(0, BG + 2)], 1.0);
}

/// A model that declares a structure its Jacobian does not have: the negative control
/// of the structure checks below.
struct Declared<'a, H>(&'a H, Structure<3>);

impl<H: MeasurementModel<f64, 15, 3>> MeasurementModel<f64, 15, 3> for Declared<'_, H> {
    type State = H::State;
    type Measurement = H::Measurement;
    type Context = H::Context;
    fn predict(&self, x: &H::State, ctx: &H::Context) -> Result<H::Measurement, ModelError> {
        self.0.predict(x, ctx)
    }
    fn noise(&self, x: &H::State, ctx: &H::Context) -> Result<Matrix3<f64>, ModelError> {
        self.0.noise(x, ctx)
    }
    fn jacobian(&self, x: &H::State, ctx: &H::Context) -> Result<SMatrix<f64, 3, 15>, ModelError> {
        self.0.jacobian(x, ctx)
    }
    fn structure(&self) -> Structure<3> {
        self.1
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Every structure the ZUPT and ZARU declare holds at random states and gyro
    /// samples ([`check_structure`]: unit rows and linearity for a selection, zeros
    /// outside a column block): plain ZUPT, and one with a zero lever arm, the δv
    /// selection 3..6; lever-arm ZUPT the columns δv..δb_g (3..15); ZARU on all axes, and perpendicular to body y (rows
    /// body x and z), selections of δb_g; perpendicular to a general axis (rows not
    /// unit rows), the δb_g column block. Declaring the lever-arm ZUPT a δv selection,
    /// or the plain ZUPT the δp block, is caught.
    #[test]
    fn declared_structures_hold(
        x in state(),
        rate in -10.0..10.0f64,
        foot in prop::array::uniform3(-5.0..5.0f64),
        r in prop::array::uniform3(-0.05..0.05f64),
        axis in prop::array::uniform3(-1.0..1.0f64).prop_filter("a tilted axis", |a| {
            let a = Vector3::from(*a);
            a.norm() > 0.1 && a.normalize().amax() < 0.99
        }),
    ) {
        let gyro = Vector3::y() * rate + Vector3::from(foot);
        let r = Vector3::from(r);
        let plain = Zupt::<f64>::default();
        let lever = plain.with_lever_arm(r).unwrap();
        let zero_arm = plain.with_lever_arm(Vector3::zeros()).unwrap();
        prop_assert_eq!(plain.structure(), Structure::Selection([3, 4, 5]));
        prop_assert_eq!(lever.structure(), Structure::Columns { start: 3, width: 12 });
        prop_assert_eq!(zero_arm.structure(), Structure::Selection([3, 4, 5]));
        for m in [plain, lever, zero_arm] {
            let check = check_structure(&m, &x, &gyro).unwrap();
            prop_assert!(check.is_ok(), "{}", check.unwrap_err());
        }

        let zaru3 = ZaruAllAxes::all_axes(SIGMA_W).unwrap();
        prop_assert_eq!(zaru3.structure(), Structure::Selection([BG, BG + 1, BG + 2]));
        let check = check_structure(&zaru3, &x, &()).unwrap();
        prop_assert!(check.is_ok(), "{}", check.unwrap_err());
        let about_y = ZaruPerpendicular::perpendicular(&Platform::default(), SIGMA_W).unwrap();
        prop_assert_eq!(about_y.structure(), Structure::Selection([BG, BG + 2]));
        let check = check_structure(&about_y, &x, &()).unwrap();
        prop_assert!(check.is_ok(), "{}", check.unwrap_err());
        let tilted = Platform::new(Vector3::from(axis), PlatformRate::Unknown).unwrap();
        let general = ZaruPerpendicular::perpendicular(&tilted, SIGMA_W).unwrap();
        prop_assert_eq!(general.structure(), Structure::Columns { start: BG, width: 3 });
        let check = check_structure(&general, &x, &()).unwrap();
        prop_assert!(check.is_ok(), "{}", check.unwrap_err());

        // Negative controls: wrong declarations fail the same check.
        if (x.c_bn() * (gyro - x.b_g).cross(&r)).norm() > 1e-3 && r.norm() > 1e-3 {
            let wrong = Declared(&lever, Structure::Selection([3, 4, 5]));
            prop_assert!(check_structure(&wrong, &x, &gyro).unwrap().is_err());
        }
        let wrong = Declared(&plain, Structure::Columns { start: 0, width: 3 });
        prop_assert!(check_structure(&wrong, &x, &gyro).unwrap().is_err());
    }
}

// ---------------------------------------------------------------------------------
// The lever arm: which ZUPT the truth satisfies
// ---------------------------------------------------------------------------------

/// 10 mm from the axis at 36 °/s: the plain ZUPT's measurement equation is off by
/// Ω|r_⊥| = 6.3 mm/s at the true state at every instant; the lever-arm ZUPT's holds
/// exactly (with the true bias in the state and a noise-free gyro); with the lever arm
/// reversed (r from the sensing point to the axis) it is off by twice that.
#[test]
fn the_truth_satisfies_the_lever_arm_zupt_not_the_plain_one() {
    // A lever arm with an axial component, which does not move the sensing point.
    let r_b = Vector3::new(0.01, 0.02, 0.0);
    let foot = StillFoot::new(OMEGA_P, r_b);
    let b_g = Vector3::new(2e-3, -1e-3, 3e-3);
    let platform = Platform::default().with_lever_arm(r_b).unwrap();
    let reversed = Platform::default().with_lever_arm(-r_b).unwrap();
    let speed = OMEGA_P * 0.01; // Ω |r_⊥|
    assert!((speed - 6.28e-3).abs() < 1e-5);
    for k in 0..50 {
        let t = 0.37 * k as f64;
        let x = foot.truth(t, Vector3::zeros(), b_g);
        let gyro = foot.perfect(t).omega_ib_b + b_g;
        let plain = Zupt::<f64>::default();
        let lever = plain.with_platform(&platform);
        let wrong = plain.with_platform(&reversed);
        let residual = |m: &Zupt<f64>| (m.measurement() - m.predict(&x, &gyro).unwrap()).norm();
        assert!((residual(&plain) - speed).abs() < 1e-12, "{}", residual(&plain));
        assert!(residual(&lever) < 1e-15, "{}", residual(&lever));
        assert!((residual(&wrong) - 2.0 * speed).abs() < 1e-12);
    }
}

// ---------------------------------------------------------------------------------
// Filters on a still foot
// ---------------------------------------------------------------------------------

/// NEES of the 3-state block starting at `i`.
fn block_nees(e: &V15, p: &M15, i: usize) -> f64 {
    let pb = p.fixed_view::<3, 3>(i, i).into_owned();
    let eb = e.fixed_rows::<3>(i).into_owned();
    eb.dot(&pb.cholesky().unwrap().solve(&eb))
}

fn final_nees(run: &Run, f: &Filter) -> f64 {
    nees_of(&run.truth[run.truth.len() - 1], f.belief()).unwrap()
}

const SEEDS: u64 = 4;
const STEPS: usize = 1000; // 10 s at 100 Hz

/// ZUPT at every sample of a still, level, non-rotating IMU (the paper's eqs. 7–13):
/// the velocity error stays below the ZUPT's σ (without the ZUPT it grows past 0.1 m/s);
/// the tilt variance drops to the limit set by the horizontal accelerometer bias, which
/// a still IMU cannot tell from tilt, `σ_φ² σ_b² / (g² σ_φ² + σ_b²)`; the heading variance
/// grows with the unobservable z-gyro bias, `σ_ψ² + (σ_bg t)²`; the filter is consistent.
#[test]
fn zupt_on_a_stationary_imu_bounds_velocity_and_observes_tilt() {
    let foot = StillFoot::new(0.0, Vector3::zeros());
    let zupt = Zupt::default();
    let p = p0();
    let g = GravityModel::Wgs84.gravity_n(&foot.p_axis).norm();
    let tilt_limit = p[(BA, BA)] / (g * g * p[(ATT, ATT)] + p[(BA, BA)]);
    let heading_growth = 1.0 + p[(BG + 2, BG + 2)] * (STEPS as f64 * DT).powi(2) / p[(ATT + 2, ATT + 2)];
    let bound = chi2_quantile(0.999, 15).unwrap();
    for seed in 0..SEEDS {
        let run = make_run(&foot, 10 + seed, STEPS);
        let t = run_filter(&run, &[Aid::Zupt(&zupt)]);
        let f = &t.filter;
        let max_v = t.vel_err_n.iter().skip(10).map(|e| e.amax()).fold(0.0, f64::max);
        assert!(max_v < zupt.sigma(), "seed {seed}: max |δv| {max_v}");
        let free = run_filter(&run, &[Aid::None]);
        let max_free = free.vel_err_n.iter().map(|e| e.norm()).fold(0.0, f64::max);
        assert!(max_free > 0.1, "seed {seed}: free-inertial |δv| only {max_free}");

        for i in [ATT, ATT + 1] {
            let ratio = var(f, i) / p[(i, i)];
            assert!(
                (ratio / tilt_limit - 1.0).abs() < 0.1,
                "seed {seed}: tilt variance ratio {ratio} vs {tilt_limit}"
            );
        }
        let heading = var(f, ATT + 2) / p[(ATT + 2, ATT + 2)];
        assert!(
            (heading / heading_growth - 1.0).abs() < 0.05,
            "seed {seed}: heading variance ratio {heading} vs {heading_growth}"
        );
        let nees = final_nees(&run, f);
        assert!(nees < bound, "seed {seed}: NEES {nees}");
    }
}

/// A still, non-rotating IMU: the ZUPT alone observes the x and y gyro biases (they tilt
/// the IMU) but not z (it turns the heading); adding the 3-axis ZARU brings all three
/// variances down by more than a hundredfold, consistently.
#[test]
fn zupt_and_zaru_observe_all_gyro_biases_on_a_non_rotating_imu() {
    let foot = StillFoot::new(0.0, Vector3::zeros());
    let zupt = Zupt::default();
    let zaru = ZaruAllAxes::all_axes(SIGMA_W).unwrap();
    let p = p0();
    let bound3 = chi2_quantile(0.999, 3).unwrap();
    let bound = chi2_quantile(0.999, 15).unwrap();
    for seed in 0..SEEDS {
        let run = make_run(&foot, 20 + seed, STEPS);
        let only = run_filter(&run, &[Aid::Zupt(&zupt)]).filter;
        let ratio = |f: &Filter, i: usize| var(f, BG + i) / p[(BG + i, BG + i)];
        assert!(ratio(&only, 0) < 0.01 && ratio(&only, 1) < 0.01, "seed {seed}");
        assert!(
            ratio(&only, 2) > 0.9,
            "seed {seed}: z-gyro bias {}",
            ratio(&only, 2)
        );

        let both = run_filter(&run, &[Aid::Zupt(&zupt), Aid::Zaru3(&zaru)]).filter;
        for i in 0..3 {
            assert!(
                ratio(&both, i) < 0.01,
                "seed {seed}: axis {i}: {}",
                ratio(&both, i)
            );
        }
        let e = err(&run, &both);
        let nees_bg = block_nees(&e, both.covariance(), BG);
        assert!(nees_bg < bound3, "seed {seed}: gyro-bias NEES {nees_bg}");
        let nees = final_nees(&run, &both);
        assert!(nees < bound, "seed {seed}: NEES {nees}");
    }
}

/// A still IMU turning about body y at 36 °/s. The ZARU on body x and z leaves the
/// y-gyro-bias variance exactly at its prior (H has a zero column there) and is
/// consistent; with the ZUPT, b_gy is then observed through the tilt it drives (the
/// axis is horizontal) and the whole state is consistent. The 3-axis ZARU — the wrong
/// model on a rotating IMU — reads the platform rate as bias and drives b̂_gy toward Ω,
/// hundreds of standard deviations from the truth.
#[test]
fn rotating_imu_perpendicular_zaru_is_consistent_and_full_zaru_is_not() {
    let foot = StillFoot::new(OMEGA_P, Vector3::zeros());
    let zupt = Zupt::default();
    let platform = Platform::default();
    let zaru2 = ZaruPerpendicular::perpendicular(&platform, SIGMA_W).unwrap();
    let zaru3 = ZaruAllAxes::all_axes(SIGMA_W).unwrap();
    let p = p0();
    let bound3 = chi2_quantile(0.999, 3).unwrap();
    let bound = chi2_quantile(0.999, 15).unwrap();
    for seed in 0..SEEDS {
        let run = make_run(&foot, 30 + seed, STEPS);
        let b_gy = run.truth[0].b_g[1];

        let only = run_filter(&run, &[Aid::Zaru2(&zaru2)]).filter;
        assert!(
            (var(&only, BG + 1) / p[(BG + 1, BG + 1)] - 1.0).abs() < 1e-12,
            "seed {seed}: b_gy variance changed by the ZARU"
        );
        assert_eq!(only.state().b_g[1], 0.0, "seed {seed}: b̂_gy moved");
        for i in [BG, BG + 2] {
            assert!(var(&only, i) / p[(i, i)] < 0.01, "seed {seed}");
        }
        let nees_bg = block_nees(&err(&run, &only), only.covariance(), BG);
        assert!(nees_bg < bound3, "seed {seed}: gyro-bias NEES {nees_bg}");

        let right = run_filter(&run, &[Aid::Zupt(&zupt), Aid::Zaru2(&zaru2)]).filter;
        for i in BG..15 {
            assert!(var(&right, i) / p[(i, i)] < 0.01, "seed {seed}: state {i}");
        }
        let nees = final_nees(&run, &right);
        assert!(nees < bound, "seed {seed}: NEES {nees}");

        let wrong = run_filter(&run, &[Aid::Zupt(&zupt), Aid::Zaru3(&zaru3)]).filter;
        let pulled = (wrong.state().b_g[1] - b_gy) / OMEGA_P;
        assert!(
            pulled > 0.5,
            "seed {seed}: b̂_gy moved only {pulled} Ω toward the platform rate"
        );
        let nees = final_nees(&run, &wrong);
        assert!(nees > 100.0 * bound, "seed {seed}: NEES {nees}");
    }
}

/// 10 mm lever arm (body x) at 36 °/s about body y, still foot, ZUPT and the x/z ZARU at
/// every sample. The plain ZUPT holds the IMU still while it moves at `C(ω × r)`: the
/// velocity error is that motion, constant in the body frame (`ω × r = −Ω r z`, 6.3 mm/s,
/// several σ), and the centripetal acceleration `ω × (ω × r) = −Ω² r x` is taken for
/// an x-accelerometer bias. Its innovations do not show it (the filter absorbs the
/// error). The lever-arm ZUPT: velocity error well below Ωr, mean innovation ≈ 0, no
/// fake bias, consistent.
#[test]
fn lever_arm_zupt_is_unbiased_where_the_plain_zupt_is_not() {
    let r_b = Vector3::new(0.01, 0.0, 0.0);
    let foot = StillFoot::new(OMEGA_P, r_b);
    let platform = Platform::default().with_lever_arm(r_b).unwrap();
    let plain = Zupt::default();
    let zaru2 = ZaruPerpendicular::perpendicular(&platform, SIGMA_W).unwrap();
    let speed = OMEGA_P * r_b.norm();
    let v_b = foot.omega_b().cross(&r_b); // (0, 0, −Ωr)
    let centripetal = OMEGA_P * OMEGA_P * r_b.norm();
    let skip = 100; // the first second
    for seed in 0..SEEDS {
        let run = make_run(&foot, 40 + seed, STEPS);
        let lever = plain.with_platform(&platform);
        let mut stats = Vec::new();
        for z in [&plain, &lever] {
            let t = run_filter(&run, &[Aid::Zupt(z), Aid::Zaru2(&zaru2)]);
            let n = (t.vel_err_n.len() - skip) as f64;
            let rms = (t
                .vel_err_n
                .iter()
                .skip(skip)
                .map(|e| e.norm_squared())
                .sum::<f64>()
                / n)
                .sqrt();
            let mean_err_b = t
                .vel_err_n
                .iter()
                .zip(&run.truth[1..])
                .skip(skip)
                .map(|(e, x)| x.q_bn.inverse_transform_vector(e))
                .sum::<Vector3<f64>>()
                / n;
            let mean_nu_b = t.zupt_innovation_b.iter().skip(skip).sum::<Vector3<f64>>() / n;
            let e = err(&run, &t.filter);
            let sd_ba = var(&t.filter, BA).sqrt();
            let nees = final_nees(&run, &t.filter);
            println!(
                "seed {seed} lever arm {}: rms δv {rms:.2e}, mean δv_b {:.2?} mm/s, mean ν_b {:.2?} mm/s, \
                 δb_ax {:.2e} ({:.1} σ), NEES {nees:.1}",
                z.lever_arm_b().is_some(),
                (mean_err_b * 1e3).as_slice(),
                (mean_nu_b * 1e3).as_slice(),
                e[BA],
                e[BA] / sd_ba,
            );
            stats.push((rms, mean_err_b, mean_nu_b, e[BA], sd_ba, nees));
        }
        let bound = chi2_quantile(0.999, 15).unwrap();
        let (rms, mean_err_plain, mean_nu, d_ba, sd_ba, nees) = stats[0];
        assert!(
            (0.8..1.25).contains(&(rms / speed)),
            "seed {seed}: plain rms δv {rms}"
        );
        assert!(
            (mean_err_plain - v_b).norm() < 0.1 * speed,
            "seed {seed}: plain mean δv_b {mean_err_plain}"
        );
        assert!(
            mean_nu.norm() < 0.1 * speed,
            "seed {seed}: plain mean ν {mean_nu}"
        );
        assert!(
            (d_ba / centripetal - 1.0).abs() < 0.3 && d_ba > 5.0 * sd_ba,
            "seed {seed}: plain δb_ax {d_ba} vs Ω²r {centripetal}"
        );
        assert!(nees > bound, "seed {seed}: plain NEES {nees}");

        let (rms, mean_err_lever, mean_nu, d_ba, sd_ba, nees) = stats[1];
        assert!(rms < 0.3 * speed, "seed {seed}: lever-arm rms δv {rms}");
        assert!(
            mean_err_lever.norm() < 0.1 * speed,
            "seed {seed}: lever-arm mean δv_b {mean_err_lever}"
        );
        assert!(
            mean_nu.norm() < 0.1 * speed,
            "seed {seed}: lever-arm mean ν {mean_nu}"
        );
        assert!(
            d_ba.abs() < 3.0 * sd_ba,
            "seed {seed}: lever-arm δb_ax {d_ba} ({sd_ba})"
        );
        assert!(nees < bound, "seed {seed}: lever-arm NEES {nees}");
        // Same data, same noise: the two velocity errors differ by the lever-arm motion.
        let gap = mean_err_plain - mean_err_lever - v_b;
        assert!(gap.norm() < 0.05 * speed, "seed {seed}: {gap}");
    }
}
