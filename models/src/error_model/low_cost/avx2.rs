//! The fused kernel of the low-cost step in f64 on 4-wide AVX2/FMA vectors, chosen at
//! run time (pulp's `V3` token, which checks the CPU once) for `f64`; other scalars and
//! CPUs take the portable 3×3 block kernel. The numbers are those of the block kernel
//! to rounding (the products are fused multiply–adds and summed in another order;
//! tested against it to 1e-13 of each entry's scale `√(Y_ii Y_jj)`, and exactly
//! symmetric).
//!
//! # Layout
//! With `Φ = I + E` (E holds the blocks of the module documentation, and
//! `Φ_bb − 1` on the bias diagonals, exact in floating point) and P' = P + ½Q_cΔt
//! (second order; P for the first), each column of P' is held padded to 16 entries, so
//! that it is four vectors of rows 0–3, 4–7, 8–11 and 12–15.
//!
//! Row by row, i = 0…14 (row i of Y needs only row i of M, so M is never held whole):
//! 1. Row i of `M = Φ P'`: P' is symmetric, so it is the combination
//!    `Σ_k Φ_ik P'_{:,k}` of P's padded columns, with Φ_ik broadcast (at most 9 terms).
//! 2. Row i of `Y = M Φᵀ`: `Y_i,: = M_i,: + Σ_k M_ik E_{:,k}ᵀ` over the 12 non-zero
//!    columns of E (padded like P'), only over the vectors that hold entries j ≥ i. It
//!    is stored as the lower part of column i of the output (rows i–14).
//!
//! Then the rest of Q_c is added to the diagonal blocks, and the strict upper triangle
//! is copied from the lower one by 4×4 tiles (transposed off the diagonal, blended on
//! it): exactly symmetric, every entry written.
//!
//! The products of steps 1 and 2 are 4-vector operations (fused multiply–adds; the
//! bias rows of M plain products), and no 3×3 block is formed.

use core::any::Any;

use nalgebra::{RealField, SMatrix};
use pulp::{f64x4, x86::V3};

use super::{StepBlocks, N};

/// A column (or row) padded to 16 entries: four 4-vectors (rows 0–3, 4–7, 8–11, 12–15).
type Padded = [f64x4; 4];

const Z: f64x4 = f64x4(0.0, 0.0, 0.0, 0.0);

/// Runs the vector kernel when `T` is `f64` and the CPU has AVX2 and FMA; returns
/// whether it did (`out` is then every entry of `Φ P Φᵀ + Q_d`, else untouched).
pub(super) fn fused_kernel<T: RealField + Copy>(
    k: &StepBlocks<T>,
    p: &SMatrix<T, N, N>,
    out: &mut SMatrix<T, N, N>,
) -> bool {
    let (Some(k), Some(p)) = (
        (k as &dyn Any).downcast_ref::<StepBlocks<f64>>(),
        (p as &dyn Any).downcast_ref::<SMatrix<f64, N, N>>(),
    ) else {
        return false;
    };
    let Some(out) = (out as &mut dyn Any).downcast_mut::<SMatrix<f64, N, N>>() else {
        return false;
    };
    let Some(simd) = V3::try_new() else {
        return false;
    };
    if k.second {
        simd.vectorize(Kernel::<true> { simd, k, p, out });
    } else {
        simd.vectorize(Kernel::<false> { simd, k, p, out });
    }
    true
}

/// The kernel's arguments; `call` runs inside `V3::vectorize`, compiled for AVX2/FMA
/// (everything it calls is inlined into it, hence `inline(always)` throughout).
struct Kernel<'a, const SECOND: bool> {
    simd: V3,
    k: &'a StepBlocks<f64>,
    p: &'a SMatrix<f64, N, N>,
    out: &'a mut SMatrix<f64, N, N>,
}

impl<const SECOND: bool> pulp::NullaryFnOnce for Kernel<'_, SECOND> {
    type Output = ();

    #[inline(always)]
    fn call(self) {
        kernel::<SECOND>(self.simd, self.k, self.p, self.out);
    }
}

/// The entries of a padded column.
#[inline(always)]
fn lanes(a: &Padded) -> &[f64; 16] {
    pulp::bytemuck::cast_ref(a)
}

/// Column c of a 15×15 matrix, padded with a zero.
#[inline(always)]
fn padded(c: &[f64; N]) -> Padded {
    [
        f64x4(c[0], c[1], c[2], c[3]),
        f64x4(c[4], c[5], c[6], c[7]),
        f64x4(c[8], c[9], c[10], c[11]),
        f64x4(c[12], c[13], c[14], 0.0),
    ]
}

/// `base + Σ w_t x_t` over padded columns.
#[inline(always)]
fn combination<const K: usize>(simd: V3, base: &Padded, terms: [(f64, &Padded); K]) -> Padded {
    let mut acc = *base;
    for (w, x) in terms {
        let w = simd.splat_f64x4(w);
        for q in 0..4 {
            acc[q] = simd.mul_add_f64x4(w, x[q], acc[q]);
        }
    }
    acc
}

/// Column K of P' (module documentation): P's, plus `h Q_c` in the diagonal blocks.
#[inline(always)]
fn p_col<const K: usize, const SECOND: bool>(k: &StepBlocks<f64>, p: &SMatrix<f64, N, N>, h: f64) -> Padded {
    let mut col = padded(&p.data.0[K]);
    if SECOND && K >= 3 {
        let (b, j) = (K / 3, K % 3);
        let entries: &mut [f64; 16] = pulp::bytemuck::cast_mut(&mut col);
        match b {
            1 => (0..3).for_each(|i| entries[3 + i] += k.q_v[(i, j)] * h),
            2 => (0..3).for_each(|i| entries[6 + i] += k.q_phi[(i, j)] * h),
            3 => entries[K] += k.q_a[j] * h,
            _ => entries[K] += k.q_g[j] * h,
        }
    }
    col
}

/// Row I of `M = Φ P'` (step 1): `Σ_k Φ_Ik P'_{:,k}`, P' symmetric.
#[inline(always)]
fn m_row<const I: usize, const SECOND: bool>(simd: V3, k: &StepBlocks<f64>, pp: &[Padded; N]) -> Padded {
    let i = I % 3;
    // The skew-symmetric Φ_pφ, Φ_vφ have a zero diagonal: the two other columns.
    let (m1, m2) = ((i + 1) % 3, (i + 2) % 3);
    match I / 3 {
        0 if SECOND => combination(
            simd,
            &pp[I],
            [
                (k.dt, &pp[3 + i]),
                (k.p_phi[(i, m1)], &pp[6 + m1]),
                (k.p_phi[(i, m2)], &pp[6 + m2]),
                (k.p_ba[(i, 0)], &pp[9]),
                (k.p_ba[(i, 1)], &pp[10]),
                (k.p_ba[(i, 2)], &pp[11]),
            ],
        ),
        0 => combination(simd, &pp[I], [(k.dt, &pp[3 + i])]),
        1 => {
            let acc = combination(
                simd,
                &pp[I],
                [
                    (k.v_phi[(i, m1)], &pp[6 + m1]),
                    (k.v_phi[(i, m2)], &pp[6 + m2]),
                    (k.v_ba[(i, 0)], &pp[9]),
                    (k.v_ba[(i, 1)], &pp[10]),
                    (k.v_ba[(i, 2)], &pp[11]),
                ],
            );
            if SECOND {
                combination(
                    simd,
                    &acc,
                    [
                        (k.v_bg[(i, 0)], &pp[12]),
                        (k.v_bg[(i, 1)], &pp[13]),
                        (k.v_bg[(i, 2)], &pp[14]),
                    ],
                )
            } else {
                acc
            }
        }
        2 => combination(
            simd,
            &pp[I],
            [
                (k.phi_bg[(i, 0)], &pp[12]),
                (k.phi_bg[(i, 1)], &pp[13]),
                (k.phi_bg[(i, 2)], &pp[14]),
            ],
        ),
        b => {
            let d = simd.splat_f64x4(if b == 3 { k.diag_a[i] } else { k.diag_g[i] });
            // (A loop, not a closure: closures are not compiled for the caller's
            // target features.)
            let mut row = pp[I];
            for x in row.iter_mut() {
                *x = simd.mul_f64x4(d, *x);
            }
            row
        }
    }
}

/// Rows 0–7 of column m of a block column of E whose δp block (second order only) is
/// `p` and δv block is `v`.
#[inline(always)]
fn pv_rows(p: &nalgebra::Matrix3<f64>, v: &nalgebra::Matrix3<f64>, m: usize, second: bool) -> [f64x4; 2] {
    let s = |x: f64| if second { x } else { 0.0 };
    [
        f64x4(s(p[(0, m)]), s(p[(1, m)]), s(p[(2, m)]), v[(0, m)]),
        f64x4(v[(1, m)], v[(2, m)], 0.0, 0.0),
    ]
}

/// Column K of E = Φ − I, padded (zero for K < 3).
#[inline(always)]
fn e_col<const K: usize, const SECOND: bool>(k: &StepBlocks<f64>) -> Padded {
    let m = K % 3;
    let s = |x: f64| if SECOND { x } else { 0.0 };
    match K / 3 {
        1 => {
            let mut c = [Z; 4];
            pulp::bytemuck::cast_mut::<Padded, [f64; 16]>(&mut c)[m] = k.dt;
            c
        }
        2 => {
            let [v0, v1] = pv_rows(&k.p_phi, &k.v_phi, m, SECOND);
            [v0, v1, Z, Z]
        }
        3 => {
            let [v0, v1] = pv_rows(&k.p_ba, &k.v_ba, m, SECOND);
            let mut c = [v0, v1, Z, Z];
            pulp::bytemuck::cast_mut::<Padded, [f64; 16]>(&mut c)[K] = k.diag_a[m] - 1.0;
            c
        }
        4 => {
            let mut c = [
                f64x4(0.0, 0.0, 0.0, s(k.v_bg[(0, m)])),
                f64x4(
                    s(k.v_bg[(1, m)]),
                    s(k.v_bg[(2, m)]),
                    k.phi_bg[(0, m)],
                    k.phi_bg[(1, m)],
                ),
                f64x4(k.phi_bg[(2, m)], 0.0, 0.0, 0.0),
                Z,
            ];
            pulp::bytemuck::cast_mut::<Padded, [f64; 16]>(&mut c)[K] = k.diag_g[m] - 1.0;
            c
        }
        _ => [Z; 4],
    }
}

/// Whether vector q of column k of E can be non-zero (module documentation).
#[inline(always)]
const fn e_nonzero(k: usize, second: bool, q: usize) -> bool {
    match k {
        3..=5 => q == 0,
        6..=8 => q <= 1,
        9..=11 => q <= 2,
        12..=14 => q >= 1 || second,
        _ => false,
    }
}

/// Row I of `Y = M Φᵀ` over the vectors holding entries j ≥ I (step 2), stored in
/// column I of `out` (the rows above I in its first vector are rewritten by the
/// mirror).
#[inline(always)]
fn y_row<const I: usize, const SECOND: bool>(
    simd: V3,
    mi: &Padded,
    ec: &[Padded; N],
    out: &mut [[f64; N]; N],
) {
    let q0 = I / 4;
    let mut acc = *mi;
    let m = lanes(mi);
    for (kk, e) in ec.iter().enumerate().skip(3) {
        let w = simd.splat_f64x4(m[kk]);
        for q in q0..4 {
            if e_nonzero(kk, SECOND, q) {
                acc[q] = simd.mul_add_f64x4(w, e[q], acc[q]);
            }
        }
    }
    let col = &mut out[I];
    for (q, a) in acc.iter().enumerate().skip(q0) {
        if q < 3 {
            col[4 * q..4 * q + 4].copy_from_slice(&[a.0, a.1, a.2, a.3]);
        } else {
            col[12..15].copy_from_slice(&[a.0, a.1, a.2]);
        }
    }
}

#[inline(always)]
fn kernel<const SECOND: bool>(
    simd: V3,
    k: &StepBlocks<f64>,
    p: &SMatrix<f64, N, N>,
    out: &mut SMatrix<f64, N, N>,
) {
    let dt = k.dt;
    // The diagonal blocks of Q_c scaled: h before the products, s after (h + s = Δt).
    let (h, s) = if SECOND { (0.5 * dt, 0.5 * dt) } else { (0.0, dt) };
    macro_rules! each {
        ($f:ident, $($c:literal)*) => { [$($f!($c)),*] };
    }
    macro_rules! p_col {
        ($c:literal) => {
            p_col::<$c, SECOND>(k, p, h)
        };
    }
    macro_rules! e_col {
        ($c:literal) => {
            e_col::<$c, SECOND>(k)
        };
    }
    let pp: [Padded; N] = each!(p_col, 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14);
    let ec: [Padded; N] = each!(e_col, 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14);

    // Row by row: row I of M = Φ P' (step 1), then row I of Y from it (step 2), the
    // lower part of column I.
    let o = &mut out.data.0;
    macro_rules! rows {
        ($($i:literal)*) => { $( {
            let mi = m_row::<$i, SECOND>(simd, k, &pp);
            y_row::<$i, SECOND>(simd, &mi, &ec, o);
        } )* };
    }
    rows!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14);

    // Step 3: the rest of Q_c on the diagonal blocks (lower parts), then the mirror.
    for c in 0..3 {
        for r in c..3 {
            o[3 + c][3 + r] += k.q_v[(r, c)] * s;
            o[6 + c][6 + r] += k.q_phi[(r, c)] * s;
        }
        o[9 + c][9 + c] += k.q_a[c] * s;
        o[12 + c][12 + c] += k.q_g[c] * s;
    }
    mirror_lower(simd, out.as_mut_slice());
}

/// Four entries of the column-major 15×15 `m` from flat index `i` (row `i % 15` of
/// column `i / 15` on; the fourth may be the next column's first).
#[inline(always)]
fn load4(m: &[f64], i: usize) -> core::arch::x86_64::__m256d {
    let a: [f64; 4] = m[i..i + 4].try_into().unwrap_or_default();
    pulp::cast(a)
}

#[inline(always)]
fn store4(m: &mut [f64], i: usize, v: core::arch::x86_64::__m256d) {
    let a: [f64; 4] = pulp::cast(v);
    m[i..i + 4].copy_from_slice(&a);
}

/// Flat index of entry (r, c) of a column-major 15×15 matrix.
#[inline(always)]
const fn at(r: usize, c: usize) -> usize {
    N * c + r
}

/// Rows `r0..r0 + 4` of columns `c0..c0 + 4`, a vector a column.
#[inline(always)]
fn load_tile(m: &[f64], r0: usize, c0: usize) -> [core::arch::x86_64::__m256d; 4] {
    [
        load4(m, at(r0, c0)),
        load4(m, at(r0, c0 + 1)),
        load4(m, at(r0, c0 + 2)),
        load4(m, at(r0, c0 + 3)),
    ]
}

/// The 4×4 transpose of the rows `a`.
#[inline(always)]
fn transpose4(simd: V3, a: [core::arch::x86_64::__m256d; 4]) -> [core::arch::x86_64::__m256d; 4] {
    let x = simd.avx;
    let t0 = x._mm256_unpacklo_pd(a[0], a[1]);
    let t1 = x._mm256_unpackhi_pd(a[0], a[1]);
    let t2 = x._mm256_unpacklo_pd(a[2], a[3]);
    let t3 = x._mm256_unpackhi_pd(a[2], a[3]);
    [
        x._mm256_permute2f128_pd::<0x20>(t0, t2),
        x._mm256_permute2f128_pd::<0x20>(t1, t3),
        x._mm256_permute2f128_pd::<0x31>(t0, t2),
        x._mm256_permute2f128_pd::<0x31>(t1, t3),
    ]
}

/// The strict upper triangle of the column-major 15×15 `m` (225 entries) copied from
/// its lower one, by 4×4 tiles: the tiles above the diagonal are the transposes of
/// those below, the diagonal tiles blend their transpose above the diagonal (the last,
/// 3×3, by entries).
#[inline(always)]
fn mirror_lower(simd: V3, m: &mut [f64]) {
    for bi in 0..3 {
        for bj in bi + 1..4 {
            let r = transpose4(simd, load_tile(m, 4 * bj, 4 * bi));
            for (u, v) in r.into_iter().enumerate() {
                if 4 * bj + u < N {
                    store4(m, at(4 * bi, 4 * bj + u), v);
                }
            }
        }
        let b = 4 * bi;
        let a = load_tile(m, b, b);
        let r = transpose4(simd, a);
        let x = simd.avx;
        store4(m, at(b, b + 1), x._mm256_blend_pd::<0b0001>(a[1], r[1]));
        store4(m, at(b, b + 2), x._mm256_blend_pd::<0b0011>(a[2], r[2]));
        store4(m, at(b, b + 3), x._mm256_blend_pd::<0b0111>(a[3], r[3]));
    }
    m[at(12, 13)] = m[at(13, 12)];
    m[at(12, 14)] = m[at(14, 12)];
    m[at(13, 14)] = m[at(14, 13)];
}

#[cfg(test)]
mod tests {
    use super::super::{fused_kernel as block_kernel, step_blocks};
    use super::*;
    use crate::error_model::dynamics::Linearisation;
    use crate::error_model::{BiasModel, ImuNoise};
    use crate::position::GeodeticPosition;
    use nalgebra::Vector3;
    use proptest::prelude::*;

    fn lin(f: [f64; 3], rot: [f64; 3], dt: f64) -> Linearisation<f64> {
        Linearisation {
            c_bn: *nalgebra::Rotation3::new(Vector3::from(rot)).matrix(),
            f_n: Vector3::from(f),
            omega_ib_b: Vector3::zeros(),
            f_ib_b: Vector3::zeros(),
            v_n: Vector3::zeros(),
            position: GeodeticPosition::new(0.9, 0.1, 50.0),
            dt,
        }
    }

    /// Gauss–Markov biases (a non-unit Φ diagonal) or random walks.
    fn noise(tau: Option<f64>) -> ImuNoise<f64> {
        let (gyro_bias, accel_bias) = match tau {
            Some(tau) => (
                BiasModel::GaussMarkov {
                    sigma: Vector3::repeat(1e-3),
                    tau: Vector3::new(tau, 2.0 * tau, 0.5 * tau),
                },
                BiasModel::GaussMarkov {
                    sigma: Vector3::repeat(0.02),
                    tau: Vector3::new(0.5 * tau, tau, 3.0 * tau),
                },
            ),
            None => (
                BiasModel::RandomWalk {
                    density: Vector3::repeat(1e-4),
                },
                BiasModel::RandomWalk {
                    density: Vector3::repeat(1e-3),
                },
            ),
        };
        ImuNoise {
            gyro_arw: Vector3::new(2e-3, 3e-3, 2.5e-3),
            accel_vrw: Vector3::new(0.02, 0.03, 0.025),
            gyro_bias,
            accel_bias,
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// The vector kernel against the block kernel on random steps and covariances,
        /// both discretisations: the same to rounding, exactly symmetric, every entry
        /// written.
        #[test]
        fn matches_the_block_kernel(
            f in prop::array::uniform3(-30.0..30.0f64),
            rot in prop::array::uniform3(-3.0..3.0f64),
            dt in 1e-4..0.05f64,
            tau in prop::option::of(1.0..1e4f64),
            l in prop::collection::vec(-1.0..1.0f64, N * N),
            scale in prop::array::uniform5(-8.0..2.0f64),
            second in any::<bool>(),
        ) {
            if V3::try_new().is_none() {
                eprintln!("skipped: this CPU has no AVX2/FMA, the vector kernel cannot run here");
                return Ok(());
            }
            let kb = step_blocks(second, &lin(f, rot, dt), &noise(tau)).unwrap();
            // A random covariance, its block scales spread over ten orders of magnitude.
            let d = SMatrix::<f64, N, N>::from_fn(|i, j| l[N * j + i] * 10f64.powf(scale[i / 3]));
            let p = d * d.transpose();
            let p = (p + p.transpose()) * 0.5;
            let mut block = SMatrix::<f64, N, N>::from_element(f64::NAN);
            block_kernel(&kb, &p, &mut block);
            let mut vector = SMatrix::<f64, N, N>::from_element(f64::NAN);
            prop_assert!(fused_kernel(&kb, &p, &mut vector));
            prop_assert_eq!(vector, vector.transpose());
            // Entry by entry, against the scale of its row and column.
            for i in 0..N {
                for j in 0..N {
                    let tol = 1e-13 * (block[(i, i)] * block[(j, j)]).sqrt().max(block.amax() * 1e-6);
                    prop_assert!(
                        (vector[(i, j)] - block[(i, j)]).abs() <= tol,
                        "({}, {}): {} against {} (second order {})", i, j, vector[(i, j)], block[(i, j)], second
                    );
                }
            }
        }
    }

    #[test]
    fn other_scalars_take_the_block_kernel() {
        let kb = step_blocks(true, &lin([0.1, 0.2, -9.8], [0.1, 0.2, 0.3], 0.01), &noise(None)).unwrap();
        let kb32 = StepBlocks::<f32> {
            second: kb.second,
            dt: kb.dt as f32,
            s_p_phi: kb.s_p_phi.cast(),
            s_v_phi: kb.s_v_phi.cast(),
            p_phi: kb.p_phi.cast(),
            p_ba: kb.p_ba.cast(),
            v_phi: kb.v_phi.cast(),
            v_ba: kb.v_ba.cast(),
            v_bg: kb.v_bg.cast(),
            phi_bg: kb.phi_bg.cast(),
            diag_a: kb.diag_a.cast(),
            diag_g: kb.diag_g.cast(),
            q_v: kb.q_v.cast(),
            q_phi: kb.q_phi.cast(),
            q_a: kb.q_a.cast(),
            q_g: kb.q_g.cast(),
        };
        let p = SMatrix::<f32, N, N>::identity();
        let mut out = SMatrix::<f32, N, N>::zeros();
        assert!(!fused_kernel(&kb32, &p, &mut out));
        assert_eq!(out, SMatrix::<f32, N, N>::zeros());
    }
}
