//! Dense linear algebra on run-time sizes through nalgebra or faer, for the large
//! problems of this crate (augmented states of run-time dimension, the stacked
//! observability matrices of [`crate::observability`]). The fixed-size engines never
//! come here: at N ≤ 24 nalgebra's static matrices (and the models' structured paths)
//! are the fast ones.
//!
//! Three operations, each in both libraries on their own matrix types (`DMatrix<f64>`,
//! `faer::Mat<f64>`), so that the `backend/{nalgebra,faer}/{covariance_step,update,svd}/N`
//! benches (`benches/backend.rs`) compare like with like:
//!
//! - **covariance step** `Φ P Φᵀ + Q` (N×N): two dense products, 4N³ flops;
//! - **update**: a Kalman update with an M = max(3, N/5)-dimensional dense H,
//!   `S = H P Hᵀ + R`, `K = P Hᵀ S⁻¹` by Cholesky, `P⁺ = P − K (H P)`;
//! - **svd**: the singular values and right singular vectors of a tall 4N×N matrix
//!   (a stacked observability matrix) by the R-SVD: Householder QR, then the SVD of
//!   the N×N triangular factor.
//!
//! [`Backend::for_dimension`] picks the library from the crossovers measured by those
//! benches ([`FAER_CROSSOVER`]); [`right_singular_system`] routes a QR + SVD by it.
//! [`crate::observability`] stays on nalgebra, generic over the scalar: its stacked
//! matrices have N = 15–24 columns, where nalgebra's QR + SVD is the faster one.

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use nalgebra::linalg::{Cholesky, QR, SVD};
use nalgebra::{DMatrix, DVector};

/// Which library runs a dense operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// nalgebra's `DMatrix` (column-major, its own kernels).
    Nalgebra,
    /// faer's `Mat` (cache-blocked, SIMD-dispatched kernels).
    Faer,
}

/// The operations [`Backend::for_dimension`] chooses for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Operation {
    /// `Φ P Φᵀ + Q`.
    CovarianceStep,
    /// A Kalman update with an M = max(3, N/5)-dimensional dense H.
    Update,
    /// QR + SVD of a tall matrix with N columns.
    Svd,
}

/// The smallest state dimension N from which faer beats (or, within the run-to-run
/// spread, ties) nalgebra at every larger measured N, per operation, as measured by
/// `benches/backend.rs` (N = 15, 30, 60, 120, 240; f64, one thread); `usize::MAX` where
/// faer never won.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Crossover {
    /// `Φ P Φᵀ + Q`.
    pub covariance_step: usize,
    /// The M-dimensional update.
    pub update: usize,
    /// QR + SVD of a 4N×N matrix.
    pub svd: usize,
}

/// The measured crossovers (the figures are in the README).
pub const FAER_CROSSOVER: Crossover = Crossover {
    covariance_step: 30,
    update: 60,
    svd: 120,
};

impl Backend {
    /// The faster library for `op` at state dimension `n` ([`FAER_CROSSOVER`]).
    pub fn for_dimension(op: Operation, n: usize) -> Self {
        let from = match op {
            Operation::CovarianceStep => FAER_CROSSOVER.covariance_step,
            Operation::Update => FAER_CROSSOVER.update,
            Operation::Svd => FAER_CROSSOVER.svd,
        };
        if n >= from {
            Backend::Faer
        } else {
            Backend::Nalgebra
        }
    }
}

/// A `faer::Mat` copy of a nalgebra matrix.
pub fn to_faer(m: &DMatrix<f64>) -> Mat<f64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

/// A nalgebra copy of a faer matrix.
pub fn from_faer(m: faer::MatRef<'_, f64>) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

/// `Φ P Φᵀ + Q` with nalgebra.
pub fn covariance_step_nalgebra(p: &DMatrix<f64>, phi: &DMatrix<f64>, q: &DMatrix<f64>) -> DMatrix<f64> {
    phi * p * phi.transpose() + q
}

/// `Φ P Φᵀ + Q` with faer.
pub fn covariance_step_faer(p: &Mat<f64>, phi: &Mat<f64>, q: &Mat<f64>) -> Mat<f64> {
    let x = phi * p;
    &x * phi.transpose() + q
}

/// `P − K (H P)`, `K = P Hᵀ (H P Hᵀ + R)⁻¹`, with nalgebra; `None` if S is not
/// positive definite.
pub fn update_nalgebra(p: &DMatrix<f64>, h: &DMatrix<f64>, r: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let hp = h * p;
    let s = &hp * h.transpose() + r;
    let chol = Cholesky::new(s)?;
    let k = chol.solve(&hp).transpose();
    Some(p - k * hp)
}

/// The same update with faer.
pub fn update_faer(p: &Mat<f64>, h: &Mat<f64>, r: &Mat<f64>) -> Option<Mat<f64>> {
    let hp = h * p;
    let s = &hp * h.transpose() + r;
    let llt = s.llt(Side::Lower).ok()?;
    let k = llt.solve(&hp).transpose().to_owned();
    Some(p - &k * &hp)
}

/// Singular values (non-increasing) and right singular vectors (columns of V) of a
/// matrix with at least as many rows as columns, by QR and the SVD of R, with
/// nalgebra; `None` if the SVD does not converge.
pub fn right_singular_nalgebra(o: &DMatrix<f64>) -> Option<(DVector<f64>, DMatrix<f64>)> {
    let n = o.ncols();
    let r = if o.nrows() > n {
        QR::new(o.clone()).unpack_r()
    } else {
        o.clone()
    };
    let svd = SVD::try_new(r, false, true, f64::EPSILON * 5.0, 0)?;
    let v = svd.v_t?.transpose();
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let s = DVector::from_iterator(order.len(), order.iter().map(|&i| svd.singular_values[i]));
    let v = DMatrix::from_fn(v.nrows(), order.len(), |i, j| v[(i, order[j])]);
    Some((s, v))
}

/// The same with faer (its QR, then its SVD of the N×N factor).
pub fn right_singular_faer(o: &Mat<f64>) -> Option<(Vec<f64>, Mat<f64>)> {
    let r = if o.nrows() > o.ncols() {
        o.qr().thin_R().to_owned()
    } else {
        o.to_owned()
    };
    let svd = r.svd().ok()?;
    let s = (0..svd.S().dim()).map(|i| svd.S()[i]).collect();
    Some((s, svd.V().to_owned()))
}

/// Singular values (non-increasing) and right singular vectors of `o` (rows ≥ 1) by the
/// backend [`Backend::for_dimension`] picks for its column count; `None` if the SVD
/// does not converge. The faer path copies `o` in and the N×N result out (O(rows·N),
/// small next to the O(rows·N²) QR).
pub fn right_singular_system(o: &DMatrix<f64>) -> Option<(DVector<f64>, DMatrix<f64>)> {
    match Backend::for_dimension(Operation::Svd, o.ncols()) {
        Backend::Nalgebra => right_singular_nalgebra(o),
        Backend::Faer => {
            let (s, v) = right_singular_faer(&to_faer(o))?;
            Some((DVector::from_vec(s), from_faer(v.as_ref())))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A full-rank deterministic matrix (`sin(k·a + b)` over the linear index would be
    /// rank 2).
    fn test_matrix(r: usize, c: usize, seed: f64) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |i, j| {
            ((i as f64 * 12.9898 + j as f64 * 78.233 + seed).sin() * 43758.5453).fract()
        })
    }

    /// Both libraries compute the same things (to rounding).
    #[test]
    fn backends_agree() {
        for n in [4, 15, 31] {
            let a = test_matrix(n, n, 0.1);
            let p = &a * a.transpose() + DMatrix::identity(n, n);
            let phi = DMatrix::identity(n, n) + test_matrix(n, n, 0.3) * 0.01;
            let q = DMatrix::identity(n, n) * 1e-3;
            let y = covariance_step_nalgebra(&p, &phi, &q);
            let yf = from_faer(covariance_step_faer(&to_faer(&p), &to_faer(&phi), &to_faer(&q)).as_ref());
            assert!((&y - &yf).amax() <= 1e-12 * y.amax());
            let m = (n / 5).max(3);
            let h = test_matrix(m, n, 0.5);
            let r = DMatrix::identity(m, m) * 0.1;
            let u = update_nalgebra(&p, &h, &r).unwrap();
            let uf = from_faer(
                update_faer(&to_faer(&p), &to_faer(&h), &to_faer(&r))
                    .unwrap()
                    .as_ref(),
            );
            assert!((&u - &uf).amax() <= 1e-10 * u.amax());
            // Rank-deficient tall matrix: same singular values, same null space.
            let mut o = test_matrix(4 * n, n, 0.9);
            let last = o.column(0) * 2.0 - o.column(1);
            o.set_column(n - 1, &last);
            let (s, v) = right_singular_nalgebra(&o).unwrap();
            let (sf, vf) = right_singular_faer(&to_faer(&o)).unwrap();
            for (a, b) in s.iter().zip(&sf) {
                assert!((a - b).abs() <= 1e-10 * s[0], "{a} vs {b}");
            }
            assert!(s[n - 1] <= 1e-12 * s[0]);
            let null = v.column(n - 1);
            let null_f: Vec<f64> = (0..n).map(|i| vf[(i, n - 1)]).collect();
            let dot: f64 = null.iter().zip(&null_f).map(|(a, b)| a * b).sum();
            assert!((dot.abs() - 1.0).abs() < 1e-8, "{dot}");
            let (sr, _) = right_singular_system(&o).unwrap();
            assert!((&sr - &s).amax() <= 1e-10 * s[0]);
        }
        assert_eq!(Backend::for_dimension(Operation::Svd, 15), Backend::Nalgebra);
        assert_eq!(Backend::for_dimension(Operation::Svd, 240), Backend::Faer);
        assert!(update_nalgebra(
            &DMatrix::zeros(3, 3),
            &DMatrix::zeros(3, 3),
            &DMatrix::zeros(3, 3)
        )
        .is_none());
    }
}
