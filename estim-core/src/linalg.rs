//! Small dense linear-algebra helpers shared by the engines: symmetrisation,
//! covariance validation and Cholesky solves, all on static matrices (no heap).

use nalgebra::allocator::Allocator;
use nalgebra::{Cholesky, Const, DefaultAllocator, Dim, OMatrix, RealField, SMatrix};

use crate::error::FilterError;

#[cfg(target_arch = "x86_64")]
mod avx;

/// Whether every entry is finite, without an early exit so the loop vectorises:
/// `v − v` is 0 for finite v and NaN for NaN or ±∞, and NaN propagates through the sum.
/// Fewer than 16 entries are tested one by one over the slice (the accumulators would
/// cost more than they save); f64 on an x86-64 CPU with AVX2 and FMA (checked once, at
/// run time) sums `v · 0` instead (likewise 0 or NaN), one fused multiply–add for four
/// entries, in sixteen lanes of 4-vectors.
pub fn all_finite<T: RealField + Copy, const R: usize, const C: usize>(a: &SMatrix<T, R, C>) -> bool {
    const LANES: usize = 8;
    if R * C < 2 * LANES {
        // Every entry tested, without a branch per entry (the vectors of a state).
        return a.as_slice().iter().fold(true, |ok, v| ok & v.is_finite());
    }
    // f64 on a CPU with AVX2 and FMA (checked once, at run time): on 4-vectors.
    #[cfg(target_arch = "x86_64")]
    if let Some(finite) = avx::all_finite(a) {
        return finite;
    }
    all_finite_portable(a)
}

/// [`all_finite`] in portable code, for 16 entries or more: eight independent
/// accumulators over the entries in storage order (a single running sum would be one
/// dependency chain of R·C additions), whatever R is.
#[allow(clippy::eq_op)] // `v - v` is the finiteness test, not a mistake.
fn all_finite_portable<T: RealField + Copy, const R: usize, const C: usize>(a: &SMatrix<T, R, C>) -> bool {
    const LANES: usize = 8;
    let mut acc = [T::zero(); LANES];
    let mut chunks = a.as_slice().chunks_exact(LANES);
    for chunk in &mut chunks {
        for (s, &v) in acc.iter_mut().zip(chunk) {
            *s += v - v;
        }
    }
    for (s, &v) in acc.iter_mut().zip(chunks.remainder()) {
        *s += v - v;
    }
    acc.iter().fold(T::zero(), |sum, &s| sum + s) == T::zero()
}

/// `½ (A + Aᵀ)`.
pub fn symmetrize<T: RealField + Copy, const N: usize>(a: &SMatrix<T, N, N>) -> SMatrix<T, N, N> {
    let mut s = *a;
    symmetrize_mut(&mut s);
    s
}

/// `A ← ½ (A + Aᵀ)` in place: each off-diagonal pair replaced by its mean (the same
/// numbers as [`symmetrize`]'s, without the transposed and summed temporaries); the
/// diagonal is left as it is.
pub fn symmetrize_mut<T: RealField + Copy, const N: usize>(a: &mut SMatrix<T, N, N>) {
    let half = nalgebra::convert::<f64, T>(0.5);
    for j in 1..N {
        for i in 0..j {
            let m = (a[(i, j)] + a[(j, i)]) * half;
            a[(i, j)] = m;
            a[(j, i)] = m;
        }
    }
}

/// Relative asymmetry `max |A − Aᵀ| / max(1, max |A|)`.
pub fn asymmetry<T: RealField + Copy, const N: usize>(a: &SMatrix<T, N, N>) -> T {
    let scale = a.amax().max(T::one());
    (a - a.transpose()).amax() / scale
}

/// Check that `a` is a valid covariance: finite, symmetric to a relative tolerance of
/// `√ε` (≈ 1.5e-8 in f64), and positive semi-definite: the Cholesky factorisation of
/// `A + √ε · max(|A|) · I` must exist, which admits singular PSD matrices (states known
/// exactly) and rejects any eigenvalue below about `−√ε · max |A|`. `what` names the
/// matrix in the error.
pub fn validate_covariance<T: RealField + Copy, const N: usize>(
    a: &SMatrix<T, N, N>,
    what: &'static str,
) -> Result<(), FilterError> {
    if !all_finite(a) {
        return Err(FilterError::NonFinite(what));
    }
    let tol = T::default_epsilon().sqrt();
    let asym = asymmetry(a);
    if asym > tol {
        return Err(FilterError::NotSymmetric {
            what,
            asymmetry: nalgebra::try_convert(asym).unwrap_or(f64::NAN),
        });
    }
    let jitter = tol * a.amax();
    let shifted = symmetrize(a) + SMatrix::<T, N, N>::identity() * jitter;
    if N > 0 && jitter == T::zero() {
        // The zero matrix: PSD.
        return Ok(());
    }
    match Cholesky::new(shifted) {
        Some(_) => Ok(()),
        None => Err(FilterError::NotPositiveDefinite { what }),
    }
}

/// The cheap check run after every step: finite entries and non-negative diagonal.
pub fn sanity_check_covariance<T: RealField + Copy, const N: usize>(
    a: &SMatrix<T, N, N>,
    what: &'static str,
) -> Result<(), FilterError> {
    if !all_finite(a) {
        return Err(FilterError::NonFinite(what));
    }
    if (0..N).any(|i| a[(i, i)] < T::zero()) {
        return Err(FilterError::NotPositiveDefinite { what });
    }
    Ok(())
}

/// Cholesky factor of a symmetric positive-definite matrix, or a typed error.
pub fn cholesky<T: RealField + Copy, const N: usize>(
    a: &SMatrix<T, N, N>,
    what: &'static str,
) -> Result<Cholesky<T, Const<N>>, FilterError> {
    if !all_finite(a) {
        return Err(FilterError::NonFinite(what));
    }
    Cholesky::new(*a).ok_or(FilterError::Factorisation { what })
}

/// Lower-triangular L with `L Lᵀ = A` for a symmetric positive-definite `A` (only its
/// lower triangle is read), or a typed error: [`FilterError::NonFinite`] for NaN/∞
/// entries, [`FilterError::Factorisation`] at a pivot that is not positive.
///
/// The column-oriented ("gaxpy") recursion of Golub & Van Loan, *Matrix
/// Computations*, 4th ed., Alg. 4.2.2: column j is `v = A_{j:N,j} − Σ_{k<j} L_{jk}
/// L_{j:N,k}` (each term a contiguous column, so the loop vectorises), then `L_{j:N,j}
/// = v / √v₀`. It equals [`cholesky`]'s factor to rounding and is cheaper for the
/// fixed sizes here (the UKF factors P at every step).
pub fn cholesky_factor<T: RealField + Copy, const N: usize>(
    a: &SMatrix<T, N, N>,
    what: &'static str,
) -> Result<SMatrix<T, N, N>, FilterError> {
    if !all_finite(a) {
        return Err(FilterError::NonFinite(what));
    }
    let mut l = SMatrix::<T, N, N>::zeros();
    #[cfg(target_arch = "x86_64")]
    if let Some(factored) = avx::cholesky_factor(a, &mut l) {
        return if factored {
            Ok(l)
        } else {
            Err(FilterError::Factorisation { what })
        };
    }
    cholesky_factor_portable(&mut l, a, what)?;
    Ok(l)
}

/// [`cholesky_factor`] in portable code, into `l` (zero on entry).
fn cholesky_factor_portable<T: RealField + Copy, const N: usize>(
    l: &mut SMatrix<T, N, N>,
    a: &SMatrix<T, N, N>,
    what: &'static str,
) -> Result<(), FilterError> {
    let values = l.as_mut_slice();
    for j in 0..N {
        let (done, rest) = values.split_at_mut(j * N);
        let column = &mut rest[j..N];
        column.copy_from_slice(&a.as_slice()[j * N + j..(j + 1) * N]);
        for k in 0..j {
            let previous = &done[k * N + j..(k + 1) * N];
            let f = previous[0];
            for (c, &v) in column.iter_mut().zip(previous) {
                *c -= v * f;
            }
        }
        let pivot = column[0];
        if pivot <= T::zero() || !pivot.is_finite() {
            return Err(FilterError::Factorisation { what });
        }
        let d = pivot.sqrt();
        column[0] = d;
        for c in &mut column[1..] {
            *c /= d;
        }
    }
    Ok(())
}

/// Lower-triangular L with `L Lᵀ = A` for a symmetric positive **semi**-definite `A`,
/// e.g. a covariance with a state known exactly (which [`validate_covariance`] admits
/// but [`cholesky`] refuses).
///
/// Cholesky–Banachiewicz recursion (Golub & Van Loan, *Matrix Computations*, 4th ed.,
/// Alg. 4.2.1) in which a pivot at or below `τ = √ε · max|A|` — a direction of zero
/// variance, to rounding — gives a zero column instead of a division by ~0. For a
/// positive-definite `A` whose pivots all exceed τ it is the ordinary factor.
/// Errors: [`FilterError::NonFinite`] for NaN/∞ entries, and
/// [`FilterError::NotPositiveDefinite`] when a pivot is below −τ or a zero pivot's
/// column does not vanish to τ (A is then not PSD).
pub fn psd_cholesky_factor<T: RealField + Copy, const N: usize>(
    a: &SMatrix<T, N, N>,
    what: &'static str,
) -> Result<SMatrix<T, N, N>, FilterError> {
    if !all_finite(a) {
        return Err(FilterError::NonFinite(what));
    }
    let tol = T::default_epsilon().sqrt() * a.amax();
    let mut l = SMatrix::<T, N, N>::zeros();
    for j in 0..N {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d > tol {
            let ljj = d.sqrt();
            l[(j, j)] = ljj;
            for i in (j + 1)..N {
                let mut r = a[(i, j)];
                for k in 0..j {
                    r -= l[(i, k)] * l[(j, k)];
                }
                l[(i, j)] = r / ljj;
            }
        } else if d >= -tol {
            // Zero variance along this direction: PSD requires the rest of the column
            // to vanish too; leave it zero.
            for i in (j + 1)..N {
                let mut r = a[(i, j)];
                for k in 0..j {
                    r -= l[(i, k)] * l[(j, k)];
                }
                if r.abs() > tol {
                    return Err(FilterError::NotPositiveDefinite { what });
                }
            }
        } else {
            return Err(FilterError::NotPositiveDefinite { what });
        }
    }
    Ok(l)
}

/// `P − K B` for an N×N P, an N×M K and an M×N B, as column updates
/// (`out[:, c] −= Σ_m K[:, m] B[m, c]`, each a contiguous N-vector, so the loop
/// vectorises), without forming the N×N product first, for a result that need not be
/// symmetric. The engines' covariance updates, whose results are, use
/// [`symmetric_update_mut`] (the same upper triangle at about half the cost).
pub fn low_rank_update<T, D, const N: usize>(
    p: &SMatrix<T, N, N>,
    k: &OMatrix<T, Const<N>, D>,
    b: &OMatrix<T, D, Const<N>>,
) -> SMatrix<T, N, N>
where
    T: RealField + Copy,
    D: Dim,
    DefaultAllocator: Allocator<Const<N>, D> + Allocator<D, Const<N>>,
{
    let mut out = *p;
    low_rank_update_mut(&mut out, k, b);
    out
}

/// [`low_rank_update`] in place: `P ← P − K B`.
pub fn low_rank_update_mut<T, D, const N: usize>(
    p: &mut SMatrix<T, N, N>,
    k: &OMatrix<T, Const<N>, D>,
    b: &OMatrix<T, D, Const<N>>,
) where
    T: RealField + Copy,
    D: Dim,
    DefaultAllocator: Allocator<Const<N>, D> + Allocator<D, Const<N>>,
{
    let m = b.nrows();
    let ks = k.as_slice();
    for (c, col) in p.as_mut_slice().chunks_exact_mut(N.max(1)).enumerate() {
        for j in 0..m {
            let bj = b[(j, c)];
            for (o, &kv) in col.iter_mut().zip(&ks[j * N..(j + 1) * N]) {
                *o -= kv * bj;
            }
        }
    }
}

/// The Kalman gain's product `K = (P Hᵀ) S⁻¹` for an N×D `P Hᵀ` and the D×D `S⁻¹`:
/// the same numbers as nalgebra's `p_ht * s_inv` — entry by entry `((a₀ b₀ + a₁ b₁) +
/// a₂ b₂) + …` in the order of the inner index, a product then a sum, never fused. In
/// f64 on an x86-64 CPU with AVX2 (checked once, at run time), for four to six rows
/// (a stacked update), the columns of K are formed on 4-vectors with those operations:
/// the same numbers to the bit (tested). Up to three rows nalgebra's fixed-size product
/// is as cheap.
#[inline(always)]
pub fn gain_product<T, D, const N: usize>(
    p_ht: &OMatrix<T, Const<N>, D>,
    s_inv: &OMatrix<T, D, D>,
) -> OMatrix<T, Const<N>, D>
where
    T: RealField + Copy,
    D: Dim,
    DefaultAllocator: Allocator<Const<N>, D> + Allocator<D, D>,
{
    #[cfg(target_arch = "x86_64")]
    if let Some(k) = avx::gain_product(p_ht, s_inv) {
        return k;
    }
    p_ht * s_inv
}

/// Joseph's `W = A Hᵀ − K R` with `A Hᵀ = P Hᵀ − K (H P Hᵀ)` (for the covariance update
/// `A − W Kᵀ`, `A = P − K H P`): `A Hᵀ` column by column, each entry's terms `K[i, j] (H P
/// Hᵀ)[j, c]` subtracted in the order of j, then `K R` as nalgebra's product forms it,
/// subtracted. For f64 on AVX2 and four to six rows, the same operations on 4-vectors:
/// the same numbers to the bit (tested).
#[inline(always)]
pub fn joseph_w<T, D, const N: usize>(
    p_ht: &OMatrix<T, Const<N>, D>,
    k: &OMatrix<T, Const<N>, D>,
    hph: &OMatrix<T, D, D>,
    r: &OMatrix<T, D, D>,
) -> OMatrix<T, Const<N>, D>
where
    T: RealField + Copy,
    D: Dim,
    DefaultAllocator: Allocator<Const<N>, D> + Allocator<D, D>,
{
    #[cfg(target_arch = "x86_64")]
    if let Some(w) = avx::joseph_w(p_ht, k, hph, r) {
        return w;
    }
    let mut a_ht = p_ht.clone();
    let n = N.max(1);
    for (j, k_j) in k.as_slice().chunks_exact(n).enumerate() {
        for (c, a_c) in a_ht.as_mut_slice().chunks_exact_mut(n).enumerate() {
            let b = hph[(j, c)];
            for (a, &kv) in a_c.iter_mut().zip(k_j) {
                *a -= kv * b;
            }
        }
    }
    a_ht - k * r
}

/// The covariance update `P ← P − K B − W Kᵀ` (the `W` term optional) for an N×N P,
/// N×M K and W and an M×N B, when the exact result is symmetric (the Kalman update
/// `P − K (H P)` at its own gain, and Joseph's `A − W Kᵀ`): the upper triangle is
/// formed by column updates over each column's leading rows (contiguous, so the loop
/// vectorises), then mirrored onto the lower one. About half the multiply–adds of
/// [`low_rank_update_mut`], and the result is exactly symmetric. The upper entries are
/// the same numbers [`low_rank_update_mut`] gives (the `K B` terms first, `m` in order).
/// The engines use [`symmetric_update_into`], which writes the result into a second
/// matrix.
pub fn symmetric_update_mut<T, D, const N: usize>(
    p: &mut SMatrix<T, N, N>,
    k: &OMatrix<T, Const<N>, D>,
    b: &OMatrix<T, D, Const<N>>,
    w: Option<&OMatrix<T, Const<N>, D>>,
) where
    T: RealField + Copy,
    D: Dim,
    DefaultAllocator: Allocator<Const<N>, D> + Allocator<D, Const<N>>,
{
    symmetric_update_portable(p, k, b, w);
    mirror_upper(p);
}

/// [`symmetric_update_mut`] of `p` written into `out` (every entry; `out`'s numbers
/// on entry are not read): the same numbers, without first copying P. In f64 on an
/// x86-64 CPU with AVX2 (checked once, at run time), up to six rows of B take a form
/// on 4-vectors that reads P and writes `out`: the same operations per entry, so the
/// same numbers to the bit.
pub fn symmetric_update_into<T, D, const N: usize>(
    p: &SMatrix<T, N, N>,
    out: &mut SMatrix<T, N, N>,
    k: &OMatrix<T, Const<N>, D>,
    b: &OMatrix<T, D, Const<N>>,
    w: Option<&OMatrix<T, Const<N>, D>>,
) where
    T: RealField + Copy,
    D: Dim,
    DefaultAllocator: Allocator<Const<N>, D> + Allocator<D, Const<N>>,
{
    #[cfg(target_arch = "x86_64")]
    let done = avx::symmetric_update(p, out, k, b, w);
    #[cfg(not(target_arch = "x86_64"))]
    let done = false;
    if !done {
        out.copy_from(p);
        symmetric_update_portable(out, k, b, w);
    }
    mirror_upper(out);
}

/// The upper triangle of [`symmetric_update_mut`] in portable code (any scalar, any
/// CPU); the caller mirrors it.
fn symmetric_update_portable<T, D, const N: usize>(
    p: &mut SMatrix<T, N, N>,
    k: &OMatrix<T, Const<N>, D>,
    b: &OMatrix<T, D, Const<N>>,
    w: Option<&OMatrix<T, Const<N>, D>>,
) where
    T: RealField + Copy,
    D: Dim,
    DefaultAllocator: Allocator<Const<N>, D> + Allocator<D, Const<N>>,
{
    let m = b.nrows();
    let ks = k.as_slice();
    let ws = w.map(|w| w.as_slice());
    for c in 0..N {
        let col = &mut p.as_mut_slice()[c * N..c * N + c + 1];
        // Each entry's subtractions run in the order of the two column updates (the
        // K B terms, then the W Kᵀ terms): in one pass for up to four rows of B.
        match m {
            1 => column_pass::<T, 1>(col, N, ks, core::array::from_fn(|j| b[(j, c)]), ws, c),
            2 => column_pass::<T, 2>(col, N, ks, core::array::from_fn(|j| b[(j, c)]), ws, c),
            3 => column_pass::<T, 3>(col, N, ks, core::array::from_fn(|j| b[(j, c)]), ws, c),
            4 => column_pass::<T, 4>(col, N, ks, core::array::from_fn(|j| b[(j, c)]), ws, c),
            // More rows: one single-term pass per row, the K B terms first.
            _ => {
                for j in 0..m {
                    column_pass::<T, 1>(col, N, &ks[j * N..], [b[(j, c)]], None, c);
                }
                if let Some(ws) = ws {
                    for j in 0..m {
                        column_pass::<T, 1>(col, N, &ws[j * N..], [ks[j * N + c]], None, c);
                    }
                }
            }
        }
    }
}

/// `A ← triu(A) + triu(A, 1)ᵀ`: the strict upper triangle copied onto the lower one,
/// for a symmetric result formed on its upper triangle only.
pub fn mirror_upper<T: RealField + Copy, const N: usize>(a: &mut SMatrix<T, N, N>) {
    for c in 0..N {
        for r in 0..c {
            a[(c, r)] = a[(r, c)];
        }
    }
}

/// One pass of [`symmetric_update_mut`] over the leading rows `col` of column `c`
/// for Q (≤ 4, known at compile time) rows of B: `col[i] −= Σ_q K[i, q] b_q`, then
/// `col[i] −= Σ_q W[i, q] K[c, q]`, each entry's subtractions in that order. `ks` and
/// `ws` are K and W column-major with `n` rows.
#[inline(always)]
fn column_pass<T: RealField + Copy, const Q: usize>(
    col: &mut [T],
    n: usize,
    ks: &[T],
    b: [T; Q],
    ws: Option<&[T]>,
    c: usize,
) {
    let len = col.len();
    let k: [&[T]; Q] = core::array::from_fn(|q| &ks[q * n..q * n + len]);
    let w: Option<([&[T]; Q], [T; Q])> = ws.map(|ws| {
        (
            core::array::from_fn(|q| &ws[q * n..q * n + len]),
            core::array::from_fn(|q| ks[q * n + c]),
        )
    });
    // Rows two at a time (adjacent entries of each column of K and W, so that the
    // pair's arithmetic maps onto one vector operation), then the odd last row.
    for pair in 0..len / 2 {
        let i = 2 * pair;
        let mut v = [col[i], col[i + 1]];
        for q in 0..Q {
            let kq = &k[q][i..i + 2];
            v[0] -= kq[0] * b[q];
            v[1] -= kq[1] * b[q];
        }
        if let Some((w, kc)) = &w {
            for q in 0..Q {
                let wq = &w[q][i..i + 2];
                v[0] -= wq[0] * kc[q];
                v[1] -= wq[1] * kc[q];
            }
        }
        col[i] = v[0];
        col[i + 1] = v[1];
    }
    if len % 2 == 1 {
        let i = len - 1;
        let mut v = col[i];
        for q in 0..Q {
            v -= k[q][i] * b[q];
        }
        if let Some((w, kc)) = &w {
            for q in 0..Q {
                v -= w[q][i] * kc[q];
            }
        }
        col[i] = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix2;

    /// `triu(A) + triu(A, 1)ᵀ` entry by entry, at sizes from 1 to 24, in f64 and f32.
    #[test]
    fn mirror_upper_copies_the_upper_triangle() {
        fn check<const N: usize>() {
            let a =
                SMatrix::<f64, N, N>::from_fn(|i, j| ((i * N + j) as f64 * 0.73).sin() + (i as f64) * 10.0);
            let mut m = a;
            mirror_upper(&mut m);
            let expected = SMatrix::<f64, N, N>::from_fn(|i, j| if i <= j { a[(i, j)] } else { a[(j, i)] });
            assert_eq!(m, expected, "N = {N}");
            let a32 = a.cast::<f32>();
            let mut m32 = a32;
            mirror_upper(&mut m32);
            assert_eq!(m32, expected.cast::<f32>(), "f32, N = {N}");
        }
        check::<1>();
        check::<2>();
        check::<3>();
        check::<4>();
        check::<5>();
        check::<7>();
        check::<8>();
        check::<9>();
        check::<12>();
        check::<15>();
        check::<16>();
        check::<17>();
        check::<24>();
    }

    #[test]
    fn symmetrize_is_the_mean_with_the_transpose_exactly() {
        let a = SMatrix::<f64, 7, 7>::from_fn(|i, j| {
            ((i * 7 + j) as f64 * 1.37).sin() * 10f64.powi(j as i32 - 3)
        });
        let reference = (a + a.transpose()) * 0.5;
        assert_eq!(symmetrize(&a), reference);
        let mut b = a;
        symmetrize_mut(&mut b);
        assert_eq!(b, reference);
    }

    fn check_cholesky_factor<const N: usize>(seed: f64) {
        // D (G Gᵀ + I/2) D with scales D over four decades, as a covariance has.
        let g = SMatrix::<f64, N, N>::from_fn(|i, j| ((i * 13 + j * 7) as f64 * seed).sin());
        let d = SMatrix::<f64, N, N>::from_fn(|i, j| if i == j { 10f64.powi(i as i32 % 4 - 2) } else { 0.0 });
        let a = d * (g * g.transpose() + SMatrix::<f64, N, N>::identity() * 0.5) * d;
        let reference = Cholesky::new(a).unwrap().unpack();
        // The dispatched factor (the vector form where the CPU has it) and the portable
        // one.
        let mut portable = SMatrix::<f64, N, N>::zeros();
        cholesky_factor_portable(&mut portable, &a, "A").unwrap();
        for l in [cholesky_factor(&a, "A").unwrap(), portable] {
            check_factor(&l, &reference, &a);
        }
    }

    fn check_factor<const N: usize>(
        l: &SMatrix<f64, N, N>,
        reference: &SMatrix<f64, N, N>,
        a: &SMatrix<f64, N, N>,
    ) {
        for c in 0..N {
            for r in 0..N {
                if r < c {
                    assert_eq!(l[(r, c)], 0.0, "N = {N}: upper entry ({r}, {c})");
                } else {
                    let scale = reference.column(c).amax();
                    assert!(
                        (l[(r, c)] - reference[(r, c)]).abs() <= 1e-12 * scale,
                        "N = {N}: ({r}, {c}) {} against nalgebra's {}",
                        l[(r, c)],
                        reference[(r, c)]
                    );
                }
            }
        }
        let rebuilt = l * l.transpose();
        assert!((rebuilt - a).amax() <= 1e-13 * a.amax(), "N = {N}");
    }

    #[test]
    fn cholesky_factor_is_nalgebras_to_rounding_and_refuses_what_it_cannot_factor() {
        for seed in [0.31, 0.77, 1.9] {
            check_cholesky_factor::<1>(seed);
            check_cholesky_factor::<3>(seed);
            check_cholesky_factor::<15>(seed);
            check_cholesky_factor::<16>(seed);
        }
        // Only the lower triangle is read.
        let a = Matrix2::new(4.0, f64::MAX, 2.0, 5.0);
        assert_eq!(
            cholesky_factor(&a, "A").unwrap(),
            Matrix2::new(2.0, 0.0, 1.0, 2.0)
        );
        for (bad, error) in [
            (
                Matrix2::new(1.0, 2.0, 2.0, 1.0),
                FilterError::Factorisation { what: "A" },
            ),
            (
                Matrix2::new(1.0, 1.0, 1.0, 1.0),
                FilterError::Factorisation { what: "A" },
            ),
            (
                Matrix2::new(-1.0, 0.0, 0.0, 1.0),
                FilterError::Factorisation { what: "A" },
            ),
            (Matrix2::new(1.0, 0.0, f64::NAN, 1.0), FilterError::NonFinite("A")),
        ] {
            assert_eq!(cholesky_factor(&bad, "A"), Err(error.clone()), "{bad}");
            if error != FilterError::NonFinite("A") {
                let mut l = Matrix2::zeros();
                assert_eq!(cholesky_factor_portable(&mut l, &bad, "A"), Err(error), "{bad}");
            }
        }
        // A pivot that fails past the first vector of four rows.
        let mut late = SMatrix::<f64, 15, 15>::identity();
        late[(13, 13)] = -1e-3;
        for l in [cholesky_factor(&late, "A"), {
            let mut l = SMatrix::zeros();
            cholesky_factor_portable(&mut l, &late, "A").map(|()| l)
        }] {
            assert_eq!(l, Err(FilterError::Factorisation { what: "A" }));
        }
    }

    fn check_symmetric_update<const N: usize, const M: usize>() {
        let f = |i: usize, j: usize, s: f64| ((i * 13 + j * 7) as f64 * s).sin();
        let a = SMatrix::<f64, N, N>::from_fn(|i, j| f(i, j, 0.31));
        let p = a * a.transpose();
        let k = SMatrix::<f64, N, M>::from_fn(|i, j| f(i, j, 0.77));
        let b = SMatrix::<f64, M, N>::from_fn(|i, j| f(i, j, 1.9));
        let w = SMatrix::<f64, N, M>::from_fn(|i, j| f(i, j, 2.3));
        for second in [false, true] {
            let mut full = p;
            low_rank_update_mut(&mut full, &k, &b);
            if second {
                low_rank_update_mut(&mut full, &w, &k.transpose());
            }
            // The dispatched update (the vector form where the CPU has it) and the
            // portable one.
            // Over stale numbers, which must all be overwritten.
            let mut sym = SMatrix::<f64, N, N>::repeat(f64::NAN);
            symmetric_update_into(&p, &mut sym, &k, &b, second.then_some(&w));
            let mut portable = p;
            symmetric_update_mut(&mut portable, &k, &b, second.then_some(&w));
            for c in 0..N {
                for r in 0..=c {
                    for (form, y) in [("dispatched", &sym), ("portable", &portable)] {
                        assert_eq!(
                            y[(r, c)],
                            full[(r, c)],
                            "{form}, N = {N}, M = {M}: ({r}, {c}), second term {second}"
                        );
                        assert_eq!(
                            y[(c, r)],
                            full[(r, c)],
                            "{form}, N = {N}, M = {M}: mirror of ({r}, {c})"
                        );
                    }
                }
            }
        }
    }

    fn check_small_products<const N: usize, const D: usize>() {
        let f =
            |i: usize, j: usize, s: f64| ((i * 11 + j * 5) as f64 * s).sin() * 10f64.powi((i % 5) as i32 - 2);
        let p_ht = SMatrix::<f64, N, D>::from_fn(|i, j| f(i, j, 0.37));
        let s_inv = SMatrix::<f64, D, D>::from_fn(|i, j| f(i, j, 1.3));
        let hph = SMatrix::<f64, D, D>::from_fn(|i, j| f(i, j, 2.1));
        let r = SMatrix::<f64, D, D>::from_fn(|i, j| f(i, j, 0.9));
        // nalgebra's product, and the Joseph term as the EKF formed it before.
        let k = p_ht * s_inv;
        assert_eq!(gain_product(&p_ht, &s_inv), k, "gain, N = {N}, D = {D}");
        let mut a_ht = p_ht;
        for j in 0..D {
            for c in 0..D {
                for i in 0..N {
                    a_ht[(i, c)] -= k[(i, j)] * hph[(j, c)];
                }
            }
        }
        let want = a_ht - k * r;
        assert_eq!(joseph_w(&p_ht, &k, &hph, &r), want, "Joseph W, N = {N}, D = {D}");
    }

    /// The gain product and Joseph's W are nalgebra's and the loop's numbers to the
    /// bit: at one to three and seven rows (the portable form) and at the vector form's
    /// four to six, with its overlapping last vector of rows (N = 7, 15) and without
    /// (N = 16), and below its four rows of state (N = 3).
    #[test]
    fn small_products_are_the_portable_numbers() {
        fn sizes<const D: usize>() {
            check_small_products::<3, D>();
            check_small_products::<7, D>();
            check_small_products::<15, D>();
            check_small_products::<16, D>();
        }
        sizes::<1>();
        sizes::<2>();
        sizes::<3>();
        sizes::<4>();
        sizes::<5>();
        sizes::<6>();
        sizes::<7>();
    }

    /// The upper triangle is the full update's to the bit, for every pass width and
    /// for sizes with and without a scalar tail in the vector form.
    #[test]
    fn symmetric_update_is_the_upper_triangle_of_the_full_update_mirrored() {
        fn sizes<const M: usize>() {
            check_symmetric_update::<3, M>();
            check_symmetric_update::<7, M>();
            check_symmetric_update::<15, M>();
            check_symmetric_update::<16, M>();
        }
        sizes::<1>();
        sizes::<2>();
        sizes::<3>();
        sizes::<4>();
        sizes::<5>();
        sizes::<6>();
        sizes::<7>();
    }

    /// A single NaN or infinity anywhere is caught, in the chunks and in the remainder,
    /// and in the small matrices tested entry by entry.
    #[test]
    fn all_finite_catches_every_position() {
        fn check<const R: usize, const C: usize>() {
            let a = SMatrix::<f64, R, C>::from_fn(|i, j| (i as f64 - 2.5) * 1e300 + j as f64);
            assert!(all_finite(&a));
            let large = R * C >= 16;
            assert!(!large || all_finite_portable(&a));
            for k in 0..R * C {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let mut b = a;
                    b.as_mut_slice()[k] = bad;
                    assert!(!all_finite(&b), "{R}×{C}: {bad} at {k}");
                    assert!(
                        !large || !all_finite_portable(&b),
                        "{R}×{C}, portable: {bad} at {k}"
                    );
                }
            }
        }
        // The vector form's groups of four vectors, its last vectors and its scalar
        // tail; the portable form's chunks and remainder.
        check::<15, 15>();
        check::<16, 1>();
        check::<17, 1>();
        check::<5, 5>();
        check::<4, 7>();
        check::<3, 7>();
        check::<4, 4>();
        check::<3, 5>();
        check::<3, 3>();
        check::<1, 1>();
    }

    #[test]
    fn validation_catches_each_defect() {
        let good = Matrix2::new(2.0, 0.5, 0.5, 1.0);
        assert!(validate_covariance(&good, "P").is_ok());
        let semidef = Matrix2::new(1.0, 1.0, 1.0, 1.0);
        assert!(validate_covariance(&semidef, "P").is_ok());
        assert!(matches!(
            validate_covariance(&Matrix2::new(1.0, 0.5, 0.4, 1.0), "P"),
            Err(FilterError::NotSymmetric { what: "P", .. })
        ));
        assert!(matches!(
            validate_covariance(&Matrix2::new(1.0, 2.0, 2.0, 1.0), "P"),
            Err(FilterError::NotPositiveDefinite { what: "P" })
        ));
        assert!(matches!(
            validate_covariance(&Matrix2::new(f64::NAN, 0.0, 0.0, 1.0), "R"),
            Err(FilterError::NonFinite("R"))
        ));
        assert!(matches!(
            cholesky(&Matrix2::new(1.0, 2.0, 2.0, 1.0), "S"),
            Err(FilterError::Factorisation { what: "S" })
        ));
    }

    #[test]
    fn psd_factor_handles_singular_and_refuses_indefinite() {
        use nalgebra::Matrix3;
        // Rank 2: the middle state known exactly.
        let a = Matrix3::new(4.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 5.0);
        let l = psd_cholesky_factor(&a, "P").unwrap();
        assert!((l * l.transpose() - a).amax() < 1e-14);
        assert_eq!(l, l.lower_triangle());
        // Positive definite: the ordinary Cholesky factor.
        let pd = Matrix3::new(4.0, 1.0, 2.0, 1.0, 3.0, 0.5, 2.0, 0.5, 5.0);
        let l = psd_cholesky_factor(&pd, "P").unwrap();
        assert!((l - cholesky(&pd, "P").unwrap().unpack()).amax() < 1e-14);
        assert!(matches!(
            psd_cholesky_factor(&Matrix2::new(1.0, 2.0, 2.0, 1.0), "P"),
            Err(FilterError::NotPositiveDefinite { what: "P" })
        ));
        // A zero pivot with a non-zero column below it is not PSD.
        assert!(matches!(
            psd_cholesky_factor(&Matrix2::new(0.0, 1.0, 1.0, 1.0), "P"),
            Err(FilterError::NotPositiveDefinite { what: "P" })
        ));
        assert!(matches!(
            psd_cholesky_factor(&Matrix2::new(f64::NAN, 0.0, 0.0, 1.0), "P"),
            Err(FilterError::NonFinite("P"))
        ));
        assert_eq!(
            psd_cholesky_factor(&Matrix2::<f64>::zeros(), "P").unwrap(),
            Matrix2::zeros()
        );
    }
}
