//! Bench support shared by the bench binaries: a criterion clock that is the wall
//! clock by default and, with `ESTIM_BENCH_CLOCK=thread`, the calling thread's CPU
//! time (`CLOCK_THREAD_CPUTIME_ID`), which does not count the time the thread waits
//! for a core. On a machine shared with other jobs (more runnable threads than cores)
//! wall-clock medians inflate by the oversubscription; thread CPU time stays close to
//! the quiet-machine figure (it still sees the cache and SMT contention). The
//! published figures are wall-clock ones on a quiet machine.

#![allow(dead_code)]

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::Throughput;

/// Which clock [`Clock`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Wall,
    Thread,
}

/// The bench clock (module documentation); values in nanoseconds.
#[derive(Debug, Clone, Copy)]
pub struct Clock {
    kind: Kind,
}

impl Clock {
    /// Wall time unless `ESTIM_BENCH_CLOCK=thread`.
    pub fn from_env() -> Self {
        let thread = std::env::var("ESTIM_BENCH_CLOCK").is_ok_and(|v| v == "thread");
        if thread {
            eprintln!("bench clock: thread CPU time (ESTIM_BENCH_CLOCK=thread)");
        }
        Self {
            kind: if thread { Kind::Thread } else { Kind::Wall },
        }
    }

    fn now_ns(&self) -> f64 {
        let id = match self.kind {
            Kind::Wall => libc::CLOCK_MONOTONIC,
            Kind::Thread => libc::CLOCK_THREAD_CPUTIME_ID,
        };
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid, writable timespec; the clock ids are valid on Linux.
        let rc = unsafe { libc::clock_gettime(id, &mut ts) };
        if rc != 0 {
            return f64::NAN;
        }
        ts.tv_sec as f64 * 1e9 + ts.tv_nsec as f64
    }
}

impl Measurement for Clock {
    type Intermediate = f64;
    type Value = f64;

    fn start(&self) -> f64 {
        self.now_ns()
    }
    fn end(&self, start: f64) -> f64 {
        self.now_ns() - start
    }
    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }
    fn zero(&self) -> f64 {
        0.0
    }
    fn to_f64(&self, v: &f64) -> f64 {
        *v
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &Nanoseconds
    }
}

/// Formats nanoseconds as criterion's wall clock does (ps … s; elements/s).
struct Nanoseconds;

impl ValueFormatter for Nanoseconds {
    fn scale_values(&self, ns: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if ns < 1.0 {
            (1e3, "ps")
        } else if ns < 1e3 {
            (1.0, "ns")
        } else if ns < 1e6 {
            (1e-3, "µs")
        } else if ns < 1e9 {
            (1e-6, "ms")
        } else {
            (1e-9, "s")
        };
        for v in values {
            *v *= factor;
        }
        unit
    }

    fn scale_throughputs(&self, typical: f64, throughput: &Throughput, values: &mut [f64]) -> &'static str {
        let (count, name) = match *throughput {
            Throughput::Elements(n) => (n as f64, "elem/s"),
            Throughput::Bytes(n) | Throughput::BytesDecimal(n) => (n as f64, "B/s"),
            Throughput::Bits(n) => (n as f64, "b/s"),
        };
        let per_second = count * 1e9 / typical;
        let (denominator, unit) = if per_second < 1e3 {
            (1.0, name)
        } else if per_second < 1e6 {
            (1e3, if name == "elem/s" { "Kelem/s" } else { "K/s" })
        } else if per_second < 1e9 {
            (1e6, if name == "elem/s" { "Melem/s" } else { "M/s" })
        } else {
            (1e9, if name == "elem/s" { "Gelem/s" } else { "G/s" })
        };
        for v in values {
            *v = count * 1e9 / *v / denominator;
        }
        unit
    }

    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}
