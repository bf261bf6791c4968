//! SE(3), rigid motions in space (Solà App. D).

use core::marker::PhantomData;

use nalgebra::{
    Isometry3, Matrix3, Matrix3x6, Matrix4, RealField, SMatrix, SVector, Translation3, UnitQuaternion,
    Vector3,
};

use super::{
    exp_so3, left_jacobian_inv_so3, left_jacobian_so3, log_so3, series, skew, small_angle_sq,
    t_minus_sin_over_t3, LieGroup, Side,
};
use crate::manifold::Manifold;

/// A pose (R, t) in space with ⊞ / ⊟ on side `S`; tangent dimension 6.
///
/// Frames: the pose of a body frame b in a reference frame n, acting as
/// `p_n = R p_b + t` (R = C_b^n as a unit quaternion, t the body origin in n). Tangent
/// order **τ = (ρ, θ)**, translation first (Solà App. D): `Exp(τ) = (Exp(θ), J_l(θ) ρ)`
/// with `J_l` the SO(3) left Jacobian. With [`super::Right`] a perturbation is resolved in
/// b, with [`super::Left`] in n.
///
/// ```
/// use estim_core::lie::{LieGroup, LocalSe3};
/// use nalgebra::{UnitQuaternion, Vector3, Vector6};
///
/// let x = LocalSe3::new(UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5), Vector3::new(1.0, 0.0, 0.0));
/// // Move 1 m along the body's x axis.
/// let y = x.plus(&Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0));
/// assert!((y.translation() - Vector3::new(1.0 + 0.5f64.cos(), 0.5f64.sin(), 0.0)).norm() < 1e-12);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Se3<T: RealField + Copy, S: Side> {
    rotation: UnitQuaternion<T>,
    translation: Vector3<T>,
    side: PhantomData<S>,
}

impl<T: RealField + Copy, S: Side> Se3<T, S> {
    /// The identity pose.
    pub fn identity() -> Self {
        Self::new(UnitQuaternion::identity(), Vector3::zeros())
    }

    /// From a rotation `C_b^n` and a translation t (`p_n = R p_b + t`).
    pub fn new(rotation: UnitQuaternion<T>, translation: Vector3<T>) -> Self {
        Self {
            rotation,
            translation,
            side: PhantomData,
        }
    }

    /// From a nalgebra isometry (same convention: `p_n = iso * p_b`).
    pub fn from_isometry(iso: &Isometry3<T>) -> Self {
        Self::new(iso.rotation, iso.translation.vector)
    }

    /// As a nalgebra isometry.
    pub fn to_isometry(&self) -> Isometry3<T> {
        Isometry3::from_parts(Translation3::from(self.translation), self.rotation)
    }

    /// The rotation as a unit quaternion.
    pub fn quaternion(&self) -> UnitQuaternion<T> {
        self.rotation
    }

    /// The rotation matrix `C_b^n`.
    pub fn rotation_matrix(&self) -> Matrix3<T> {
        self.rotation.to_rotation_matrix().into_inner()
    }

    /// The translation t (body origin in the reference frame).
    pub fn translation(&self) -> Vector3<T> {
        self.translation
    }

    /// The homogeneous matrix `[R t; 0 1]`.
    pub fn matrix(&self) -> Matrix4<T> {
        self.to_isometry().to_homogeneous()
    }

    /// The same pose with ⊞ / ⊟ on the other side (or the same one).
    pub fn with_side<S2: Side>(&self) -> Se3<T, S2> {
        Se3::new(self.rotation, self.translation)
    }

    /// The transformed point `R p + t`.
    pub fn act(&self, p: &Vector3<T>) -> Vector3<T> {
        self.rotation * p + self.translation
    }

    /// Jacobian of `R p + t` wrt the pose: `[R, −R [p]×]` (right, Solà App. D) or
    /// `[I, −[R p + t]×]` (left).
    pub fn jac_act_group(&self, p: &Vector3<T>) -> Matrix3x6<T> {
        let mut j = Matrix3x6::zeros();
        if S::IS_LEFT {
            j.fixed_view_mut::<3, 3>(0, 0).copy_from(&Matrix3::identity());
            j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(&self.act(p))));
        } else {
            let r = self.rotation_matrix();
            j.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
            j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-r * skew(p)));
        }
        j
    }

    /// Jacobian of `R p + t` wrt p: R.
    pub fn jac_act_point(&self) -> Matrix3<T> {
        self.rotation_matrix()
    }
}

/// The coupling block Q(ρ, θ) of the SE(3) left Jacobian `J_l = [J_l(θ), Q; 0, J_l(θ)]`
/// (Solà App. D; Barfoot & Furgale, "Associating uncertainty with three-dimensional poses
/// for use in estimation problems", IEEE T-RO 2014), with θ× = [θ]×, ρ× = [ρ]×:
///
/// ```text
/// Q = ½ ρ× + c₁ (θ×ρ× + ρ×θ× + θ×ρ×θ×) + c₂ (θ×²ρ× + ρ×θ×² − 3 θ×ρ×θ×)
///          + c₃ (θ×ρ×θ×² + θ×²ρ×θ×),
/// c₁ = (θ − sin θ)/θ³, c₂ = (θ² + 2 cos θ − 2)/(2θ⁴), c₃ = (2θ − 3 sin θ + θ cos θ)/(2θ⁵).
/// ```
fn q_block<T: RealField + Copy>(rho: &Vector3<T>, theta: &Vector3<T>) -> Matrix3<T> {
    let t2 = theta.norm_squared();
    let c1 = t_minus_sin_over_t3(t2);
    let (c2, c3) = if t2 < small_angle_sq() {
        (series(t2, &SERIES_SE3_C2), series(t2, &SERIES_SE3_C3))
    } else {
        let t = t2.sqrt();
        let (s, c) = (t.sin(), t.cos());
        let two: T = nalgebra::convert(2.0);
        let three: T = nalgebra::convert(3.0);
        (
            (t2 + two * c - two) / (two * t2 * t2),
            (two * t - three * s + t * c) / (two * t2 * t2 * t),
        )
    };
    let p = skew(rho);
    let w = skew(theta);
    let wp = w * p;
    let pw = p * w;
    let wpw = wp * w;
    let half: T = nalgebra::convert(0.5);
    let three: T = nalgebra::convert(3.0);
    p * half + (wp + pw + wpw) * c1 + (w * wp + pw * w - wpw * three) * c2 + (wpw * w + w * wpw) * c3
}

/// Taylor coefficients in θ² of `(θ² + 2 cos θ − 2)/(2θ⁴)`.
const SERIES_SE3_C2: [f64; 8] = [
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40320.0,
    -1.0 / 3628800.0,
    1.0 / 479001600.0,
    -1.0 / 87178291200.0,
    1.0 / 20922789888000.0,
    -1.0 / 6402373705728000.0,
];
/// Taylor coefficients in θ² of `(2θ − 3 sin θ + θ cos θ)/(2θ⁵)`.
const SERIES_SE3_C3: [f64; 8] = [
    1.0 / 120.0,
    -1.0 / 2520.0,
    1.0 / 120960.0,
    -1.0 / 9979200.0,
    1.0 / 1245404160.0,
    -1.0 / 217945728000.0,
    1.0 / 50812489728000.0,
    -1.0 / 15205637551104000.0,
];

fn split<T: RealField + Copy>(tau: &SVector<T, 6>) -> (Vector3<T>, Vector3<T>) {
    (
        tau.fixed_rows::<3>(0).into_owned(),
        tau.fixed_rows::<3>(3).into_owned(),
    )
}

fn blocks<T: RealField + Copy>(tl: &Matrix3<T>, tr: &Matrix3<T>, br: &Matrix3<T>) -> SMatrix<T, 6, 6> {
    let mut m = SMatrix::<T, 6, 6>::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(tl);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(tr);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(br);
    m
}

impl<T: RealField + Copy, S: Side> LieGroup<T, 6> for Se3<T, S> {
    type Side = S;

    fn identity() -> Self {
        Se3::identity()
    }
    fn compose(&self, other: &Self) -> Self {
        // Renormalise so that long chains of ⊞ do not drift off the unit sphere.
        Self::new(
            UnitQuaternion::new_normalize((self.rotation * other.rotation).into_inner()),
            self.rotation * other.translation + self.translation,
        )
    }
    fn inverse(&self) -> Self {
        let r_inv = self.rotation.inverse();
        Self::new(r_inv, -(r_inv * self.translation))
    }
    /// `Exp(ρ, θ) = (Exp(θ), J_l(θ) ρ)` (Solà App. D).
    fn exp(tau: &SVector<T, 6>) -> Self {
        let (rho, theta) = split(tau);
        Self::new(exp_so3(&theta), left_jacobian_so3(&theta) * rho)
    }
    /// `Log(R, t) = (J_l⁻¹(θ) t, θ)`, θ = Log(R) with angle in [0, π] (Solà App. D).
    fn log(&self) -> SVector<T, 6> {
        let theta = log_so3(&self.rotation);
        let rho = left_jacobian_inv_so3(&theta) * self.translation;
        let mut tau = SVector::<T, 6>::zeros();
        tau.fixed_rows_mut::<3>(0).copy_from(&rho);
        tau.fixed_rows_mut::<3>(3).copy_from(&theta);
        tau
    }
    /// `Ad = [R, [t]× R; 0, R]` (Solà App. D).
    fn adjoint(&self) -> SMatrix<T, 6, 6> {
        let r = self.rotation_matrix();
        blocks(&r, &(skew(&self.translation) * r), &r)
    }
    /// `J_r(τ) = J_l(−τ)` (Solà App. D).
    fn jr(tau: &SVector<T, 6>) -> SMatrix<T, 6, 6> {
        Self::jl(&(-tau))
    }
    /// `J_l(ρ, θ) = [J_l(θ), Q(ρ, θ); 0, J_l(θ)]` (Solà App. D).
    fn jl(tau: &SVector<T, 6>) -> SMatrix<T, 6, 6> {
        let (rho, theta) = split(tau);
        let j = left_jacobian_so3(&theta);
        blocks(&j, &q_block(&rho, &theta), &j)
    }
    /// `J_r⁻¹(τ) = J_l⁻¹(−τ)`.
    fn jr_inv(tau: &SVector<T, 6>) -> SMatrix<T, 6, 6> {
        Self::jl_inv(&(-tau))
    }
    /// `J_l⁻¹ = [J_l⁻¹(θ), −J_l⁻¹(θ) Q J_l⁻¹(θ); 0, J_l⁻¹(θ)]` (Solà App. D), the block
    /// inverse of [`LieGroup::jl`].
    fn jl_inv(tau: &SVector<T, 6>) -> SMatrix<T, 6, 6> {
        let (rho, theta) = split(tau);
        let ji = left_jacobian_inv_so3(&theta);
        blocks(&ji, &(-(ji * q_block(&rho, &theta) * ji)), &ji)
    }
}

/// SE(3) as a manifold on side `S`. Reset Jacobian `G = J_r(δ̂)` (right) or `J_l(δ̂)`
/// (left), the SE(3) Jacobians of Exp: the derivative of `(X ⊞ δ) ⊟ (X ⊞ δ̂)` at δ = δ̂.
impl<T: RealField + Copy, S: Side> Manifold<T, 6> for Se3<T, S> {
    fn boxplus(&self, delta: &SVector<T, 6>) -> Self {
        self.plus(delta)
    }
    fn boxminus(&self, other: &Self) -> SVector<T, 6> {
        self.minus(other)
    }
    fn is_finite(&self) -> bool {
        crate::linalg::all_finite(&self.rotation.coords) && crate::linalg::all_finite(&self.translation)
    }
    fn reset_jacobian(&self, injected: &SVector<T, 6>) -> SMatrix<T, 6, 6> {
        self.jac_plus_tangent(injected)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lie::testing::{assert_jacobian, check_group, rotvec, vec3};
    use crate::lie::{Left, Right};
    use approx::assert_relative_eq;
    use nalgebra::{Point3, Vector6};
    use proptest::prelude::*;
    use proptest::test_runner::TestCaseError;
    use std::f64::consts::PI;

    fn se3<S: Side>() -> impl Strategy<Value = Se3<f64, S>> {
        (vec3(), rotvec(PI)).prop_map(|(t, r)| Se3::new(exp_so3(&r), t * 3.0))
    }

    fn tangent() -> impl Strategy<Value = Vector6<f64>> {
        (vec3(), rotvec(2.8)).prop_map(|(rho, theta)| {
            let rho = rho * 2.0;
            Vector6::new(rho.x, rho.y, rho.z, theta.x, theta.y, theta.z)
        })
    }

    fn check_action<S: Side>(x: &Se3<f64, S>, p: &Vector3<f64>) -> Result<(), TestCaseError> {
        let y = x.act(p);
        assert_jacobian(S::NAME, &x.jac_act_group(p), |e| x.plus(e).act(p) - y)?;
        assert_jacobian(S::NAME, &x.jac_act_point(), |e| x.act(&(p + e)) - y)
    }

    fn hat(tau: &Vector6<f64>) -> Matrix4<f64> {
        let mut m = Matrix4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&skew(&tau.fixed_rows::<3>(3).into_owned()));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&tau.fixed_rows::<3>(0));
        m
    }

    proptest! {
        #[test]
        fn global_se3_group_maps_and_jacobians(
            x in se3::<Left>(),
            y in se3::<Left>(),
            z in se3::<Left>(),
            t in tangent(),
        ) {
            check_group(&x, &y, &z, &t)?;
        }

        #[test]
        fn local_se3_group_maps_and_jacobians(
            x in se3::<Right>(),
            y in se3::<Right>(),
            z in se3::<Right>(),
            t in tangent(),
        ) {
            check_group(&x, &y, &z, &t)?;
        }

        #[test]
        fn se3_action_jacobians(x in se3::<Right>(), p in vec3()) {
            check_action(&x, &(p * 3.0))?;
            check_action(&x.with_side::<Left>(), &(p * 3.0))?;
        }

        #[test]
        fn se3_matches_nalgebra_isometries(x in se3::<Left>(), y in se3::<Left>(), p in vec3()) {
            let (ix, iy) = (x.to_isometry(), y.to_isometry());
            assert_relative_eq!(x.compose(&y).matrix(), (ix * iy).to_homogeneous(), epsilon = 1e-12);
            assert_relative_eq!(x.inverse().matrix(), ix.inverse().to_homogeneous(), epsilon = 1e-12);
            assert_relative_eq!(x.act(&p), (ix * Point3::from(p)).coords, epsilon = 1e-12);
        }

        #[test]
        fn se3_exp_is_the_matrix_exponential(t in tangent()) {
            assert_relative_eq!(Se3::<f64, Right>::exp(&t).matrix(), hat(&t).exp(), epsilon = 1e-10);
        }
    }

    #[test]
    fn se3_q_block_is_continuous_at_the_series_switch() {
        let rho = Vector3::new(0.7, -1.1, 0.4);
        let u = Vector3::new(1.0, 2.0, -0.5).normalize();
        let a = super::super::SERIES_ANGLE;
        let below = q_block(&rho, &(u * (a * (1.0 - 1e-15))));
        let above = q_block(&rho, &(u * (a * (1.0 + 1e-15))));
        assert_relative_eq!(below, above, epsilon = 1e-14);
    }

    #[test]
    fn se3_across_pi_and_tiny() {
        let axis = Vector3::new(0.0, 1.0, 1.0).normalize();
        let x = Se3::<f64, Right>::new(exp_so3(&(axis * (PI - 0.05))), Vector3::new(1.0, 2.0, 3.0));
        let d = Vector6::new(0.1, 0.2, 0.3, 0.0, 0.1 * axis.y, 0.1 * axis.z);
        assert_relative_eq!(x.boxplus(&d).boxminus(&x), d, epsilon = 1e-12);
        let t = Vector6::new(0.5, -0.25, 2.0, 1e-10, -2e-10, 3e-10);
        assert_relative_eq!(Se3::<f64, Left>::exp(&t).log(), t, max_relative = 1e-14);
    }
}
