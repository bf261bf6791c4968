//! Lie groups as manifolds: SO(2), SO(3), SE(2) and SE(3) with a stated perturbation
//! side, their exponential and logarithm maps, and the Jacobians of their elementary
//! operations; plus the SO(3) free functions (skew, exp, log, left/right Jacobians) the
//! rest of the workspace uses.
//!
//! Reference throughout: Solà, Deray & Atchuthan, "A micro Lie theory for state
//! estimation in robotics", arXiv:1812.01537, 2018 (cited as "Solà"). Subsections are
//! cited by title and the group reference by appendix, not by equation number, because
//! equation numbers could not be checked against the arXiv version at hand: "Plus and
//! minus operators" (⊕, ⊖ on either side), "The adjoint" (Ad), "Right Jacobians" and
//! "Left Jacobians" (of Exp and of any map), "Elementary Jacobian blocks" (inverse,
//! composition, ⊕, ⊖, group action); App. A (SO(2)), App. B (SO(3)), App. C (SE(2)),
//! App. D (SE(3)).
//!
//! # Conventions
//! - An element X maps body-frame points to the reference frame: `p_n = X · p_b`
//!   (`R p_b + t` for the SE groups; t is the body origin resolved in n).
//! - Tangent vectors of SE(2) and SE(3) are ordered **translation first, rotation last**,
//!   τ = (ρ, θ), as in Solà App. C and D; ρ is *not* the translation of `Exp(τ)` (that is
//!   `V(θ) ρ`).
//! - The side of ⊞ / ⊟ is a type parameter, [`Left`] (global, `Exp(τ) ∘ X`) or [`Right`]
//!   (local, `X ∘ Exp(τ)`); every Jacobian a group reports is taken on that side (see
//!   [`side`]). SO(2) is commutative, so its two sides coincide and it has none.
//! - Logarithms return the rotation angle in [0, π] (SO(3)) or (−π, π] (SO(2)); ⊟ is
//!   therefore defined inside the injectivity radius ‖θ‖ < π.
//! - Coefficients such as `(1 − cos θ)/θ²` switch to Taylor series below a small angle, so
//!   every map and Jacobian is exact to rounding near the identity; the forms used stay
//!   finite at θ = π (`cot(θ/2)` rather than `(1 + cos θ)/sin θ`).
//!
//! # Example: a 2-D pose state, two ways
//! As SE(2) directly, with the local (right) perturbation, tangent order (ρx, ρy, θ):
//! ```
//! use estim_core::{compound_state, Manifold};
//! use estim_core::lie::{Right, Se2, So2};
//! use nalgebra::{SVector, Vector2, Vector3};
//!
//! let x = Se2::<f64, Right>::new(So2::from_angle(3.1), Vector2::new(1.0, 2.0));
//! let d = Vector3::new(0.1, 0.0, 0.1); // crosses θ = π
//! let y = x.boxplus(&d);
//! assert!(y.angle() < 0.0);
//! assert!((y.boxminus(&x) - d).norm() < 1e-12);
//!
//! // Or as a compound of a heading on SO(2) and a Euclidean position: the manifold is
//! // derived by the macro, nothing written by hand. Its ⊞ moves the position in the
//! // reference frame, unlike SE(2)'s, which moves it along the body axes.
//! compound_state! {
//!     /// Heading and position in the plane.
//!     #[derive(Clone, Debug, PartialEq)]
//!     pub struct Pose2<T> {
//!         /// Heading (body x axis from reference x axis), rad.
//!         pub heading: So2<T>; 1 => HEADING,
//!         /// Position in the reference frame, m.
//!         pub position: Vector2<T>; 2 => POSITION,
//!     }
//! }
//! let p = Pose2 { heading: So2::from_angle(3.1), position: Vector2::new(1.0, 2.0) };
//! let d = SVector::<f64, 3>::new(0.1, 0.1, 0.0);
//! let q = p.boxplus(&d);
//! assert!((q.boxminus(&p) - d).norm() < 1e-12);
//! assert_eq!(Pose2::<f64>::POSITION, 1..3);
//! ```

mod se2;
mod se3;
pub mod side;
mod so2;
mod so3;

pub use se2::Se2;
pub use se3::Se3;
pub use side::{Left, Right, Side};
pub use so2::So2;
pub use so3::{GlobalSo3, LocalSo3, So3};

/// SE(2) with the global (left) perturbation.
pub type GlobalSe2<T> = Se2<T, Left>;
/// SE(2) with the local (right) perturbation.
pub type LocalSe2<T> = Se2<T, Right>;
/// SE(3) with the global (left) perturbation.
pub type GlobalSe3<T> = Se3<T, Left>;
/// SE(3) with the local (right) perturbation.
pub type LocalSe3<T> = Se3<T, Right>;

use nalgebra::{Matrix3, Quaternion, RealField, SMatrix, SVector, UnitQuaternion, Vector3};

/// Skew-symmetric (cross-product) matrix: `skew(a) * b == a.cross(&b)`.
pub fn skew<T: RealField + Copy>(a: &Vector3<T>) -> Matrix3<T> {
    let z = T::zero();
    Matrix3::new(z, -a.z, a.y, a.z, z, -a.x, -a.y, a.x, z)
}

/// Exponential map ℝ³ → SO(3) as a unit quaternion, `(cos θ/2, sin θ/2 · u)` (Solà et
/// al. 2018, App. B).
///
/// Below θ = 1 rad, `sin(θ/2)/(θ/2)` and `cos(θ/2) = 1 − x² (1 − cos x)/x²` (x = θ/2)
/// come from the Taylor series the group maps use, so the angles of an IMU interval
/// need no call to `sin`/`cos`.
pub fn exp_so3<T: RealField + Copy>(theta: &Vector3<T>) -> UnitQuaternion<T> {
    let half: T = nalgebra::convert(0.5);
    let t2 = theta.norm_squared();
    let x2 = t2 * half * half; // (θ/2)²
    let (s, c) = if x2 < small_angle_sq() {
        (
            half * series(x2, &SERIES_SINC),
            T::one() - x2 * series(x2, &SERIES_1MC_T2),
        )
    } else {
        let t = t2.sqrt();
        let (sin, cos) = (t * half).sin_cos();
        (sin / t, cos)
    };
    UnitQuaternion::new_unchecked(Quaternion::new(c, theta.x * s, theta.y * s, theta.z * s))
}

/// Logarithm map SO(3) → ℝ³ (rotation vector, angle in [0, π]; Solà et al. 2018,
/// App. B).
///
/// The quaternion's sign is chosen with w ≥ 0 so that q and −q give the same vector;
/// the angle is `2·atan2(‖v‖, w)`, which stays accurate near π where `acos` does not.
pub fn log_so3<T: RealField + Copy>(q: &UnitQuaternion<T>) -> Vector3<T> {
    let q = q.quaternion();
    let (w, v) = if q.w < T::zero() {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let n2 = v.norm_squared();
    let two: T = nalgebra::convert(2.0);
    let rw = nalgebra::convert::<f64, T>(ATAN_SERIES_RATIO) * w;
    let factor = if n2 < rw * rw {
        // 2·atan2(n, w)/n = (2/w)·atan(x)/x with x = n/w: a series in x² = n²/w², so
        // neither n nor a second division is needed.
        let iw = T::one() / w;
        two * iw * series(n2 * iw * iw, &SERIES_ATAN)
    } else {
        let n = n2.sqrt();
        two * n.atan2(w) / n
    };
    v * factor
}

/// The ratio `x = ‖v‖/w` of a quaternion (rotation angle `2·atan x`, about 0.2 rad)
/// below which [`log_so3`] evaluates [`SERIES_ATAN`]: its first omitted term, x¹⁶/17,
/// is below 10⁻¹⁷ there.
pub(crate) const ATAN_SERIES_RATIO: f64 = 0.1;

/// Taylor coefficients in x² of `atan x / x`.
pub(crate) const SERIES_ATAN: [f64; 8] = [
    1.0,
    -1.0 / 3.0,
    1.0 / 5.0,
    -1.0 / 7.0,
    1.0 / 9.0,
    -1.0 / 11.0,
    1.0 / 13.0,
    -1.0 / 15.0,
];

/// Left Jacobian of SO(3) (Solà et al. 2018, App. B):
/// `J_l(θ) = I + (1 − cos θ)/θ² [θ]× + (θ − sin θ)/θ³ [θ]×²`,
/// so that `exp(θ + δ) ≈ exp(J_l(θ) δ) ∘ exp(θ)`.
pub fn left_jacobian_so3<T: RealField + Copy>(theta: &Vector3<T>) -> Matrix3<T> {
    let t2 = theta.norm_squared();
    let k = skew(theta);
    let (a, b) = (one_minus_cos_over_t2(t2), t_minus_sin_over_t3(t2));
    Matrix3::identity() + k * a + k * k * b
}

/// Right Jacobian of SO(3): `J_r(θ) = J_l(−θ)`, so that
/// `exp(θ + δ) ≈ exp(θ) ∘ exp(J_r(θ) δ)`.
pub fn right_jacobian_so3<T: RealField + Copy>(theta: &Vector3<T>) -> Matrix3<T> {
    left_jacobian_so3(&(-theta))
}

/// Inverse of the left Jacobian of SO(3) (Solà App. B):
/// `J_l⁻¹(θ) = I − ½[θ]× + (1/θ² − cot(θ/2)/(2θ)) [θ]×²`.
///
/// The `cot(θ/2)` form stays finite at θ = π, where `(1 + cos θ)/(2θ sin θ)` is 0/0.
pub fn left_jacobian_inv_so3<T: RealField + Copy>(theta: &Vector3<T>) -> Matrix3<T> {
    let t2 = theta.norm_squared();
    let k = skew(theta);
    // 1/θ² − cot(θ/2)/(2θ) = (1 − (θ/2)cot(θ/2))/θ².
    let c = if t2 < small_angle_sq() {
        series(t2, &SERIES_JINV_SO3)
    } else {
        (T::one() - half_cot_half(t2)) / t2
    };
    Matrix3::identity() - k * nalgebra::convert::<f64, T>(0.5) + k * k * c
}

/// Inverse of the right Jacobian of SO(3): `J_r⁻¹(θ) = J_l⁻¹(−θ)` (Solà App. B).
pub fn right_jacobian_inv_so3<T: RealField + Copy>(theta: &Vector3<T>) -> Matrix3<T> {
    left_jacobian_inv_so3(&(-theta))
}

/// Below this angle (rad) the coefficient functions of the group maps use their Taylor
/// series (eight terms in θ²). Truncation at 0.5 rad is below 2e-18 relative for every
/// coefficient; above it the closed forms lose at most about 2e-13 to cancellation (the
/// worst being SE(3)'s `(2θ − 3 sin θ + θ cos θ)/(2θ⁵)`).
pub(crate) const SERIES_ANGLE: f64 = 0.5;

pub(crate) fn small_angle_sq<T: RealField + Copy>() -> T {
    nalgebra::convert(SERIES_ANGLE * SERIES_ANGLE)
}

/// Taylor coefficients in θ² of `sin θ / θ`.
pub(crate) const SERIES_SINC: [f64; 8] = [
    1.0,
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362880.0,
    -1.0 / 39916800.0,
    1.0 / 6227020800.0,
    -1.0 / 1307674368000.0,
];
/// Taylor coefficients in θ² of `(1 − cos θ)/θ²`.
pub(crate) const SERIES_1MC_T2: [f64; 8] = [
    1.0 / 2.0,
    -1.0 / 24.0,
    1.0 / 720.0,
    -1.0 / 40320.0,
    1.0 / 3628800.0,
    -1.0 / 479001600.0,
    1.0 / 87178291200.0,
    -1.0 / 20922789888000.0,
];
/// Taylor coefficients in θ² of `(θ − sin θ)/θ³`.
pub(crate) const SERIES_TMS_T3: [f64; 8] = [
    1.0 / 6.0,
    -1.0 / 120.0,
    1.0 / 5040.0,
    -1.0 / 362880.0,
    1.0 / 39916800.0,
    -1.0 / 6227020800.0,
    1.0 / 1307674368000.0,
    -1.0 / 355687428096000.0,
];
/// Taylor coefficients in θ² of `(θ/2) cot(θ/2)`.
pub(crate) const SERIES_HALF_COT: [f64; 8] = [
    1.0,
    -1.0 / 12.0,
    -1.0 / 720.0,
    -1.0 / 30240.0,
    -1.0 / 1209600.0,
    -1.0 / 47900160.0,
    -691.0 / 1307674368000.0,
    -1.0 / 74724249600.0,
];
/// Taylor coefficients in θ² of `1/θ² − cot(θ/2)/(2θ)`.
pub(crate) const SERIES_JINV_SO3: [f64; 8] = [
    1.0 / 12.0,
    1.0 / 720.0,
    1.0 / 30240.0,
    1.0 / 1209600.0,
    1.0 / 47900160.0,
    691.0 / 1307674368000.0,
    1.0 / 74724249600.0,
    3617.0 / 10670622842880000.0,
];

/// `Σ c_k (θ²)^k`, evaluated by Horner's rule in θ².
pub(crate) fn series<T: RealField + Copy>(t2: T, coeffs: &[f64]) -> T {
    coeffs
        .iter()
        .rev()
        .fold(T::zero(), |acc, &c| acc * t2 + nalgebra::convert::<f64, T>(c))
}

/// `sin θ / θ` from θ².
pub(crate) fn sinc<T: RealField + Copy>(t2: T) -> T {
    if t2 < small_angle_sq() {
        series(t2, &SERIES_SINC)
    } else {
        let t = t2.sqrt();
        t.sin() / t
    }
}

/// `(1 − cos θ)/θ²` from θ², as `2 sin²(θ/2)/θ²` above the series range (no cancellation).
pub(crate) fn one_minus_cos_over_t2<T: RealField + Copy>(t2: T) -> T {
    if t2 < small_angle_sq() {
        series(t2, &SERIES_1MC_T2)
    } else {
        let s = (t2.sqrt() * nalgebra::convert(0.5)).sin();
        (s * s + s * s) / t2
    }
}

/// `(θ − sin θ)/θ³` from θ².
pub(crate) fn t_minus_sin_over_t3<T: RealField + Copy>(t2: T) -> T {
    if t2 < small_angle_sq() {
        series(t2, &SERIES_TMS_T3)
    } else {
        let t = t2.sqrt();
        (t - t.sin()) / (t2 * t)
    }
}

/// `(θ/2) cot(θ/2)` from θ²; 0 at θ = π.
pub(crate) fn half_cot_half<T: RealField + Copy>(t2: T) -> T {
    if t2 < small_angle_sq() {
        series(t2, &SERIES_HALF_COT)
    } else {
        let h = t2.sqrt() * nalgebra::convert(0.5);
        h * h.cos() / h.sin()
    }
}

/// A matrix Lie group with an N-dimensional tangent space and a stated perturbation
/// side; the elementary operations and their Jacobians (Solà, "Elementary Jacobian
/// blocks").
///
/// Implementors provide the group law, Exp / Log, the adjoint and the right and left
/// Jacobians of Exp; ⊞, ⊟ and the Jacobians of composition, inversion, ⊞ and ⊟ follow
/// for the declared [`LieGroup::Side`]. For `Right`, a Jacobian `J` of `f` means
/// `f(X ⊕ τ) ≈ f(X) ⊕ J τ` with right-⊕ on both sides; for `Left`, `Exp(τ) ∘ X` on both
/// sides. Euclidean inputs and outputs (points, tangent vectors) use `+`.
///
/// # Example
/// ```
/// use estim_core::lie::{GlobalSo3, LieGroup, LocalSo3};
/// use nalgebra::Vector3;
///
/// let x = GlobalSo3::<f64>::exp(&Vector3::new(0.1, 0.2, 0.3));
/// let tau = Vector3::new(0.0, 0.0, 0.5);
/// // Left: the increment is applied in the reference frame, before x.
/// let y = x.plus(&tau);
/// assert!((y.minus(&x) - tau).norm() < 1e-12);
/// let expected = GlobalSo3::exp(&tau).rotation_matrix() * x.rotation_matrix();
/// assert!((y.rotation_matrix() - expected).norm() < 1e-12);
/// // Right: after x, in the body frame.
/// let xl = LocalSo3::<f64>::exp(&Vector3::new(0.1, 0.2, 0.3));
/// let yl = xl.plus(&tau);
/// let expected = xl.rotation_matrix() * LocalSo3::exp(&tau).rotation_matrix();
/// assert!((yl.rotation_matrix() - expected).norm() < 1e-12);
/// ```
pub trait LieGroup<T: RealField + Copy, const N: usize>: Clone + core::fmt::Debug + Sized {
    /// The side of ⊞ / ⊟ and of the Jacobians below.
    type Side: Side;

    /// The identity element E.
    fn identity() -> Self;
    /// The group law `self ∘ other`.
    fn compose(&self, other: &Self) -> Self;
    /// The inverse `self⁻¹`.
    fn inverse(&self) -> Self;
    /// The exponential map ℝᴺ → group (the "capitalised" Exp of Solà, "The exponential map").
    fn exp(tau: &SVector<T, N>) -> Self;
    /// The logarithm map group → ℝᴺ, inverse of [`LieGroup::exp`] within the injectivity
    /// radius.
    fn log(&self) -> SVector<T, N>;
    /// The adjoint matrix: `X ∘ Exp(τ) ∘ X⁻¹ = Exp(Ad_X τ)` (Solà, "The adjoint").
    fn adjoint(&self) -> SMatrix<T, N, N>;
    /// Right Jacobian of Exp: `Exp(τ + δ) ≈ Exp(τ) ∘ Exp(J_r(τ) δ)` (Solà, "Right Jacobians").
    fn jr(tau: &SVector<T, N>) -> SMatrix<T, N, N>;
    /// Left Jacobian of Exp: `Exp(τ + δ) ≈ Exp(J_l(τ) δ) ∘ Exp(τ)` (Solà, "Left Jacobians").
    fn jl(tau: &SVector<T, N>) -> SMatrix<T, N, N>;
    /// `J_r(τ)⁻¹`: `Log(Exp(τ) ∘ Exp(δ)) ≈ τ + J_r⁻¹(τ) δ`.
    fn jr_inv(tau: &SVector<T, N>) -> SMatrix<T, N, N>;
    /// `J_l(τ)⁻¹`: `Log(Exp(δ) ∘ Exp(τ)) ≈ τ + J_l⁻¹(τ) δ`.
    fn jl_inv(tau: &SVector<T, N>) -> SMatrix<T, N, N>;

    /// `self ⊞ τ` on the declared side: `Exp(τ) ∘ X` (left) or `X ∘ Exp(τ)` (right).
    fn plus(&self, tau: &SVector<T, N>) -> Self {
        if Self::Side::IS_LEFT {
            Self::exp(tau).compose(self)
        } else {
            self.compose(&Self::exp(tau))
        }
    }

    /// `self ⊟ other` on the declared side: `Log(Y ∘ X⁻¹)` (left) or `Log(X⁻¹ ∘ Y)`
    /// (right), with Y = `self`, X = `other`.
    fn minus(&self, other: &Self) -> SVector<T, N> {
        if Self::Side::IS_LEFT {
            self.compose(&other.inverse()).log()
        } else {
            other.inverse().compose(self).log()
        }
    }

    /// Jacobian of `X⁻¹` wrt X: `−Ad_X` (right), `−Ad_{X⁻¹}` (left) (Solà, "Elementary
    /// Jacobian blocks", inverse).
    fn jac_inverse(&self) -> SMatrix<T, N, N> {
        if Self::Side::IS_LEFT {
            -self.inverse().adjoint()
        } else {
            -self.adjoint()
        }
    }

    /// Jacobian of `X ∘ Y` wrt X = `self`: `Ad_{Y⁻¹}` (right), `I` (left) (Solà,
    /// "Elementary Jacobian blocks", composition).
    fn jac_compose_lhs(&self, other: &Self) -> SMatrix<T, N, N> {
        if Self::Side::IS_LEFT {
            SMatrix::identity()
        } else {
            other.inverse().adjoint()
        }
    }

    /// Jacobian of `X ∘ Y` wrt Y = `other`: `I` (right), `Ad_X` (left).
    fn jac_compose_rhs(&self, other: &Self) -> SMatrix<T, N, N> {
        let _ = other;
        if Self::Side::IS_LEFT {
            self.adjoint()
        } else {
            SMatrix::identity()
        }
    }

    /// Jacobian of `X ⊞ τ` wrt X: `Ad_{Exp(τ)}⁻¹` (right), `Ad_{Exp(τ)}` (left) (Solà,
    /// "Elementary Jacobian blocks", plus and minus).
    fn jac_plus_group(&self, tau: &SVector<T, N>) -> SMatrix<T, N, N> {
        if Self::Side::IS_LEFT {
            Self::exp(tau).adjoint()
        } else {
            Self::exp(&(-tau)).adjoint()
        }
    }

    /// Jacobian of `X ⊞ τ` wrt τ: `J_r(τ)` (right), `J_l(τ)` (left). It is also the reset
    /// Jacobian of [`crate::Manifold::reset_jacobian`]: `(X ⊞ δ) ⊟ (X ⊞ δ̂)` has this
    /// derivative at δ = δ̂.
    fn jac_plus_tangent(&self, tau: &SVector<T, N>) -> SMatrix<T, N, N> {
        if Self::Side::IS_LEFT {
            Self::jl(tau)
        } else {
            Self::jr(tau)
        }
    }

    /// Jacobian of `Y ⊟ X` wrt Y = `self`: `J_r⁻¹(τ)` (right), `J_l⁻¹(τ)` (left), with
    /// τ = Y ⊟ X.
    fn jac_minus_lhs(&self, other: &Self) -> SMatrix<T, N, N> {
        let tau = self.minus(other);
        if Self::Side::IS_LEFT {
            Self::jl_inv(&tau)
        } else {
            Self::jr_inv(&tau)
        }
    }

    /// Jacobian of `Y ⊟ X` wrt X = `other`: `−J_l⁻¹(τ)` (right), `−J_r⁻¹(τ)` (left), with
    /// τ = Y ⊟ X.
    fn jac_minus_rhs(&self, other: &Self) -> SMatrix<T, N, N> {
        let tau = self.minus(other);
        if Self::Side::IS_LEFT {
            -Self::jr_inv(&tau)
        } else {
            -Self::jl_inv(&tau)
        }
    }
}

/// Test support shared by the group modules: central differences on the manifold and
/// one routine that checks a group's axioms, maps and Jacobians at given points.
#[cfg(test)]
pub(crate) mod testing {
    use super::*;
    use crate::jacobian::{check_jacobian, default_step, numerical_reset_jacobian};
    use crate::manifold::Manifold;
    use approx::relative_eq;
    use proptest::prelude::*;
    use proptest::test_runner::TestCaseError;

    /// `∂f/∂e` at e = 0 by central differences with the default step.
    pub fn numerical_jacobian<const M: usize, const N: usize>(
        f: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
    ) -> SMatrix<f64, M, N> {
        let h = default_step::<f64>();
        let mut j = SMatrix::<f64, M, N>::zeros();
        for c in 0..N {
            let mut e = SVector::<f64, N>::zeros();
            e[c] = h;
            j.set_column(c, &((f(&e) - f(&(-e))) / (2.0 * h)));
        }
        j
    }

    /// Compare an analytic Jacobian with central differences of `f` (an error map that
    /// vanishes at e = 0) using [`check_jacobian`]'s tolerance.
    pub fn assert_jacobian<const M: usize, const N: usize>(
        what: &str,
        analytic: &SMatrix<f64, M, N>,
        f: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
    ) -> Result<(), TestCaseError> {
        let numerical = numerical_jacobian(f);
        check_jacobian(analytic, &numerical, default_step()).map_err(|m| {
            TestCaseError::fail(format!("{what}: {m}\nanalytic {analytic}numerical {numerical}"))
        })
    }

    /// Whether two group elements agree, measured in the tangent space.
    pub fn close<G: LieGroup<f64, N>, const N: usize>(a: &G, b: &G, tol: f64) -> bool {
        a.minus(b).norm() <= tol
    }

    /// A 3-vector with entries in (−1, 1).
    pub fn vec3() -> impl Strategy<Value = Vector3<f64>> {
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(a, b, c)| Vector3::new(a, b, c))
    }

    /// A rotation vector with angle in [0, max_angle).
    pub fn rotvec(max_angle: f64) -> impl Strategy<Value = Vector3<f64>> {
        (vec3(), 0.0..max_angle).prop_filter_map("non-zero axis", |(v, a)| {
            (v.norm() > 1e-3).then(|| v.normalize() * a)
        })
    }

    /// Everything the [`LieGroup`] trait promises, at elements x, y, z and a tangent
    /// vector τ inside the injectivity radius (rotation angle below about 2.8 rad, so that
    /// the differences below never straddle the cut at π):
    /// - group axioms: associativity, identity, inverse;
    /// - `Log(Exp(τ)) = τ`, `Exp(Log(x)) = x`, `x Exp(τ) x⁻¹ = Exp(Ad_x τ)`;
    /// - ⊞ / ⊟ laws: `x ⊞ 0 = x`, `x ⊞ (y ⊟ x) = y`, `(x ⊞ τ) ⊟ x = τ`;
    /// - J_r, J_l, their inverses and every side-aware Jacobian against central
    ///   differences on the manifold, and the reset Jacobian against
    ///   [`numerical_reset_jacobian`].
    pub fn check_group<G, const N: usize>(
        x: &G,
        y: &G,
        z: &G,
        tau: &SVector<f64, N>,
    ) -> Result<(), TestCaseError>
    where
        G: LieGroup<f64, N> + Manifold<f64, N>,
    {
        let tol = 1e-9;
        let side = <G::Side as Side>::NAME;
        // Axioms.
        prop_assert!(
            close(&x.compose(y).compose(z), &x.compose(&y.compose(z)), tol),
            "associativity ({side})"
        );
        prop_assert!(close(&x.compose(&G::identity()), x, tol) && close(&G::identity().compose(x), x, tol));
        prop_assert!(close(&x.compose(&x.inverse()), &G::identity(), tol));
        prop_assert!(close(&x.inverse().compose(x), &G::identity(), tol));
        prop_assert!(G::identity().log().norm() == 0.0);
        // Exp and Log.
        let e_tau = G::exp(tau);
        prop_assert!(
            relative_eq!(e_tau.log(), *tau, epsilon = tol),
            "log∘exp: {} vs {}",
            e_tau.log(),
            tau
        );
        prop_assert!(close(&G::exp(&x.log()), x, tol), "exp∘log");
        let conj = x.compose(&e_tau).compose(&x.inverse());
        prop_assert!(close(&conj, &G::exp(&(x.adjoint() * tau)), tol), "adjoint");
        // ⊞ / ⊟ laws, through the Manifold impl.
        prop_assert!(
            close(&x.boxplus(&SVector::zeros()), x, 1e-14),
            "x ⊞ 0 = x ({side})"
        );
        prop_assert!(
            close(&x.boxplus(&y.boxminus(x)), y, tol),
            "x ⊞ (y ⊟ x) = y ({side})"
        );
        prop_assert!(
            relative_eq!(x.boxplus(tau).boxminus(x), *tau, epsilon = tol),
            "(x ⊞ τ) ⊟ x = τ ({side})"
        );
        // Jacobians of Exp, independent of the side.
        assert_jacobian("J_r", &G::jr(tau), |e| {
            e_tau.inverse().compose(&G::exp(&(tau + e))).log()
        })?;
        assert_jacobian("J_l", &G::jl(tau), |e| {
            G::exp(&(tau + e)).compose(&e_tau.inverse()).log()
        })?;
        assert_jacobian("J_r⁻¹", &G::jr_inv(tau), |e| {
            e_tau.compose(&G::exp(e)).log() - tau
        })?;
        assert_jacobian("J_l⁻¹", &G::jl_inv(tau), |e| {
            G::exp(e).compose(&e_tau).log() - tau
        })?;
        prop_assert!(relative_eq!(
            G::jr(tau) * G::jr_inv(tau),
            SMatrix::<f64, N, N>::identity(),
            epsilon = tol
        ));
        prop_assert!(relative_eq!(
            G::jl(tau) * G::jl_inv(tau),
            SMatrix::<f64, N, N>::identity(),
            epsilon = tol
        ));
        // Side-aware Jacobians, by differences with the same side's ⊞ and ⊟.
        let x_inv = x.inverse();
        assert_jacobian("inverse", &x.jac_inverse(), |e| x.plus(e).inverse().minus(&x_inv))?;
        let xy = x.compose(y);
        assert_jacobian("compose wrt lhs", &x.jac_compose_lhs(y), |e| {
            x.plus(e).compose(y).minus(&xy)
        })?;
        assert_jacobian("compose wrt rhs", &x.jac_compose_rhs(y), |e| {
            x.compose(&y.plus(e)).minus(&xy)
        })?;
        let x_tau = x.plus(tau);
        assert_jacobian("plus wrt group", &x.jac_plus_group(tau), |e| {
            x.plus(e).plus(tau).minus(&x_tau)
        })?;
        assert_jacobian("plus wrt tangent", &x.jac_plus_tangent(tau), |e| {
            x.plus(&(tau + e)).minus(&x_tau)
        })?;
        assert_jacobian("minus wrt lhs", &x_tau.jac_minus_lhs(x), |e| {
            x_tau.plus(e).minus(x) - tau
        })?;
        assert_jacobian("minus wrt rhs", &x_tau.jac_minus_rhs(x), |e| {
            x_tau.minus(&x.plus(e)) - tau
        })?;
        // The reset Jacobian of the Manifold impl against its definition.
        let g = x.reset_jacobian(tau);
        check_jacobian(&g, &numerical_reset_jacobian(x, tau), default_step())
            .map_err(|m| TestCaseError::fail(format!("reset Jacobian ({side}): {m}")))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn exp_log_round_trip_small_mid_and_near_pi() {
        for theta in [
            Vector3::new(1e-9, -2e-9, 3e-9),
            Vector3::new(0.3, -0.2, 0.1),
            Vector3::new(0.0, 0.0, std::f64::consts::PI - 1e-7),
            Vector3::new(1.0, 2.0, -2.0).normalize() * (std::f64::consts::PI - 1e-9),
        ] {
            let back = log_so3(&exp_so3(&theta));
            assert_relative_eq!(back, theta, epsilon = 1e-12, max_relative = 1e-9);
        }
    }

    /// The series branch against the closed form `sin(θ/2)/θ`, `cos(θ/2)` (the other
    /// branch), over the whole series range and across its edge: within 2 ulp.
    #[test]
    fn exp_series_equals_the_closed_form_to_rounding() {
        let axis = Vector3::new(0.3f64, -0.5, 0.81).normalize();
        for i in 1..=400 {
            let t = 2.0 * SERIES_ANGLE * i as f64 / 300.0;
            let q = exp_so3(&(axis * t));
            let (sin, cos) = (0.5 * t).sin_cos();
            let closed = [
                cos,
                axis.x * (sin / t) * t,
                axis.y * (sin / t) * t,
                axis.z * (sin / t) * t,
            ];
            let got = [q.w, q.i, q.j, q.k];
            for (g, c) in got.iter().zip(closed) {
                assert!(
                    (g - c).abs() <= 2.0 * f64::EPSILON * c.abs(),
                    "θ = {t}: {g} vs {c}"
                );
            }
        }
    }

    /// The series branch of the logarithm against `2·atan2(‖v‖, w)/‖v‖` over the whole
    /// series range and across its edge: within 2 ulp.
    #[test]
    fn log_series_equals_the_closed_form_to_rounding() {
        let axis = Vector3::new(-0.2f64, 0.7, 0.4).normalize();
        for i in 1..=400 {
            let angle = 2.0 * (ATAN_SERIES_RATIO * i as f64 / 300.0).atan();
            let q = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
            let got = log_so3(&q);
            let v = q.imag();
            let closed = v * (2.0 * v.norm().atan2(q.w) / v.norm());
            for (g, c) in got.iter().zip(closed.iter()) {
                assert!(
                    (g - c).abs() <= 2.0 * f64::EPSILON * c.abs(),
                    "angle {angle}: {g} vs {c}"
                );
            }
        }
    }

    #[test]
    fn exp_matches_nalgebra_axis_angle() {
        let theta = Vector3::new(0.4, -1.1, 0.7);
        let ours = exp_so3(&theta);
        let theirs = UnitQuaternion::from_scaled_axis(theta);
        assert!(ours.angle_to(&theirs) < 1e-14);
    }

    #[test]
    fn left_jacobian_first_order() {
        let theta = Vector3::new(0.5, -0.3, 0.9);
        let d = Vector3::new(1e-7, -2e-7, 0.5e-7);
        let lhs = exp_so3(&(theta + d));
        let rhs = exp_so3(&(left_jacobian_so3(&theta) * d)) * exp_so3(&theta);
        assert!(lhs.angle_to(&rhs) < 1e-13);
        let rhs_r = exp_so3(&theta) * exp_so3(&(right_jacobian_so3(&theta) * d));
        assert!(lhs.angle_to(&rhs_r) < 1e-13);
    }

    #[test]
    fn series_and_closed_forms_agree_at_the_switch() {
        // Just below and at SERIES_ANGLE the two branches must give the same number.
        let t = SERIES_ANGLE;
        let t2 = t * t;
        let (s, c) = (t.sin(), t.cos());
        let pairs = [
            (series(t2, &SERIES_SINC), s / t),
            (series(t2, &SERIES_1MC_T2), (1.0 - c) / t2),
            (series(t2, &SERIES_TMS_T3), (t - s) / (t2 * t)),
            (series(t2, &SERIES_HALF_COT), t / 2.0 / (t / 2.0).tan()),
            (
                series(t2, &SERIES_JINV_SO3),
                1.0 / t2 - 1.0 / (2.0 * t * (t / 2.0).tan()),
            ),
        ];
        for (a, b) in pairs {
            assert_relative_eq!(a, b, max_relative = 1e-13, epsilon = 0.0);
        }
        assert_relative_eq!(
            sinc(t2 * (1.0 - 1e-15)),
            sinc(t2 * (1.0 + 1e-15)),
            max_relative = 1e-13
        );
        assert_relative_eq!(
            half_cot_half(t2 * (1.0 - 1e-15)),
            half_cot_half(t2 * (1.0 + 1e-15)),
            max_relative = 1e-13
        );
    }

    #[test]
    fn jacobian_inverses_are_inverses_small_mid_and_near_pi() {
        for theta in [
            Vector3::new(1e-9, -2e-9, 3e-9),
            Vector3::new(0.3, -0.2, 0.1),
            Vector3::new(1.0, 2.0, -2.0).normalize() * (std::f64::consts::PI - 1e-9),
        ] {
            assert_relative_eq!(
                left_jacobian_so3(&theta) * left_jacobian_inv_so3(&theta),
                Matrix3::identity(),
                epsilon = 1e-12
            );
            assert_relative_eq!(
                right_jacobian_so3(&theta) * right_jacobian_inv_so3(&theta),
                Matrix3::identity(),
                epsilon = 1e-12
            );
        }
    }
}
