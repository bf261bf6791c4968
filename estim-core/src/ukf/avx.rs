//! The sigma-point covariance sum of the UKF predict in f64 on 4-vectors, chosen at
//! run time (pulp's `V3` token: AVX2 and FMA, checked once). Each entry takes the
//! same operations in the same order as the portable loop — a product, then an
//! addition, never fused — so the upper triangle is the same to the bit (tested).
//! The upper triangle is formed (with the lower entries its vectors cover, which the
//! caller's mirror overwrites).

use core::any::Any;

use nalgebra::{RealField, SMatrix, SVector};
use pulp::{f64x4, x86::V3};

/// `P ← P + w₀ d₀ d₀ᵀ + w Σ_j (d⁺_j d⁺_jᵀ + d⁻_j d⁻_jᵀ)` on the upper triangle, the
/// terms in that order (j ascending, d⁺ before d⁻), each entry `p_rc += d_r (d_c w)`;
/// returns whether it ran (`T` is f64, N ≤ 16 and the CPU has AVX2), else P is
/// untouched.
pub(super) fn accumulate_upper<T: RealField + Copy, const N: usize>(
    p: &mut SMatrix<T, N, N>,
    d0: &SVector<T, N>,
    w0: T,
    plus: &[SVector<T, N>; N],
    minus: &[SVector<T, N>; N],
    w: T,
) -> bool {
    let (Some(d0), Some(plus), Some(minus), Some(&w0), Some(&w)) = (
        (d0 as &dyn Any).downcast_ref::<SVector<f64, N>>(),
        (plus as &dyn Any).downcast_ref::<[SVector<f64, N>; N]>(),
        (minus as &dyn Any).downcast_ref::<[SVector<f64, N>; N]>(),
        (&w0 as &dyn Any).downcast_ref::<f64>(),
        (&w as &dyn Any).downcast_ref::<f64>(),
    ) else {
        return false;
    };
    let Some(p) = (p as &mut dyn Any).downcast_mut::<SMatrix<f64, N, N>>() else {
        return false;
    };
    let Some(simd) = V3::try_new().filter(|_| N <= 16) else {
        return false;
    };
    simd.vectorize(Sum {
        simd,
        p,
        d0,
        w0,
        plus,
        minus,
        w,
    });
    true
}

/// The sum's arguments; `call` runs inside `V3::vectorize`, compiled for AVX2
/// (everything it calls is inlined into it).
struct Sum<'a, const N: usize> {
    simd: V3,
    p: &'a mut SMatrix<f64, N, N>,
    d0: &'a SVector<f64, N>,
    w0: f64,
    plus: &'a [SVector<f64, N>; N],
    minus: &'a [SVector<f64, N>; N],
    w: f64,
}

impl<const N: usize> pulp::NullaryFnOnce for Sum<'_, N> {
    type Output = ();

    #[inline(always)]
    fn call(self) {
        let Sum {
            simd,
            p,
            d0,
            w0,
            plus,
            minus,
            w,
        } = self;
        let cols = p.as_mut_slice();
        macro_rules! columns {
            ($($c:literal)*) => {
                $( if $c < N {
                    column::<N, $c>(simd, &mut cols[$c * N..($c + 1) * N], d0, w0, plus, minus, w);
                } )*
            };
        }
        columns!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15);
    }
}

/// Column C's upper part: its whole vectors of rows 0..=C (N ≤ 16: at most four,
/// held in registers) and, past the last whole vector of the matrix, its rows one by
/// one; every term added as a product then an addition per entry, in order.
#[inline(always)]
fn column<const N: usize, const C: usize>(
    simd: V3,
    col: &mut [f64],
    d0: &SVector<f64, N>,
    w0: f64,
    plus: &[SVector<f64, N>; N],
    minus: &[SVector<f64, N>; N],
    w: f64,
) {
    let covered = (C / 4 + 1).min(N / 4);
    let tail = (C + 1).saturating_sub(4 * covered);
    let mut vectors = [f64x4(0.0, 0.0, 0.0, 0.0); 4];
    let mut rest = [0.0; 3];
    {
        let (vecs, tail_rows) = pulp::as_arrays::<4, f64>(col);
        for (a, x) in vectors.iter_mut().zip(vecs).take(covered) {
            *a = pulp::cast(*x);
        }
        rest[..tail].copy_from_slice(&tail_rows[..tail]);
    }
    // (A function, not a closure: closures are not compiled for the caller's target
    // features, and pulp's operations would not inline into one.)
    add::<N, C>(simd, &mut vectors, &mut rest, covered, tail, d0, w0);
    for (dp, dm) in plus.iter().zip(minus) {
        add::<N, C>(simd, &mut vectors, &mut rest, covered, tail, dp, w);
        add::<N, C>(simd, &mut vectors, &mut rest, covered, tail, dm, w);
    }
    let (vecs, tail_rows) = pulp::as_arrays_mut::<4, f64>(col);
    for (x, a) in vecs.iter_mut().zip(&vectors).take(covered) {
        *x = pulp::cast(*a);
    }
    tail_rows[..tail].copy_from_slice(&rest[..tail]);
}

/// Column C's sums `+= d (d_C w)`.
#[inline(always)]
fn add<const N: usize, const C: usize>(
    simd: V3,
    vectors: &mut [f64x4; 4],
    rest: &mut [f64; 3],
    covered: usize,
    tail: usize,
    d: &SVector<f64, N>,
    weight: f64,
) {
    let f = d[C] * weight;
    let fv = simd.splat_f64x4(f);
    let (dv, tail_rows) = pulp::as_arrays::<4, f64>(d.as_slice());
    for (a, x) in vectors.iter_mut().zip(dv).take(covered) {
        *a = simd.add_f64x4(*a, simd.mul_f64x4(pulp::cast(*x), fv));
    }
    for (t, x) in rest.iter_mut().zip(tail_rows).take(tail) {
        *t += x * f;
    }
}

#[cfg(test)]
mod tests {
    use super::super::accumulate_deviations_portable;
    use super::*;

    fn check<const N: usize>() {
        if V3::try_new().is_none() {
            eprintln!("skipped: this CPU has no AVX2/FMA, the vector sum cannot run here");
            return;
        }
        let f =
            |i: usize, j: usize, s: f64| ((i * 17 + j * 5) as f64 * s).sin() * 10f64.powi(i as i32 % 5 - 2);
        let a = SMatrix::<f64, N, N>::from_fn(|i, j| f(i, j, 0.41));
        let q = a * a.transpose();
        let d0 = SVector::<f64, N>::from_fn(|i, _| f(i, 0, 0.9));
        let plus: [SVector<f64, N>; N] = core::array::from_fn(|j| SVector::from_fn(|i, _| f(i, j, 1.3)));
        let minus: [SVector<f64, N>; N] = core::array::from_fn(|j| SVector::from_fn(|i, _| f(i, j, 2.1)));
        let (w0, w) = (-7.25, 0.0371);
        let mut portable = q;
        accumulate_deviations_portable(&mut portable, &d0, w0, &plus, &minus, w);
        let mut vector = q;
        assert!(accumulate_upper(&mut vector, &d0, w0, &plus, &minus, w));
        for c in 0..N {
            for r in 0..=c {
                assert_eq!(vector[(r, c)], portable[(r, c)], "N = {N}: ({r}, {c})");
            }
        }
    }

    /// The upper triangle is the portable loop's to the bit, with and without rows past
    /// the last whole vector; larger states and other scalars are left to it.
    #[test]
    fn upper_triangle_is_the_portable_sum() {
        check::<3>();
        check::<7>();
        check::<15>();
        check::<16>();
        let mut p = SMatrix::<f64, 17, 17>::identity();
        let z = SVector::<f64, 17>::zeros();
        assert!(!accumulate_upper(&mut p, &z, 1.0, &[z; 17], &[z; 17], 1.0));
        let mut p = SMatrix::<f32, 4, 4>::identity();
        let z = SVector::<f32, 4>::zeros();
        assert!(!accumulate_upper(&mut p, &z, 1.0, &[z; 4], &[z; 4], 1.0));
    }
}
