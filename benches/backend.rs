//! nalgebra against faer on run-time-sized dense problems (issue 11), to find the state
//! dimension from which faer pays ([`estim_core::backend`]): IDs
//! `backend/{nalgebra,faer}/{covariance_step,update,svd}/N` for N = 15, 30, 60, 120, 240.
//!
//! - `covariance_step/N`: `Φ P Φᵀ + Q`, N×N;
//! - `update/N`: Kalman update with an M = max(3, N/5)-dimensional dense H (Cholesky
//!   of S, `P − K H P`);
//! - `svd/N`: singular values and right singular vectors of a 4N×N matrix by QR + SVD
//!   of R (a stacked observability matrix).
//!
//! Each library works on its own matrix type (no conversion in the timing), one thread.
//! Run: `cargo bench --features faer --bench backend` (or `-- --quick`); on a shared machine
//! `ESTIM_BENCH_CLOCK=thread` times thread CPU time (`benches/support`).

mod support;

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use estim_core::backend::{
    covariance_step_faer, covariance_step_nalgebra, right_singular_faer, right_singular_nalgebra, to_faer,
    update_faer, update_nalgebra,
};
use nalgebra::DMatrix;
use support::Clock;

const SIZES: [usize; 5] = [15, 30, 60, 120, 240];

/// A full-rank deterministic matrix in [−1, 1].
fn matrix(r: usize, c: usize, seed: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |i, j| {
        ((i as f64 * 12.9898 + j as f64 * 78.233 + seed).sin() * 43758.5453).fract()
    })
}

fn benches(c: &mut Criterion<Clock>) {
    faer::set_global_parallelism(faer::Par::Seq);
    for op in ["covariance_step", "update", "svd"] {
        for lib in ["nalgebra", "faer"] {
            let mut g = c.benchmark_group(format!("backend/{lib}/{op}"));
            for n in SIZES {
                let a = matrix(n, n, 0.1);
                let p = &a * a.transpose() / n as f64 + DMatrix::identity(n, n);
                let phi = DMatrix::identity(n, n) + matrix(n, n, 0.3) * 0.01;
                let q = DMatrix::identity(n, n) * 1e-3;
                let m = (n / 5).max(3);
                let h = matrix(m, n, 0.5);
                let r = DMatrix::identity(m, m) * 0.1;
                let o = matrix(4 * n, n, 0.9);
                // Flops, for the GFLOP/s figure criterion prints as elements/s.
                let flops = match op {
                    "covariance_step" => 4 * n * n * n,
                    "update" => 4 * m * n * n + 2 * m * m * n,
                    _ => 2 * 4 * n * n * n,
                };
                g.throughput(Throughput::Elements(flops as u64));
                match (lib, op) {
                    ("nalgebra", "covariance_step") => {
                        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
                            b.iter(|| covariance_step_nalgebra(black_box(&p), black_box(&phi), black_box(&q)))
                        })
                    }
                    ("faer", "covariance_step") => {
                        let (p, phi, q) = (to_faer(&p), to_faer(&phi), to_faer(&q));
                        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
                            b.iter(|| covariance_step_faer(black_box(&p), black_box(&phi), black_box(&q)))
                        })
                    }
                    ("nalgebra", "update") => {
                        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
                            b.iter(|| update_nalgebra(black_box(&p), black_box(&h), black_box(&r)))
                        })
                    }
                    ("faer", "update") => {
                        let (p, h, r) = (to_faer(&p), to_faer(&h), to_faer(&r));
                        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
                            b.iter(|| update_faer(black_box(&p), black_box(&h), black_box(&r)))
                        })
                    }
                    ("nalgebra", _) => g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
                        b.iter(|| right_singular_nalgebra(black_box(&o)))
                    }),
                    _ => {
                        let o = to_faer(&o);
                        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
                            b.iter(|| right_singular_faer(black_box(&o)))
                        })
                    }
                };
            }
            g.finish();
        }
    }
}

criterion_group! {
    name = backend;
    config = Criterion::default()
        .with_measurement(Clock::from_env())
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = benches
}
criterion_main!(backend);
