//! A quick table of the per-sample kernels for profiling on a shared machine: each
//! kernel runs in a loop of ~20 ms, repeated 15 times, and the table shows the
//! minimum and the median per call over the repeats, in thread CPU time (which does
//! not count the time the thread waits for a core; minima are robust to other jobs).
//! Not a replacement for the criterion benches (`ins15`, `pipeline`, `backend`), whose
//! IDs are the stable ones; this is the fast loop for working on a kernel.
//!
//! Run: `cargo bench --bench kernels` (optionally a substring filter as argument).

use std::hint::black_box;

use estim_aiding::navigator::NavigatorConfig;
use estim_aiding::zupt::Zupt;
use estim_core::{ChiSquareGate, Ekf, Estimator, ProcessModel};
use estim_models::error_model::{
    dense_covariance_step, discretise, low_cost_covariance_step, structured_covariance_step, PhiAngleModel,
};
use estim_models::{EulerAngles, GeodeticPosition, ImuInterval, ImuRates, InsState};
use nalgebra::Vector3;

fn thread_ns() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid, writable timespec and a valid clock id.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 * 1e9 + ts.tv_nsec as f64
}

/// A kernel to time.
type Kernel<'a> = (&'static str, Box<dyn FnMut() + 'a>);

/// Time every kernel (min and median ns per call over 25 repeats of ~10 ms),
/// interleaved: repeat k of every kernel runs before repeat k + 1 of any, so that a
/// change in the machine's load hits them all alike.
fn time_all(kernels: &mut [Kernel<'_>]) -> Vec<(f64, f64)> {
    let calls: Vec<u64> = kernels
        .iter_mut()
        .map(|(_, f)| {
            let t0 = thread_ns();
            let mut n = 0u64;
            while thread_ns() - t0 < 1e7 {
                for _ in 0..16 {
                    f();
                }
                n += 16;
            }
            n
        })
        .collect();
    let mut per = vec![Vec::new(); kernels.len()];
    for _ in 0..25 {
        for ((_, f), (n, out)) in kernels.iter_mut().zip(calls.iter().zip(per.iter_mut())) {
            let t = thread_ns();
            for _ in 0..*n {
                f();
            }
            out.push((thread_ns() - t) / *n as f64);
        }
    }
    per.into_iter()
        .map(|mut v| {
            v.sort_by(f64::total_cmp);
            (v[0], v[v.len() / 2])
        })
        .collect()
}

fn main() {
    let filter: Option<String> = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let run = |name: &str| filter.as_deref().is_none_or(|f| name.contains(f));
    let config = NavigatorConfig::default();
    let model = PhiAngleModel::low_cost(config.noise).expect("noise");
    let deg = std::f64::consts::PI / 180.0;
    let mut x = InsState::new(
        GeodeticPosition::from_degrees(52.0, -1.2, 80.0),
        Vector3::new(0.03, -0.02, 0.01),
        EulerAngles::new(2.0 * deg, -3.0 * deg, 40.0 * deg).to_quaternion(),
    );
    x.b_a = Vector3::new(0.02, -0.01, 0.03);
    x.b_g = Vector3::new(0.1, -0.05, 0.08) * deg;
    let omega = Vector3::new(0.0, 36.0 * deg, 0.0);
    let g_n = Vector3::new(0.0, 0.0, 9.81);
    let q_end = *x.q_bn * nalgebra::UnitQuaternion::from_scaled_axis(omega * 0.01);
    let imu = ImuInterval::new(
        ImuRates::new(omega, x.q_bn.inverse_transform_vector(&-g_n)),
        ImuRates::new(omega, q_end.inverse_transform_vector(&-g_n)),
    );
    let zupt = Zupt::new(config.zupt_sigma).expect("σ");
    let mut gate = ChiSquareGate::new(0.9999, usize::MAX).expect("gate");
    let mut ekf = Ekf::new(x, config.initial.covariance()).expect("belief");
    for _ in 0..100 {
        ekf.predict(&model, &imu, 0.01).expect("predict");
        ekf.update(&zupt, &Vector3::zeros(), &omega, &mut gate)
            .expect("zupt");
    }
    let p = *ekf.covariance();
    let ekf = Ekf::new(x, p).expect("belief");
    let (phi, q_d) = model.discrete(&x, &imu, 0.01).expect("Φ");
    let (f, q_c) = model.continuous(&x, &imu, 0.01).expect("F");

    let mut kernels: Vec<Kernel<'_>> = Vec::new();
    fn add<'a>(
        kernels: &mut Vec<Kernel<'a>>,
        run: &dyn Fn(&str) -> bool,
        name: &'static str,
        f: Box<dyn FnMut() + 'a>,
    ) {
        if run(name) {
            kernels.push((name, f));
        }
    }
    add(
        &mut kernels,
        &run,
        "mechanization",
        Box::new(|| {
            black_box(model.propagate(black_box(&x), black_box(&imu), 0.01).ok());
        }),
    );
    let mut fused_out = p;
    add(
        &mut kernels,
        &run,
        "fused_step (state and Φ P Φᵀ + Q_d)",
        Box::new(move || {
            black_box(
                model
                    .fused_step(
                        black_box(&x),
                        black_box(&imu),
                        0.01,
                        black_box(&p),
                        &mut fused_out,
                    )
                    .ok(),
            );
        }),
    );
    add(
        &mut kernels,
        &run,
        "linearisation",
        Box::new(|| {
            black_box(model.linearise(black_box(&x), black_box(&imu), 0.01).ok());
        }),
    );
    add(
        &mut kernels,
        &run,
        "phi_qd/discretise (what the engine calls)",
        Box::new(|| {
            black_box(model.discretise(black_box(&x), black_box(&imu), 0.01).ok());
        }),
    );
    add(
        &mut kernels,
        &run,
        "phi_qd/block",
        Box::new(|| {
            black_box(model.discrete(black_box(&x), black_box(&imu), 0.01).ok());
        }),
    );
    add(
        &mut kernels,
        &run,
        "phi_qd/dense (F, Q_c given)",
        Box::new(|| {
            black_box(
                discretise::<f64, 15, 30>(model.discretisation(), black_box(&f), black_box(&q_c), 0.01).ok(),
            );
        }),
    );
    add(
        &mut kernels,
        &run,
        "covariance_step/low_cost",
        Box::new(|| {
            black_box(low_cost_covariance_step(
                black_box(&p),
                black_box(&phi),
                black_box(&q_d),
            ));
        }),
    );
    add(
        &mut kernels,
        &run,
        "covariance_step/partitioned",
        Box::new(|| {
            black_box(structured_covariance_step(
                black_box(&p),
                black_box(&phi),
                black_box(&q_d),
            ));
        }),
    );
    add(
        &mut kernels,
        &run,
        "covariance_step/dense",
        Box::new(|| {
            black_box(dense_covariance_step(
                black_box(&p),
                black_box(&phi),
                black_box(&q_d),
            ));
        }),
    );
    let mut e1 = ekf.clone();
    let ekf1 = ekf.clone();
    add(
        &mut kernels,
        &run,
        "ekf/predict",
        Box::new(move || {
            e1.set_belief(black_box(ekf1.belief().clone()));
            black_box(e1.predict(&model, black_box(&imu), 0.01).ok());
        }),
    );
    let mut e2 = ekf.clone();
    let ekf2 = ekf.clone();
    add(
        &mut kernels,
        &run,
        "ekf/zupt",
        Box::new(move || {
            e2.set_belief(black_box(ekf2.belief().clone()));
            black_box(
                e2.update(&zupt, black_box(&Vector3::zeros()), &omega, &mut gate)
                    .ok(),
            );
        }),
    );
    let mut e3 = ekf.clone();
    let ekf3 = ekf.clone();
    add(
        &mut kernels,
        &run,
        "ekf/set_belief (the reset alone)",
        Box::new(move || {
            e3.set_belief(black_box(ekf3.belief().clone()));
            black_box(e3.covariance()[(0, 0)]);
        }),
    );
    let times = time_all(&mut kernels);
    println!(
        "{:<40} {:>10} {:>10}",
        "kernel (thread CPU time)", "min ns", "median ns"
    );
    for ((name, _), (min, med)) in kernels.iter().zip(times) {
        println!("{name:<40} {min:>10.1} {med:>10.1}");
    }
}
