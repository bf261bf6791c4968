//! The covariance step `P ← Φ P Φᵀ + Q_d`: the dense reference and two
//! structure-exploiting versions for the INS error transition.
//!
//! # Structure of Φ
//! The 15-state Φ of [`PhiAngleModel`](super::PhiAngleModel) has bias rows
//! `[0 0 0 D_a 0]`, `[0 0 0 0 D_g]` (diagonal: `e^{−Δt/τ}` or 1), and with the
//! low-cost terms
//!
//! ```text
//! δp: [I   IΔt   X   X   X]      (X: dense 3×3; with the second-order Φ the δp–δb_g
//! δv: [0   I     X   X   X]       block is zero, with Van Loan it is ⅙[f×]ĈΔt³)
//! φ:  [0   0     I   0   X]
//! ```
//!
//! (with the full model's Earth terms the navigation 9×9 block fills in).
//!
//! # Partitioned ([`partitioned_covariance_step`])
//! `Φ = [[A, B], [0, D]]` with the M navigation rows `[A B]` general and the K
//! bias rows diagonal: `X = [A B] P` (M×N), `Y_AA = X [A B]ᵀ`, `Y_AB = X_{·,B} D`,
//! `Y_BB = D P_BB D` — two static-size products of M×N instead of two of N×N. This
//! is what [`structured_covariance_step`] runs for the 15-state model (and for N =
//! 18, 21, 24 with 9 navigation states), and so what the engines run for this crate's
//! models, which declare it as the covariance step of their
//! [`Discrete`](estim_core::Discrete) ([`ProcessModel::discretise`](estim_core::ProcessModel::discretise)).
//!
//! # Blocks ([`block_covariance_step`])
//! The error state is cut into 3-blocks (a last block of 1 or 2 states if N is not a
//! multiple of 3). Each 3×3 block of Φ is classified by exact comparison as **zero**,
//! **identity**, **diagonal** or **dense**, and `X = Φ P` and the upper triangle of
//! `Y = X Φᵀ` are accumulated block by block, skipping zero blocks, adding identity
//! blocks and scaling for diagonal ones; the lower triangle is the mirror. It has
//! the fewest flops and takes any N, but its scalar loops are slower in wall-clock
//! time than the vectorised static products of the other two on this hardware.
//!
//! Both skip only exact zeros and exact ones, so they equal the dense product to
//! rounding for **any** Φ (and symmetric P) — structure is a speed-up, never an
//! assumption — and both return an exactly symmetric matrix.
//!
//! # Cost
//! Flops (multiplications + additions; [`covariance_step_cost`]) for the 15-state
//! model on a rotating IMU (Gauss–Markov gyro bias), and the time of one step (f64,
//! release build, one run on the project's 2-core machine):
//!
//! | Φ | partitioned | blocks | dense `Φ P Φᵀ + Q_d` |
//! | --- | --- | --- | --- |
//! | low-cost, first order | 6 777 | 1 893 | 13 275 |
//! | low-cost, second order | 6 777 | 2 865 | 13 275 |
//! | low-cost, Van Loan | 6 777 | 3 171 | 13 275 |
//! | full, first order | 6 777 | 3 981 | 13 275 |
//! | full, second order | 6 777 | 5 571 | 13 275 |
//! | full, Van Loan | 6 777 | 5 877 | 13 275 |
//! | time per step | 0.62 µs | 1.6–3.0 µs | 0.92 µs |
//!
//! Dense: `2N³ − N²` per product, two products and N² additions. Partitioned:
//! `M N (2N − 1) + M² (2N − 1)` for the two products plus O(MK + K² + M²). Blocks:
//! `X = ΦP` (N columns per non-zero block row) plus the upper triangle of `XΦᵀ` plus
//! the N² additions of Q_d. The block classification costs about 2N² comparisons.

use estim_core::linalg::mirror_upper;
use estim_core::Discrete;
use nalgebra::{RealField, SMatrix};

/// How a 3×3 (or smaller, last) block of Φ is treated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BlockKind {
    /// All entries exactly zero: skipped.
    Zero,
    /// Exactly the identity (square blocks only): an addition.
    Identity,
    /// Off-diagonal entries exactly zero (square blocks only): a scaling.
    Diagonal,
    /// Anything else: a dense block product.
    Dense,
}

const BLOCK: usize = 3;

/// Start and length of block `b` of an N-vector cut into 3-blocks.
fn block(b: usize, n: usize) -> (usize, usize) {
    let start = b * BLOCK;
    (start, BLOCK.min(n - start))
}

fn block_count(n: usize) -> usize {
    n.div_ceil(BLOCK)
}

/// Classify the block of `phi` with rows `r0..r0+rl` and columns `c0..c0+cl`.
///
/// A block that does not lie inside Φ (rows or columns past N) is bad input and is
/// classified [`BlockKind::Dense`], the kind that lets a caller skip nothing; an
/// empty block is [`BlockKind::Zero`].
pub fn classify_block<T: RealField + Copy, const N: usize>(
    phi: &SMatrix<T, N, N>,
    (r0, rl): (usize, usize),
    (c0, cl): (usize, usize),
) -> BlockKind {
    let inside = |start: usize, len: usize| start.checked_add(len).is_some_and(|end| end <= N);
    if !(inside(r0, rl) && inside(c0, cl)) {
        return BlockKind::Dense;
    }
    let mut zero = true;
    let mut off_diagonal_zero = true;
    let mut unit_diagonal = rl == cl;
    for i in 0..rl {
        for j in 0..cl {
            let v = phi[(r0 + i, c0 + j)];
            if v != T::zero() {
                zero = false;
                if i != j {
                    off_diagonal_zero = false;
                }
            }
            if i == j && v != T::one() {
                unit_diagonal = false;
            }
        }
    }
    if zero {
        BlockKind::Zero
    } else if rl == cl && off_diagonal_zero {
        if unit_diagonal {
            BlockKind::Identity
        } else {
            BlockKind::Diagonal
        }
    } else {
        BlockKind::Dense
    }
}

/// The dense covariance step `Φ P Φᵀ + Q_d` (what estim-core's engines run when a
/// [`Discrete`](estim_core::Discrete) declares no covariance step), public so that it
/// can be benchmarked against [`structured_covariance_step`].
pub fn dense_covariance_step<T: RealField + Copy, const N: usize>(
    p: &SMatrix<T, N, N>,
    phi: &SMatrix<T, N, N>,
    q_d: &SMatrix<T, N, N>,
) -> SMatrix<T, N, N> {
    phi * p * phi.transpose() + q_d
}

/// The structure-exploiting covariance step `Φ P Φᵀ + Q_d` (module documentation):
/// [`partitioned_covariance_step`] with 9 navigation states when the rows from 9 on
/// are diagonal-only and N is 15, 18, 21 or 24 (the layouts of this crate's models),
/// else [`block_covariance_step`]. Equal to [`dense_covariance_step`] to rounding for
/// any Φ, and exactly symmetric when P and Q_d are.
pub fn structured_covariance_step<T: RealField + Copy, const N: usize>(
    p: &SMatrix<T, N, N>,
    phi: &SMatrix<T, N, N>,
    q_d: &SMatrix<T, N, N>,
) -> SMatrix<T, N, N> {
    if diagonal_tail_start(phi) <= NAV {
        let fast = match N {
            15 => partitioned_covariance_step::<T, N, NAV, 6>(p, phi, q_d),
            18 => partitioned_covariance_step::<T, N, NAV, 9>(p, phi, q_d),
            21 => partitioned_covariance_step::<T, N, NAV, 12>(p, phi, q_d),
            24 => partitioned_covariance_step::<T, N, NAV, 15>(p, phi, q_d),
            _ => None,
        };
        if let Some(y) = fast {
            return y;
        }
    }
    block_covariance_step(p, phi, q_d)
}

/// One step of this crate's INS models from their analytic `(Φ, Q_d)`
/// (`discrete`): [`Discrete::analytic`] with [`structured_covariance_step`] as its
/// covariance step — what every model's
/// [`ProcessModel::discretise`](estim_core::ProcessModel::discretise) returns.
pub(crate) fn structured_discrete<T: RealField + Copy, const N: usize>(
    (phi, q_d): (SMatrix<T, N, N>, SMatrix<T, N, N>),
) -> Discrete<T, N> {
    Discrete::analytic(phi, q_d).with_covariance_step(structured_covariance_step::<T, N>)
}

/// Navigation states (δp, δv, φ) ahead of the diagonal-only rows in this crate's layouts.
const NAV: usize = 9;

/// The first row from which every row of Φ has no off-diagonal entry (N if none).
fn diagonal_tail_start<T: RealField + Copy, const N: usize>(phi: &SMatrix<T, N, N>) -> usize {
    let mut start = N;
    while start > 0 {
        let r = start - 1;
        if (0..N).any(|c| c != r && phi[(r, c)] != T::zero()) {
            break;
        }
        start = r;
    }
    start
}

/// `Φ P Φᵀ + Q_d` for `Φ = [[A, B], [0, D]]`, A M×M, B M×K, D diagonal K×K,
/// N = M + K, with static-size products (module documentation, "Partitioned"):
///
/// `X = [A B] P` (M×N), `Y_AA = X [A B]ᵀ`, `Y_AB = X_{·,B} D`, `Y_BB = D P_BB D`.
///
/// `None` unless `M + K = N` and the last K rows of Φ are diagonal-only. The
/// navigation block `Y_AA` is symmetrised, so the result is exactly symmetric when P
/// and Q_d are.
pub fn partitioned_covariance_step<T: RealField + Copy, const N: usize, const M: usize, const K: usize>(
    p: &SMatrix<T, N, N>,
    phi: &SMatrix<T, N, N>,
    q_d: &SMatrix<T, N, N>,
) -> Option<SMatrix<T, N, N>> {
    if M + K != N || diagonal_tail_start(phi) > M {
        return None;
    }
    let half: T = nalgebra::convert(0.5);
    let u = phi.fixed_rows::<M>(0);
    let x: SMatrix<T, M, N> = u * p;
    let y_aa: SMatrix<T, M, M> = x * u.transpose();
    let mut y = *q_d;
    let mut y_nav = y.fixed_view_mut::<M, M>(0, 0);
    y_nav += (y_aa + y_aa.transpose()) * half;
    for k in 0..K {
        let d_k = phi[(M + k, M + k)];
        let col = x.column(M + k) * d_k;
        for r in 0..M {
            y[(r, M + k)] += col[r];
            y[(M + k, r)] += col[r];
        }
        // D P_BB D from its upper triangle, mirrored.
        for l in 0..=k {
            let v = phi[(M + l, M + l)] * p[(M + l, M + k)] * d_k;
            y[(M + l, M + k)] += v;
            if l != k {
                y[(M + k, M + l)] += v;
            }
        }
    }
    Some(y)
}

/// The block-classified covariance step (module documentation, "Blocks"): any N, any
/// Φ; equal to [`dense_covariance_step`] to rounding and exactly symmetric when P and
/// Q_d are.
pub fn block_covariance_step<T: RealField + Copy, const N: usize>(
    p: &SMatrix<T, N, N>,
    phi: &SMatrix<T, N, N>,
    q_d: &SMatrix<T, N, N>,
) -> SMatrix<T, N, N> {
    let nb = block_count(N);
    // X = Φ P, block row by block row.
    let mut x = SMatrix::<T, N, N>::zeros();
    for bi in 0..nb {
        let (r0, rl) = block(bi, N);
        for bk in 0..nb {
            let (s0, sl) = block(bk, N);
            match classify_block(phi, (r0, rl), (s0, sl)) {
                BlockKind::Zero => {}
                BlockKind::Identity => {
                    for c in 0..N {
                        for d in 0..rl {
                            x[(r0 + d, c)] += p[(s0 + d, c)];
                        }
                    }
                }
                BlockKind::Diagonal => {
                    for c in 0..N {
                        for d in 0..rl {
                            x[(r0 + d, c)] += phi[(r0 + d, s0 + d)] * p[(s0 + d, c)];
                        }
                    }
                }
                BlockKind::Dense => {
                    for c in 0..N {
                        for d in 0..rl {
                            let mut acc = T::zero();
                            for e in 0..sl {
                                acc += phi[(r0 + d, s0 + e)] * p[(s0 + e, c)];
                            }
                            x[(r0 + d, c)] += acc;
                        }
                    }
                }
            }
        }
    }
    // Y = X Φᵀ, upper triangle only: column c holds rows 0..=c.
    let mut y = SMatrix::<T, N, N>::zeros();
    for bj in 0..nb {
        let (c0, cl) = block(bj, N);
        for bk in 0..nb {
            let (s0, sl) = block(bk, N);
            match classify_block(phi, (c0, cl), (s0, sl)) {
                BlockKind::Zero => {}
                BlockKind::Identity => {
                    for d in 0..cl {
                        for r in 0..=c0 + d {
                            y[(r, c0 + d)] += x[(r, s0 + d)];
                        }
                    }
                }
                BlockKind::Diagonal => {
                    for d in 0..cl {
                        let a = phi[(c0 + d, s0 + d)];
                        for r in 0..=c0 + d {
                            y[(r, c0 + d)] += a * x[(r, s0 + d)];
                        }
                    }
                }
                BlockKind::Dense => {
                    for d in 0..cl {
                        for r in 0..=c0 + d {
                            let mut acc = T::zero();
                            for e in 0..sl {
                                acc += x[(r, s0 + e)] * phi[(c0 + d, s0 + e)];
                            }
                            y[(r, c0 + d)] += acc;
                        }
                    }
                }
            }
        }
    }
    // Mirror the strict upper triangle, then add Q_d.
    mirror_upper(&mut y);
    y + q_d
}

/// Floating-point operation counts (multiplications plus additions) of one covariance
/// step with a given Φ (module documentation, "Cost").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CovarianceStepCost {
    /// What [`structured_covariance_step`] spends: the partitioned count when it takes
    /// that path, else the block count.
    pub structured_flops: usize,
    /// [`partitioned_covariance_step`] with M = 9, if it applies to this Φ.
    pub partitioned_flops: Option<usize>,
    /// [`block_covariance_step`] (the block classification's comparisons not included).
    pub block_flops: usize,
    /// [`dense_covariance_step`]: `2(2N³ − N²) + N²`.
    pub dense_flops: usize,
}

/// Count the flops of each covariance-step variant on `phi`.
pub fn covariance_step_cost<T: RealField + Copy, const N: usize>(
    phi: &SMatrix<T, N, N>,
) -> CovarianceStepCost {
    let nb = block_count(N);
    let mut block_flops = 0usize;
    for bi in 0..nb {
        let (r0, rl) = block(bi, N);
        for bk in 0..nb {
            let (s0, sl) = block(bk, N);
            // Entries computed: rl·N of X; Σ_d (r0 + d + 1) of Y's upper triangle.
            let entries = rl * N + rl * r0 + rl * (rl + 1) / 2;
            block_flops += entries
                * match classify_block(phi, (r0, rl), (s0, sl)) {
                    BlockKind::Zero => 0,
                    BlockKind::Identity => 1,
                    BlockKind::Diagonal => 2,
                    BlockKind::Dense => 2 * sl,
                };
        }
    }
    block_flops += N * N;
    let partitioned_flops = (N > NAV && diagonal_tail_start(phi) <= NAV).then(|| {
        let (m, k) = (NAV, N - NAV);
        // X = UP, Y_AA = XUᵀ, symmetrising Y_AA, Y_AB (scale, two additions), Y_BB
        // (two multiplications, one addition), Q_d's blocks added in place.
        m * N * (2 * N - 1) + m * m * (2 * N - 1) + 2 * m * m + 3 * m * k + 3 * k * k + m * m
    });
    let fast = N == 15 || N == 18 || N == 21 || N == 24;
    CovarianceStepCost {
        structured_flops: match partitioned_flops {
            Some(f) if fast => f,
            _ => block_flops,
        },
        partitioned_flops,
        block_flops,
        dense_flops: 2 * (2 * N * N * N - N * N) + N * N,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SMatrix;

    #[test]
    fn classification() {
        let mut phi = SMatrix::<f64, 7, 7>::identity();
        phi[(0, 4)] = 0.5;
        phi[(4, 4)] = 2.0;
        assert_eq!(classify_block(&phi, (0, 3), (0, 3)), BlockKind::Identity);
        assert_eq!(classify_block(&phi, (0, 3), (3, 3)), BlockKind::Dense);
        assert_eq!(classify_block(&phi, (3, 3), (3, 3)), BlockKind::Diagonal);
        assert_eq!(classify_block(&phi, (3, 3), (0, 3)), BlockKind::Zero);
        // The last, partial block (one state): square, so it may be identity.
        assert_eq!(classify_block(&phi, (6, 1), (6, 1)), BlockKind::Identity);
        assert_eq!(classify_block(&phi, (6, 1), (3, 3)), BlockKind::Zero);
        phi[(6, 3)] = 1.0;
        assert_eq!(classify_block(&phi, (6, 1), (3, 3)), BlockKind::Dense);
    }

    #[test]
    fn a_block_reaching_outside_phi_is_dense_not_a_panic() {
        // classify_block is public: rows or columns past N (or an overflowing start)
        // are bad input, answered with the classification that promises nothing.
        let phi = SMatrix::<f64, 4, 4>::identity();
        assert_eq!(classify_block(&phi, (3, 3), (0, 3)), BlockKind::Dense);
        assert_eq!(classify_block(&phi, (0, 3), (2, 3)), BlockKind::Dense);
        assert_eq!(classify_block(&phi, (4, 1), (4, 1)), BlockKind::Dense);
        assert_eq!(classify_block(&phi, (usize::MAX, 2), (0, 1)), BlockKind::Dense);
        // Blocks inside Φ are classified as before, up to its last row and column.
        assert_eq!(classify_block(&phi, (3, 1), (3, 1)), BlockKind::Identity);
        assert_eq!(classify_block(&phi, (3, 1), (0, 3)), BlockKind::Zero);
        assert_eq!(classify_block(&phi, (0, 0), (0, 0)), BlockKind::Zero);
    }

    #[test]
    fn matches_dense_with_a_partial_last_block() {
        // N = 7: blocks of 3, 3, 1; a mix of every kind.
        let mut phi = SMatrix::<f64, 7, 7>::identity();
        phi[(0, 3)] = 0.1;
        phi[(1, 5)] = -0.2;
        phi[(2, 6)] = 0.3;
        phi[(4, 4)] = 0.9;
        phi[(6, 6)] = 0.7;
        phi[(6, 0)] = 0.05;
        let a = SMatrix::<f64, 7, 7>::from_fn(|i, j| ((i * 7 + j) as f64 * 0.37).sin());
        let p = a * a.transpose() + SMatrix::identity();
        let q = SMatrix::<f64, 7, 7>::from_diagonal_element(0.01);
        let s = structured_covariance_step(&p, &phi, &q);
        let d = dense_covariance_step(&p, &phi, &q);
        assert!((s - d).amax() <= 1e-14 * d.amax(), "{}", s - d);
        assert_eq!(s, s.transpose());
        let cost = covariance_step_cost(&phi);
        assert!(cost.block_flops < cost.dense_flops);
        assert_eq!(cost.structured_flops, cost.block_flops); // N = 7: no fast path
        assert_eq!(cost.dense_flops, 2 * (2 * 343 - 49) + 49);
    }

    #[test]
    fn partitioned_applies_only_to_its_shape() {
        let a = SMatrix::<f64, 15, 15>::from_fn(|i, j| ((i * 15 + j) as f64 * 0.61).cos());
        let p = a * a.transpose();
        let q = SMatrix::<f64, 15, 15>::from_diagonal_element(1e-3);
        let mut phi =
            SMatrix::<f64, 15, 15>::identity() + SMatrix::from_fn(|i, _| if i < 9 { 0.01 } else { 0.0 });
        phi[(12, 12)] = 0.99;
        let y = partitioned_covariance_step::<f64, 15, 9, 6>(&p, &phi, &q).unwrap();
        let d = dense_covariance_step(&p, &phi, &q);
        assert!((y - d).amax() <= 1e-14 * d.amax());
        assert_eq!(y, y.transpose());
        assert_eq!(structured_covariance_step(&p, &phi, &q), y);
        // Wrong split, or a bias row with an off-diagonal entry: not applicable.
        assert!(partitioned_covariance_step::<f64, 15, 9, 5>(&p, &phi, &q).is_none());
        assert!(partitioned_covariance_step::<f64, 15, 8, 7>(&p, &phi, &q).is_none());
        phi[(10, 3)] = 0.1;
        assert!(partitioned_covariance_step::<f64, 15, 9, 6>(&p, &phi, &q).is_none());
        // structured_covariance_step falls back to the block path, still exact.
        let s = structured_covariance_step(&p, &phi, &q);
        let d = dense_covariance_step(&p, &phi, &q);
        assert!((s - d).amax() <= 1e-14 * d.amax());
        let cost = covariance_step_cost(&phi);
        assert_eq!(
            (cost.partitioned_flops, cost.structured_flops),
            (None, cost.block_flops)
        );
    }
}
