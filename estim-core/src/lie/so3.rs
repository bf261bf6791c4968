//! SO(3), rotations in space, on unit quaternions (Solà App. B).

use core::marker::PhantomData;
use core::ops::Deref;

use nalgebra::{Matrix3, RealField, SMatrix, SVector, UnitQuaternion, Vector3};

use super::{
    exp_so3, left_jacobian_inv_so3, left_jacobian_so3, log_so3, right_jacobian_inv_so3, right_jacobian_so3,
    skew, Left, LieGroup, Right, Side,
};
use crate::manifold::Manifold;

/// A rotation in space with ⊞ / ⊟ on side `S` ([`Left`]: global, [`Right`]: local),
/// backed by a unit quaternion. Tangent dimension 3 (a rotation vector).
///
/// Read it as the rotation from a body frame b to a reference frame n, `C_b^n`, acting
/// as `p_n = C_b^n p_b`. With [`Left`] the perturbation φ is resolved in n,
/// `C = Exp(φ) Ĉ`; with [`Right`] it is resolved in b, `C = Ĉ Exp(θ)`. The two are
/// related by the adjoint: φ = Ĉ θ.
///
/// ```
/// use estim_core::lie::{GlobalSo3, LieGroup, LocalSo3};
/// use estim_core::Manifold;
/// use nalgebra::{UnitQuaternion, Vector3};
///
/// let q = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3);
/// let global = GlobalSo3::from_quaternion(q);
/// let local = LocalSo3::from_quaternion(q);
/// let theta = Vector3::new(0.0, 0.0, 0.01); // a body-frame increment
/// let phi = q * theta; // the same increment resolved in the reference frame
/// assert!((global.boxplus(&phi).quaternion().angle_to(&local.boxplus(&theta).quaternion())) < 1e-15);
/// ```
///
/// # Quaternion API
/// An `So3` *is* a unit quaternion, with a tangent convention stated in its type; it
/// dereferences to [`UnitQuaternion`] so that nalgebra's quaternion API (`transform_vector`,
/// `inverse_transform_vector`, `angle_to`, `euler_angles`, …) reads as it would on the bare
/// quaternion, and converts from one with [`From`]. Three things to know:
/// - operators do not dereference: write `*q * v` or `q.quaternion() * r` for products;
/// - the inherent [`So3::quaternion`] (the [`UnitQuaternion`]) shadows nalgebra's
///   `UnitQuaternion::quaternion` (the raw [`nalgebra::Quaternion`]); reach the latter as
///   `(*q).quaternion()`;
/// - with [`LieGroup`] in scope, `inverse` (and any other name the two share) resolves to
///   the group's method (returning an `So3`), otherwise to nalgebra's (returning a
///   quaternion); both are the same rotation.
///
/// ```
/// use estim_core::lie::GlobalSo3;
/// use nalgebra::{UnitQuaternion, Vector3};
///
/// let q_bn: GlobalSo3<f64> = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5).into();
/// let v_b = Vector3::new(1.0, 0.0, 0.0);
/// let v_n = q_bn.transform_vector(&v_b); // nalgebra's method, through Deref
/// assert!((q_bn.inverse_transform_vector(&v_n) - v_b).norm() < 1e-15);
/// assert!((q_bn.euler_angles().2 - 0.5).abs() < 1e-15);
/// let q_cn = *q_bn * UnitQuaternion::from_euler_angles(0.1, 0.0, 0.0); // a plain quaternion
/// assert!(q_cn.angle_to(&q_bn) > 0.0);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct So3<T: RealField + Copy, S: Side> {
    q: UnitQuaternion<T>,
    side: PhantomData<S>,
}

/// SO(3) with the global (left) perturbation, `X ⊞ φ = Exp(φ) ∘ X`,
/// `X₁ ⊟ X₂ = Log(X₁ ∘ X₂⁻¹)`; reset Jacobian `G = J_l(φ̂)` ≈ `I + ½[φ̂×]`.
///
/// Read X as `C_b^n`. Then φ is resolved in n: the true attitude is
/// `C_b^n = Exp(φ) Ĉ_b^n ≈ (I + [φ×]) Ĉ_b^n`, i.e. `Ĉ_b^n ≈ (I − [φ×]) C_b^n` — exactly the
/// phi-angle (ψ) error of Titterton & Weston (2004, §12.3, `C̃ = (I − Ψ) C`). Groves (2013,
/// §14.2) defines the attitude error of the estimate relative to the truth,
/// `Ĉ ≈ (I + [δψ×]) C`, so φ = −δψ there.
pub type GlobalSo3<T> = So3<T, Left>;
/// SO(3) with the local (right) perturbation, `X ⊞ θ = X ∘ Exp(θ)`,
/// `X₁ ⊟ X₂ = Log(X₂⁻¹ ∘ X₁)`; θ is resolved in the body frame. Reset Jacobian
/// `G = J_r(θ̂)` ≈ `I − ½[θ̂×]` (Solà, "Quaternion kinematics for the error-state Kalman
/// filter", 2017, eq. 287).
pub type LocalSo3<T> = So3<T, Right>;

impl<T: RealField + Copy, S: Side> So3<T, S> {
    /// The identity rotation.
    pub fn identity() -> Self {
        Self::from_quaternion(UnitQuaternion::identity())
    }

    /// From a unit quaternion (q and −q give the same rotation).
    pub fn from_quaternion(q: UnitQuaternion<T>) -> Self {
        Self { q, side: PhantomData }
    }

    /// The unit quaternion.
    pub fn quaternion(&self) -> UnitQuaternion<T> {
        self.q
    }

    /// The rotation matrix `C_b^n`.
    pub fn rotation_matrix(&self) -> Matrix3<T> {
        self.q.to_rotation_matrix().into_inner()
    }

    /// The same rotation with ⊞ / ⊟ on the other side (or the same one).
    pub fn with_side<S2: Side>(&self) -> So3<T, S2> {
        So3::from_quaternion(self.q)
    }

    /// The rotated point `R p`.
    pub fn act(&self, p: &Vector3<T>) -> Vector3<T> {
        self.q * p
    }

    /// Jacobian of `R p` wrt the rotation: `−R [p]×` (right), `−[R p]×` (left) (Solà App. B;
    /// "Elementary Jacobian blocks", group action).
    pub fn jac_act_group(&self, p: &Vector3<T>) -> Matrix3<T> {
        if S::IS_LEFT {
            -skew(&self.act(p))
        } else {
            -self.rotation_matrix() * skew(p)
        }
    }

    /// Jacobian of `R p` wrt p: R.
    pub fn jac_act_point(&self) -> Matrix3<T> {
        self.rotation_matrix()
    }
}

/// An `So3` is its unit quaternion with a stated tangent convention; dereferencing keeps
/// nalgebra's whole quaternion API available without unwrapping (see the type's docs).
impl<T: RealField + Copy, S: Side> Deref for So3<T, S> {
    type Target = UnitQuaternion<T>;

    fn deref(&self) -> &UnitQuaternion<T> {
        &self.q
    }
}

/// The rotation of `q` with ⊞ / ⊟ on side `S` ([`So3::from_quaternion`]).
impl<T: RealField + Copy, S: Side> From<UnitQuaternion<T>> for So3<T, S> {
    fn from(q: UnitQuaternion<T>) -> Self {
        Self::from_quaternion(q)
    }
}

impl<T: RealField + Copy, S: Side> LieGroup<T, 3> for So3<T, S> {
    type Side = S;

    fn identity() -> Self {
        So3::identity()
    }
    fn compose(&self, other: &Self) -> Self {
        // Renormalise so that long chains of ⊞ do not drift off the unit sphere.
        Self::from_quaternion(UnitQuaternion::new_normalize((self.q * other.q).into_inner()))
    }
    fn inverse(&self) -> Self {
        Self::from_quaternion(self.q.inverse())
    }
    /// `Exp(θ) = (cos θ/2, sin θ/2 · u)` (Solà App. B).
    fn exp(tau: &SVector<T, 3>) -> Self {
        Self::from_quaternion(exp_so3(tau))
    }
    /// The rotation vector with angle in [0, π] (Solà App. B).
    fn log(&self) -> SVector<T, 3> {
        log_so3(&self.q)
    }
    /// `Ad_R = R` (Solà App. B).
    fn adjoint(&self) -> SMatrix<T, 3, 3> {
        self.rotation_matrix()
    }
    /// `J_r(θ) = I − (1 − cos θ)/θ² [θ]× + (θ − sin θ)/θ³ [θ]×²` (Solà App. B).
    fn jr(tau: &SVector<T, 3>) -> SMatrix<T, 3, 3> {
        right_jacobian_so3(tau)
    }
    /// `J_l(θ) = J_r(−θ)` (Solà App. B).
    fn jl(tau: &SVector<T, 3>) -> SMatrix<T, 3, 3> {
        left_jacobian_so3(tau)
    }
    /// `J_r⁻¹(θ) = I + ½[θ]× + (1/θ² − cot(θ/2)/(2θ)) [θ]×²` (Solà App. B).
    fn jr_inv(tau: &SVector<T, 3>) -> SMatrix<T, 3, 3> {
        right_jacobian_inv_so3(tau)
    }
    /// `J_l⁻¹(θ) = J_r⁻¹(−θ)` (Solà App. B).
    fn jl_inv(tau: &SVector<T, 3>) -> SMatrix<T, 3, 3> {
        left_jacobian_inv_so3(tau)
    }
}

/// SO(3) as a manifold on side `S`; usable as a part of [`crate::compound_state!`].
/// Reset Jacobian `G = J_l(φ̂)` (left) or `J_r(θ̂)` (right): the derivative of
/// `(X ⊞ δ) ⊟ (X ⊞ δ̂)` at δ = δ̂, since `Exp(δ̂ + ε) ≈ Exp(J_l(δ̂) ε) Exp(δ̂)
/// = Exp(δ̂) Exp(J_r(δ̂) ε)`.
impl<T: RealField + Copy, S: Side> Manifold<T, 3> for So3<T, S> {
    fn boxplus(&self, delta: &SVector<T, 3>) -> Self {
        self.plus(delta)
    }
    fn boxminus(&self, other: &Self) -> SVector<T, 3> {
        self.minus(other)
    }
    fn is_finite(&self) -> bool {
        crate::linalg::all_finite(&self.q.coords)
    }
    fn reset_jacobian(&self, injected: &SVector<T, 3>) -> SMatrix<T, 3, 3> {
        self.jac_plus_tangent(injected)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jacobian::numerical_reset_jacobian;
    use crate::lie::testing::{assert_jacobian, check_group, rotvec, vec3};
    use approx::assert_relative_eq;
    use proptest::prelude::*;
    use proptest::test_runner::TestCaseError;
    use std::f64::consts::PI;

    fn so3<S: Side>() -> impl Strategy<Value = So3<f64, S>> {
        rotvec(PI).prop_map(|v| So3::exp(&v))
    }

    fn check_action<S: Side>(x: &So3<f64, S>, p: &Vector3<f64>) -> Result<(), TestCaseError> {
        let y = x.act(p);
        assert_jacobian(S::NAME, &x.jac_act_group(p), |e| x.plus(e).act(p) - y)?;
        assert_jacobian(S::NAME, &x.jac_act_point(), |e| x.act(&(p + e)) - y)
    }

    proptest! {
        #[test]
        fn global_so3_group_maps_and_jacobians(
            x in so3::<Left>(),
            y in so3::<Left>(),
            z in so3::<Left>(),
            t in rotvec(2.8),
        ) {
            check_group(&x, &y, &z, &t)?;
        }

        #[test]
        fn local_so3_group_maps_and_jacobians(
            x in so3::<Right>(),
            y in so3::<Right>(),
            z in so3::<Right>(),
            t in rotvec(2.8),
        ) {
            check_group(&x, &y, &z, &t)?;
        }

        #[test]
        fn so3_action_jacobians(x in so3::<Right>(), p in vec3()) {
            check_action(&x, &(p * 3.0))?;
            check_action(&x.with_side::<Left>(), &(p * 3.0))?;
        }

        #[test]
        fn so3_boxplus_boxminus_round_trip_close_to_pi(x in rotvec(PI - 2e-5), d in rotvec(PI - 1e-4)) {
            let g = GlobalSo3::from_quaternion(exp_so3(&x));
            prop_assert!((g.boxplus(&d).boxminus(&g) - d).norm() < 1e-9);
            let l = g.with_side::<Right>();
            prop_assert!((l.boxplus(&d).boxminus(&l) - d).norm() < 1e-9);
        }

        #[test]
        fn so3_boxminus_then_boxplus_recovers_rotation_close_to_pi(
            a in rotvec(PI - 2e-5),
            b in rotvec(PI - 2e-5),
        ) {
            let (ga, gb) = (GlobalSo3::exp(&a), GlobalSo3::exp(&b));
            prop_assert!(ga.boxplus(&gb.boxminus(&ga)).angle_to(&gb) < 1e-9);
            let (la, lb) = (LocalSo3::exp(&a), LocalSo3::exp(&b));
            prop_assert!(la.boxplus(&lb.boxminus(&la)).angle_to(&lb) < 1e-9);
        }

        #[test]
        fn so3_reset_jacobians_match_definition(x in rotvec(3.0), d in rotvec(2.5)) {
            let g = GlobalSo3::exp(&x);
            let (jac, jac_num) = (g.reset_jacobian(&d), numerical_reset_jacobian(&g, &d));
            prop_assert!((jac - jac_num).abs().max() < 1e-6, "{jac} vs {jac_num}");
            let l = LocalSo3::exp(&x);
            let (jac, jac_num) = (l.reset_jacobian(&d), numerical_reset_jacobian(&l, &d));
            prop_assert!((jac - jac_num).abs().max() < 1e-6, "{jac} vs {jac_num}");
        }

        #[test]
        fn so3_sides_are_the_stated_formulas(x in rotvec(PI), d in rotvec(2.8)) {
            let q = exp_so3(&x);
            let (g, l) = (GlobalSo3::from_quaternion(q), LocalSo3::from_quaternion(q));
            // Left: q ⊞ φ = Exp(φ) ⊗ q, q₁ ⊟ q₂ = Log(q₁ ⊗ q₂⁻¹), G = J_l(φ).
            let q_left = exp_so3(&d) * q;
            prop_assert!(g.boxplus(&d).quaternion().angle_to(&q_left) < 1e-12);
            let diff = GlobalSo3::from_quaternion(q_left).boxminus(&g);
            assert_relative_eq!(diff, log_so3(&(q_left * q.inverse())), epsilon = 1e-12);
            assert_relative_eq!(diff, d, epsilon = 1e-9);
            assert_relative_eq!(g.reset_jacobian(&d), left_jacobian_so3(&d), epsilon = 1e-14);
            // Right: q ⊞ θ = q ⊗ Exp(θ), q₁ ⊟ q₂ = Log(q₂⁻¹ ⊗ q₁), G = J_r(θ).
            let q_right = q * exp_so3(&d);
            prop_assert!(l.boxplus(&d).quaternion().angle_to(&q_right) < 1e-12);
            let diff = LocalSo3::from_quaternion(q_right).boxminus(&l);
            assert_relative_eq!(diff, log_so3(&(q.inverse() * q_right)), epsilon = 1e-12);
            assert_relative_eq!(diff, d, epsilon = 1e-9);
            assert_relative_eq!(l.reset_jacobian(&d), right_jacobian_so3(&d), epsilon = 1e-14);
        }

        #[test]
        fn so3_derefs_to_its_quaternion(x in rotvec(PI), p in vec3()) {
            let q = exp_so3(&x);
            let (g, l): (GlobalSo3<f64>, LocalSo3<f64>) = (q.into(), q.into());
            prop_assert_eq!(*g, q);
            prop_assert_eq!(*l, q);
            prop_assert_eq!(g.transform_vector(&p), q.transform_vector(&p));
            prop_assert_eq!(g.act(&p), q * p);
            prop_assert_eq!(g, GlobalSo3::from_quaternion(q));
        }
    }

    #[test]
    fn global_so3_crossing_pi_round_trips() {
        let q = GlobalSo3::exp(&Vector3::new(0.0, 0.0, PI - 1e-6));
        // Crossing π: the difference is the short way round.
        let r = q.boxplus(&Vector3::new(0.0, 0.0, 2e-6));
        let d = r.boxminus(&q);
        assert!((d - Vector3::new(0.0, 0.0, 2e-6)).norm() < 1e-9, "{d}");
        let back = r.log();
        assert!((back.z + PI - 1e-6).abs() < 1e-9, "{back}");
    }

    #[test]
    fn so3_near_pi_the_difference_is_the_short_way_round() {
        let x = LocalSo3::exp(&Vector3::new(0.0, 0.0, PI - 0.05));
        let d = Vector3::new(0.0, 0.0, 0.1);
        let y = x.boxplus(&d);
        assert_relative_eq!(y.boxminus(&x), d, epsilon = 1e-12);
        assert_relative_eq!(y.log(), Vector3::new(0.0, 0.0, -PI + 0.05), epsilon = 1e-12);
        let g = GlobalSo3::exp(&(Vector3::new(1.0, 1.0, 0.0).normalize() * (PI - 1e-7)));
        assert_relative_eq!(
            g.boxplus(&(Vector3::new(1.0, 1.0, 0.0).normalize() * 2e-7))
                .boxminus(&g)
                .norm(),
            2e-7,
            epsilon = 1e-12
        );
    }

    #[test]
    fn so3_tiny_angles_are_exact() {
        let t = Vector3::new(1e-10, -3e-10, 2e-10);
        let x = LocalSo3::exp(&t);
        assert_relative_eq!(x.log(), t, max_relative = 1e-14);
        assert_relative_eq!(
            LocalSo3::jr_inv(&t),
            Matrix3::identity() + skew(&t) * 0.5,
            epsilon = 1e-18
        );
    }

    #[test]
    fn so3_in_f32() {
        let t = Vector3::new(0.3f32, -0.2, 0.9);
        let x = GlobalSo3::<f32>::exp(&t);
        assert!((x.log() - t).norm() < 1e-6);
        assert!((x.boxplus(&t).boxminus(&x) - t).norm() < 1e-5);
    }
}
