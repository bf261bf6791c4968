//! [`all_finite`](super::all_finite),
//! [`symmetric_update_mut`](super::symmetric_update_mut) (for up to six rows of B: a
//! stacked update of two models), and [`gain_product`](super::gain_product) and
//! [`joseph_w`](super::joseph_w) (four to six rows) in f64 on 4-vectors, chosen at run
//! time (pulp's `V3` token: AVX2 and FMA, checked once). Each entry takes the same
//! operations in the same order as the portable code — a product, then a sum or a
//! subtraction, never fused — so the results are the same to the bit (tested against
//! them).
//!
//! A column's leading rows are updated four at a time. The last vector of a column may
//! run past its diagonal into its lower part: those entries are overwritten by the
//! mirror. Only rows past the last whole vector of the matrix (rows 12–14 of a 15×15)
//! are left to a scalar tail.

use core::any::Any;

use nalgebra::allocator::Allocator;
use nalgebra::{Const, DefaultAllocator, Dim, OMatrix, RealField, SMatrix};
use pulp::{f64x4, x86::V3};

/// [`all_finite`](super::all_finite) for f64 on a CPU with AVX2 and FMA: `v · 0`
/// summed in sixteen lanes, one fused multiply–add a 4-vector (`v · 0 + s` is `s` for
/// finite v, exactly, and NaN for NaN or ±∞, which propagates); `None` for other
/// scalars and CPUs.
pub(super) fn all_finite<T: RealField + Copy, const R: usize, const C: usize>(
    a: &SMatrix<T, R, C>,
) -> Option<bool> {
    let a = (a as &dyn Any).downcast_ref::<SMatrix<f64, R, C>>()?;
    let simd = V3::try_new()?;
    Some(simd.vectorize(Finite {
        simd,
        a: a.as_slice(),
    }))
}

/// The check's argument; `call` runs inside `V3::vectorize`, compiled for AVX2.
struct Finite<'a> {
    simd: V3,
    a: &'a [f64],
}

impl pulp::NullaryFnOnce for Finite<'_> {
    type Output = bool;

    #[inline(always)]
    fn call(self) -> bool {
        let Finite { simd, a } = self;
        let (vecs, rest) = pulp::as_arrays::<4, f64>(a);
        let (groups, last) = pulp::as_arrays::<4, [f64; 4]>(vecs);
        let zero = simd.splat_f64x4(0.0);
        let mut acc = [zero; 4];
        for group in groups {
            for (s, v) in acc.iter_mut().zip(group) {
                *s = simd.mul_add_f64x4(pulp::cast(*v), zero, *s);
            }
        }
        for (s, v) in acc.iter_mut().zip(last) {
            *s = simd.mul_add_f64x4(pulp::cast(*v), zero, *s);
        }
        let sum = simd.add_f64x4(simd.add_f64x4(acc[0], acc[1]), simd.add_f64x4(acc[2], acc[3]));
        let mut total = (sum.0 + sum.1) + (sum.2 + sum.3);
        for &v in rest {
            total += v * 0.0;
        }
        total == 0.0
    }
}

/// Runs the vector update when `T` is `f64`, B has one to six rows and the CPU has
/// AVX2 and FMA; returns whether it did (`out` then holds the update of `p` on its
/// upper triangle and part of its lower one, which the caller's mirror overwrites;
/// else `out` is untouched).
pub(super) fn symmetric_update<T, D, const N: usize>(
    p: &SMatrix<T, N, N>,
    out: &mut SMatrix<T, N, N>,
    k: &OMatrix<T, Const<N>, D>,
    b: &OMatrix<T, D, Const<N>>,
    w: Option<&OMatrix<T, Const<N>, D>>,
) -> bool
where
    T: RealField + Copy,
    D: Dim,
    DefaultAllocator: Allocator<Const<N>, D> + Allocator<D, Const<N>>,
{
    let m = b.nrows();
    let (Some(p), Some(k), Some(b)) = (
        (p as &dyn Any).downcast_ref::<SMatrix<f64, N, N>>(),
        (k as &dyn Any).downcast_ref::<OMatrix<f64, Const<N>, D>>(),
        (b as &dyn Any).downcast_ref::<OMatrix<f64, D, Const<N>>>(),
    ) else {
        return false;
    };
    let w = match w {
        None => None,
        Some(w) => match (w as &dyn Any).downcast_ref::<OMatrix<f64, Const<N>, D>>() {
            Some(w) => Some(w.as_slice()),
            None => return false,
        },
    };
    let Some(out) = (out as &mut dyn Any).downcast_mut::<SMatrix<f64, N, N>>() else {
        return false;
    };
    let Some(simd) = V3::try_new() else {
        return false;
    };
    let (p, out, k, b) = (p.as_slice(), out.as_mut_slice(), k.as_slice(), b.as_slice());
    macro_rules! run {
        ($q:literal) => {
            match w {
                None => simd.vectorize(Update::<N, $q, false> {
                    simd,
                    p,
                    out,
                    k,
                    b,
                    w: k,
                }),
                Some(w) => simd.vectorize(Update::<N, $q, true> {
                    simd,
                    p,
                    out,
                    k,
                    b,
                    w,
                }),
            }
        };
    }
    match m {
        1 => run!(1),
        2 => run!(2),
        3 => run!(3),
        4 => run!(4),
        5 => run!(5),
        6 => run!(6),
        _ => return false,
    }
    true
}

/// The update's arguments (P, K, B and W column-major, W read only when `JOSEPH`);
/// `call` runs inside `V3::vectorize`, compiled for AVX2 (everything it calls is
/// inlined into it).
struct Update<'a, const N: usize, const Q: usize, const JOSEPH: bool> {
    simd: V3,
    p: &'a [f64],
    out: &'a mut [f64],
    k: &'a [f64],
    b: &'a [f64],
    w: &'a [f64],
}

impl<const N: usize, const Q: usize, const JOSEPH: bool> pulp::NullaryFnOnce for Update<'_, N, Q, JOSEPH> {
    type Output = ();

    #[inline(always)]
    fn call(self) {
        let Update {
            simd,
            p,
            out,
            k,
            b,
            w,
        } = self;
        // The whole vectors of each column of K and W.
        let whole = N / 4;
        let k_vecs: [&[[f64; 4]]; Q] =
            core::array::from_fn(|q| &pulp::as_arrays::<4, f64>(&k[q * N..(q + 1) * N]).0[..whole]);
        let w_vecs: [&[[f64; 4]]; Q] =
            core::array::from_fn(|q| &pulp::as_arrays::<4, f64>(&w[q * N..(q + 1) * N]).0[..whole]);
        for (c, (src, dst)) in p.chunks_exact(N).zip(out.chunks_exact_mut(N)).enumerate() {
            let bq: [f64x4; Q] = core::array::from_fn(|q| simd.splat_f64x4(b[c * Q + q]));
            let kc: [f64x4; Q] = core::array::from_fn(|q| simd.splat_f64x4(k[q * N + c]));
            // The vectors over rows 0..=c, within the whole vectors of the column.
            let covered = (c / 4 + 1).min(whole);
            let src_vecs = &pulp::as_arrays::<4, f64>(src).0[..covered];
            let dst_vecs = &mut pulp::as_arrays_mut::<4, f64>(dst).0[..covered];
            for (v, (x, y)) in src_vecs.iter().zip(dst_vecs.iter_mut()).enumerate() {
                let mut acc: f64x4 = pulp::cast(*x);
                for q in 0..Q {
                    acc = simd.sub_f64x4(acc, simd.mul_f64x4(pulp::cast(k_vecs[q][v]), bq[q]));
                }
                if JOSEPH {
                    for q in 0..Q {
                        acc = simd.sub_f64x4(acc, simd.mul_f64x4(pulp::cast(w_vecs[q][v]), kc[q]));
                    }
                }
                *y = pulp::cast(acc);
            }
            for i in 4 * covered..=c {
                let mut x = src[i];
                for q in 0..Q {
                    x -= k[q * N + i] * b[c * Q + q];
                }
                if JOSEPH {
                    for q in 0..Q {
                        x -= w[q * N + i] * k[q * N + c];
                    }
                }
                dst[i] = x;
            }
        }
    }
}

/// [`gain_product`](super::gain_product) on 4-vectors for f64, four to six rows, on a
/// CPU with AVX2; `None` otherwise.
#[inline(always)]
pub(super) fn gain_product<T, D, const N: usize>(
    p_ht: &OMatrix<T, Const<N>, D>,
    s_inv: &OMatrix<T, D, D>,
) -> Option<OMatrix<T, Const<N>, D>>
where
    T: RealField + Copy,
    D: Dim,
    DefaultAllocator: Allocator<Const<N>, D> + Allocator<D, D>,
{
    small_products(p_ht, s_inv, None)
}

/// [`joseph_w`](super::joseph_w) on 4-vectors for f64, four to six rows, on a CPU with
/// AVX2; `None` otherwise.
#[inline(always)]
pub(super) fn joseph_w<T, D, const N: usize>(
    p_ht: &OMatrix<T, Const<N>, D>,
    k: &OMatrix<T, Const<N>, D>,
    hph: &OMatrix<T, D, D>,
    r: &OMatrix<T, D, D>,
) -> Option<OMatrix<T, Const<N>, D>>
where
    T: RealField + Copy,
    D: Dim,
    DefaultAllocator: Allocator<Const<N>, D> + Allocator<D, D>,
{
    small_products(p_ht, hph, Some((k, r)))
}

/// K and R of Joseph's W.
type JosephTerms<'a, T, D, const N: usize> = (&'a OMatrix<T, Const<N>, D>, &'a OMatrix<T, D, D>);

/// The gain product (`joseph` `None`: `A B`) or Joseph's W (`Some((K, R))`: `(A − K B)
/// − K R`, B = H P Hᵀ) for an N×D A.
#[inline(always)]
fn small_products<T, D, const N: usize>(
    a: &OMatrix<T, Const<N>, D>,
    b: &OMatrix<T, D, D>,
    joseph: Option<JosephTerms<'_, T, D, N>>,
) -> Option<OMatrix<T, Const<N>, D>>
where
    T: RealField + Copy,
    D: Dim,
    DefaultAllocator: Allocator<Const<N>, D> + Allocator<D, D>,
{
    // Up to three rows nalgebra's fixed-size products cost about what this form's
    // dispatch and copies do (measured): they keep the portable form.
    let d = b.nrows();
    if !(4..=6).contains(&d) || N < 4 {
        return None;
    }
    let a_f = (a as &dyn Any).downcast_ref::<OMatrix<f64, Const<N>, D>>()?;
    let b_f = (b as &dyn Any).downcast_ref::<OMatrix<f64, D, D>>()?;
    let (k_f, r_f) = match joseph {
        None => (a_f, b_f),
        Some((k, r)) => (
            (k as &dyn Any).downcast_ref::<OMatrix<f64, Const<N>, D>>()?,
            (r as &dyn Any).downcast_ref::<OMatrix<f64, D, D>>()?,
        ),
    };
    let simd = V3::try_new()?;
    let mut out = a.clone();
    let out_f = (&mut out as &mut dyn Any).downcast_mut::<OMatrix<f64, Const<N>, D>>()?;
    let (a, b, k, r, o) = (
        a_f.as_slice(),
        b_f.as_slice(),
        k_f.as_slice(),
        r_f.as_slice(),
        out_f.as_mut_slice(),
    );
    macro_rules! run {
        ($q:literal) => {
            if joseph.is_some() {
                simd.vectorize(Small::<N, $q, true> {
                    simd,
                    a,
                    b,
                    k,
                    r,
                    out: o,
                })
            } else {
                simd.vectorize(Small::<N, $q, false> {
                    simd,
                    a,
                    b,
                    k,
                    r,
                    out: o,
                })
            }
        };
    }
    match d {
        1 => run!(1),
        2 => run!(2),
        3 => run!(3),
        4 => run!(4),
        5 => run!(5),
        _ => run!(6),
    }
    Some(out)
}

/// The whole 4-vectors of each of the Q columns of an N-row column-major matrix.
#[inline(always)]
fn columns<const N: usize, const Q: usize>(m: &[f64]) -> [&[[f64; 4]]; Q] {
    core::array::from_fn(|q| &pulp::as_arrays::<4, f64>(&m[q * N..(q + 1) * N]).0[..N / 4])
}

/// The small products' arguments, column-major: A and K N×Q, B and R Q×Q (K and R
/// read only when `JOSEPH`); `call` runs inside `V3::vectorize`, compiled for AVX2.
struct Small<'a, const N: usize, const Q: usize, const JOSEPH: bool> {
    simd: V3,
    a: &'a [f64],
    b: &'a [f64],
    k: &'a [f64],
    r: &'a [f64],
    out: &'a mut [f64],
}

impl<const N: usize, const Q: usize, const JOSEPH: bool> pulp::NullaryFnOnce for Small<'_, N, Q, JOSEPH> {
    type Output = ();

    #[inline(always)]
    fn call(self) {
        let Small {
            simd,
            a,
            b,
            k,
            r,
            out,
        } = self;
        let whole = N / 4;
        let (a_vecs, k_vecs) = (columns::<N, Q>(a), columns::<N, Q>(k));
        for (c, dst) in out.chunks_exact_mut(N).enumerate() {
            let bc: [f64x4; Q] = core::array::from_fn(|q| simd.splat_f64x4(b[c * Q + q]));
            let rc: [f64x4; Q] = core::array::from_fn(|q| simd.splat_f64x4(r[c * Q + q]));
            let dst_vecs = &mut pulp::as_arrays_mut::<4, f64>(dst).0[..whole];
            for (v, y) in dst_vecs.iter_mut().enumerate() {
                let acc = if JOSEPH {
                    // (A[:, c] − Σ_j K[:, j] B[j, c]) − Σ_q K[:, q] R[q, c]
                    let mut acc: f64x4 = pulp::cast(a_vecs[c][v]);
                    for q in 0..Q {
                        acc = simd.sub_f64x4(acc, simd.mul_f64x4(pulp::cast(k_vecs[q][v]), bc[q]));
                    }
                    let mut kr = simd.mul_f64x4(pulp::cast(k_vecs[0][v]), rc[0]);
                    for q in 1..Q {
                        kr = simd.add_f64x4(simd.mul_f64x4(pulp::cast(k_vecs[q][v]), rc[q]), kr);
                    }
                    simd.sub_f64x4(acc, kr)
                } else {
                    // Σ_q A[:, q] B[q, c]
                    let mut acc = simd.mul_f64x4(pulp::cast(a_vecs[0][v]), bc[0]);
                    for q in 1..Q {
                        acc = simd.add_f64x4(simd.mul_f64x4(pulp::cast(a_vecs[q][v]), bc[q]), acc);
                    }
                    acc
                };
                *y = pulp::cast(acc);
            }
            if N % 4 != 0 {
                // The last four rows as one vector, overlapping the last whole one (N ≥ 4:
                // checked by the caller): its rows are formed again by the same
                // operations, so to the same numbers.
                let at = N - 4;
                let load = |m: &[f64], col: usize| -> f64x4 {
                    let v: [f64; 4] = core::array::from_fn(|t| m[col * N + at + t]);
                    pulp::cast(v)
                };
                let acc = if JOSEPH {
                    let mut acc = load(a, c);
                    for (q, &bq) in bc.iter().enumerate() {
                        acc = simd.sub_f64x4(acc, simd.mul_f64x4(load(k, q), bq));
                    }
                    let mut kr = simd.mul_f64x4(load(k, 0), rc[0]);
                    for (q, &rq) in rc.iter().enumerate().skip(1) {
                        kr = simd.add_f64x4(simd.mul_f64x4(load(k, q), rq), kr);
                    }
                    simd.sub_f64x4(acc, kr)
                } else {
                    let mut acc = simd.mul_f64x4(load(a, 0), bc[0]);
                    for (q, &bq) in bc.iter().enumerate().skip(1) {
                        acc = simd.add_f64x4(simd.mul_f64x4(load(a, q), bq), acc);
                    }
                    acc
                };
                let acc: [f64; 4] = pulp::cast(acc);
                dst[at..].copy_from_slice(&acc);
            }
        }
    }
}

/// [`cholesky_factor`](super::cholesky_factor) for f64, N ≤ 16, on a CPU with AVX2:
/// the same column recursion, each column of L kept padded to sixteen rows, its terms
/// `L_{jk} L_{:,k}` subtracted (fused) from the vector holding row j on; `None` for
/// other scalars, sizes and CPUs, else whether every pivot was positive (`l` is then
/// the factor, else partly written). `a` is finite (the caller checked).
pub(super) fn cholesky_factor<T: RealField + Copy, const N: usize>(
    a: &SMatrix<T, N, N>,
    l: &mut SMatrix<T, N, N>,
) -> Option<bool> {
    if N == 0 || N > 16 {
        return None;
    }
    let a = (a as &dyn Any).downcast_ref::<SMatrix<f64, N, N>>()?;
    let l = (l as &mut dyn Any).downcast_mut::<SMatrix<f64, N, N>>()?;
    let simd = V3::try_new()?;
    Some(simd.vectorize(Factor { simd, a, l }))
}

/// The factorisation's arguments; `call` runs inside `V3::vectorize`, compiled for
/// AVX2.
struct Factor<'a, const N: usize> {
    simd: V3,
    a: &'a SMatrix<f64, N, N>,
    l: &'a mut SMatrix<f64, N, N>,
}

impl<const N: usize> pulp::NullaryFnOnce for Factor<'_, N> {
    type Output = bool;

    #[inline(always)]
    fn call(self) -> bool {
        use pulp::Simd;
        let Factor { simd, a, l } = self;
        let vectors = N.div_ceil(4);
        // A's columns padded to sixteen rows, factored in place into L's.
        let mut columns = [[0.0; 16]; N];
        for (column, source) in columns.iter_mut().zip(a.as_slice().chunks_exact(N)) {
            column[..N].copy_from_slice(source);
        }
        for j in 0..N {
            let (done, rest) = columns.split_at_mut(j);
            let mut v: [f64x4; 4] = pulp::cast(rest[0]);
            let first = j / 4;
            for column in done.iter() {
                let f = simd.splat_f64x4(column[j]);
                let column: [f64x4; 4] = pulp::cast(*column);
                for q in first..vectors {
                    v[q] = simd.negate_mul_add_f64x4(column[q], f, v[q]);
                }
            }
            let pivot: [f64; 4] = pulp::cast(v[first]);
            let pivot = pivot[j % 4];
            if pivot <= 0.0 || !pivot.is_finite() {
                return false;
            }
            let d = pivot.sqrt();
            let dv = simd.splat_f64x4(d);
            for x in &mut v[first..vectors] {
                *x = simd.div_f64s(*x, dv);
            }
            let zero = simd.splat_f64x4(0.0);
            // Zeros above row j, the pivot's root on it. (Written out: loops here
            // become calls to memset.)
            match first {
                0 => {}
                1 => v[0] = zero,
                2 => [v[0], v[1]] = [zero; 2],
                _ => [v[0], v[1], v[2]] = [zero; 3],
            }
            let mut head: [f64; 4] = pulp::cast(v[first]);
            match j % 4 {
                0 => head[0] = d,
                1 => [head[0], head[1]] = [0.0, d],
                2 => [head[0], head[1], head[2]] = [0.0, 0.0, d],
                _ => head = [0.0, 0.0, 0.0, d],
            }
            v[first] = pulp::cast(head);
            rest[0] = pulp::cast(v);
        }
        for (target, column) in l.as_mut_slice().chunks_exact_mut(N).zip(&columns) {
            target.copy_from_slice(&column[..N]);
        }
        true
    }
}
