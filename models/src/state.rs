//! The INS nominal state and its 15-dimensional error state.
//!
//! # Error-state convention
//! With the manifold convention of estim-core, `x_true = x̂ ⊞ δ`, and the error is
//! ordered and laid out as
//!
//! | block | range | meaning | unit |
//! | --- | --- | --- | --- |
//! | [`InsState::POS`] | 0..3 | δp = (δN, δE, δD), true − estimate, local NED at x̂ | m |
//! | [`InsState::VEL`] | 3..6 | δv = v_true − v̂, NED | m/s |
//! | [`InsState::ATT`] | 6..9 | φ, attitude error resolved in n (below) | rad |
//! | [`InsState::BA`] | 9..12 | δb_a = b_a,true − b̂_a, body | m/s² |
//! | [`InsState::BG`] | 12..15 | δb_g = b_g,true − b̂_g, body | rad/s |
//!
//! # The attitude error φ (phi-angle, navigation-frame, global perturbation)
//! `C_b^n = Exp(φ) Ĉ_b^n`, i.e. `q_bn,true = Exp(φ) ⊗ q̂_bn`: the attitude is a
//! [`GlobalSo3`] (estim-core's SO(3) with the global/left perturbation, stated in the
//! type), so to first order
//!
//! `Ĉ_b^n = (I − [φ×]) C_b^n`.
//!
//! This φ is exactly the ψ (phi-angle) error of Titterton & Weston (*Strapdown
//! Inertial Navigation Technology*, 2nd ed., 2004, §12.3: `C̃ = (I − Ψ) C`), the
//! convention of the paper (Abdulrahim, Hide, Moore, Hill, eqs. 1–2). Groves (2013,
//! §14.2) defines the attitude error the other way round, `Ĉ_b^n = (I + [δψ×]) C_b^n`
//! (estimate relative to truth), so **φ = −δψ_Groves**.
//!
//! The other blocks here are *true − estimate*, whereas Titterton & Weston and the
//! paper write δv = ṽ − v (estimate − true): with our δ the paper's simplified model
//! reads δv̇ = −C_b^n δb_a − f^n × φ and φ̇ = −C_b^n δb_g (same φ, opposite δv and
//! bias-error signs), where the sensor error δf = f̂ − f equals our δb_a.
//!
//! # Reset Jacobian
//! Block-diagonal, from the parts: the geodetic block of
//! [`GeodeticPosition`] (diagonal, within ‖δp̂‖/R of
//! I), identity for velocity and biases, and `J_l(φ̂) ≈ I + ½[φ̂×]` for attitude
//! ([`GlobalSo3`]'s reset Jacobian).

use nalgebra::{RealField, UnitQuaternion, Vector3};

use estim_core::compound_state;
use estim_core::lie::GlobalSo3;

use crate::attitude::{quat_to_dcm, EulerAngles};
use crate::position::GeodeticPosition;

compound_state! {
    /// The INS nominal state: geodetic position, NED velocity, body→nav attitude and
    /// the accelerometer and gyro biases (module documentation for the error state).
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct InsState<T> {
        /// Geodetic position (L, λ rad; h m). Error δp in NED metres.
        pub position: GeodeticPosition<T>; 3 => POS,
        /// Velocity of the body relative to the Earth, resolved in NED, `v_eb^n`, m/s.
        pub v_n: Vector3<T>; 3 => VEL,
        /// Attitude body→nav, `q_bn` (C_b^n), with the global perturbation: error φ
        /// resolved in n, `q = Exp(φ) ⊗ q̂`. Dereferences to the unit quaternion.
        pub q_bn: GlobalSo3<T>; 3 => ATT,
        /// Accelerometer bias b_a, body axes, m/s² (measured = true + b_a).
        pub b_a: Vector3<T>; 3 => BA,
        /// Gyro bias b_g, body axes, rad/s (measured = true + b_g).
        pub b_g: Vector3<T>; 3 => BG,
    }
}

/// The error-state dimension of [`InsState`], 15.
pub const INS_ERROR_DIM: usize = 15;

impl<T: RealField + Copy> InsState<T> {
    /// A state with zero biases; the attitude `q_bn` (C_b^n) takes the global
    /// perturbation of [`InsState::q_bn`].
    pub fn new(position: GeodeticPosition<T>, v_n: Vector3<T>, q_bn: UnitQuaternion<T>) -> Self {
        Self {
            position,
            v_n,
            q_bn: GlobalSo3::from_quaternion(q_bn),
            b_a: Vector3::zeros(),
            b_g: Vector3::zeros(),
        }
    }

    /// The attitude as a DCM, `C_b^n`.
    pub fn c_bn(&self) -> nalgebra::Matrix3<T> {
        quat_to_dcm(&self.q_bn)
    }

    /// The attitude as ZYX Euler angles (output edge).
    pub fn euler(&self) -> EulerAngles<T> {
        EulerAngles::from_quaternion(&self.q_bn)
    }
}

/// A state whose first 15 error components are those of an [`InsState`] it contains:
/// the plain INS state and its augmentations (platform, lever arm, scale factors).
/// Aids written for the 15-state INS run on any of them through this view (their H is
/// the 15-column one padded with zeros).
pub trait InsView<T: RealField + Copy> {
    /// The INS part.
    fn ins(&self) -> &InsState<T>;
    /// The INS part, mutably.
    fn ins_mut(&mut self) -> &mut InsState<T>;
}

impl<T: RealField + Copy> InsView<T> for InsState<T> {
    fn ins(&self) -> &InsState<T> {
        self
    }
    fn ins_mut(&mut self) -> &mut InsState<T> {
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use estim_core::jacobian::numerical_reset_jacobian;
    use estim_core::lie::exp_so3;
    use estim_core::Manifold;
    use nalgebra::{SMatrix, SVector};
    use proptest::prelude::*;

    #[test]
    fn layout() {
        assert_eq!(InsState::<f64>::DIM, INS_ERROR_DIM);
        assert_eq!(InsState::<f64>::POS, 0..3);
        assert_eq!(InsState::<f64>::VEL, 3..6);
        assert_eq!(InsState::<f64>::ATT, 6..9);
        assert_eq!(InsState::<f64>::BA, 9..12);
        assert_eq!(InsState::<f64>::BG, 12..15);
    }

    #[test]
    fn attitude_error_is_global_and_matches_phi_angle_sign() {
        let x = InsState::new(
            GeodeticPosition::new(0.8, 0.1, 10.0),
            Vector3::zeros(),
            EulerAngles::new(0.1, 0.2, 1.0).to_quaternion(),
        );
        let mut d = SVector::<f64, 15>::zeros();
        let phi = Vector3::new(1e-6, -2e-6, 3e-6);
        d.fixed_rows_mut::<3>(InsState::<f64>::ATT.start).copy_from(&phi);
        let truth = x.boxplus(&d);
        // Ĉ = (I − [φ×]) C to first order (Titterton & Weston's ψ).
        let c_hat = x.c_bn();
        let approx = (nalgebra::Matrix3::identity() - estim_core::lie::skew(&phi)) * truth.c_bn();
        assert!((c_hat - approx).abs().max() < 1e-11);
        assert!((truth.q_bn.angle_to(&(exp_so3(&phi) * *x.q_bn))) < 1e-15);
    }

    fn state() -> impl Strategy<Value = InsState<f64>> {
        (
            (-1.3..1.3f64, -3.1..3.1f64, -100.0..3000.0f64),
            prop::array::uniform3(-5.0..5.0f64),
            prop::array::uniform3(-3.0..3.0f64),
            prop::array::uniform3(-0.5..0.5f64),
            prop::array::uniform3(-0.05..0.05f64),
        )
            .prop_map(|((l, o, h), v, a, ba, bg)| InsState {
                position: GeodeticPosition::new(l, o, h),
                v_n: Vector3::from(v),
                q_bn: exp_so3(&Vector3::from(a)).into(),
                b_a: Vector3::from(ba),
                b_g: Vector3::from(bg),
            })
    }

    fn delta() -> impl Strategy<Value = SVector<f64, 15>> {
        (
            prop::array::uniform3(-2e5..2e5f64),
            prop::array::uniform3(-1.0..1.0f64),
            prop::array::uniform3(-1.0..1.0f64),
            prop::array::uniform3(-0.1..0.1f64),
            prop::array::uniform3(-0.01..0.01f64),
        )
            .prop_map(|(p, v, a, ba, bg)| {
                let mut d = SVector::<f64, 15>::zeros();
                d.fixed_rows_mut::<3>(0).copy_from(&Vector3::from(p));
                d.fixed_rows_mut::<3>(3).copy_from(&Vector3::from(v));
                d.fixed_rows_mut::<3>(6).copy_from(&Vector3::from(a));
                d.fixed_rows_mut::<3>(9).copy_from(&Vector3::from(ba));
                d.fixed_rows_mut::<3>(12).copy_from(&Vector3::from(bg));
                d
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn round_trip(x in state(), d in delta()) {
            let y = x.boxplus(&d);
            let back = y.boxminus(&x);
            prop_assert!((back - d).abs().max() < 1e-6, "{}", back - d);
            // x ⊞ (y ⊟ x) = y
            let z = x.boxplus(&back);
            prop_assert!((z.boxminus(&y)).abs().max() < 1e-6);
            prop_assert!(z.q_bn.angle_to(&y.q_bn) < 1e-12);
        }

        #[test]
        fn reset_jacobian_matches_definition(x in state(), d in delta()) {
            let g = x.reset_jacobian(&d);
            let g_num = numerical_reset_jacobian(&x, &d);
            // Position block: rounding of the latitude over the 6e-6 m step (see position.rs).
            let p = InsState::<f64>::POS;
            let pos_err = (g.view((p.start, p.start), (3, 3)) - g_num.view((p.start, p.start), (3, 3))).abs().max();
            prop_assert!(pos_err < 3e-4, "{g} vs {g_num}");
            let rest = (g.view((3, 3), (12, 12)) - g_num.view((3, 3), (12, 12))).abs().max();
            prop_assert!(rest < 1e-6, "{g} vs {g_num}");
            // Cross blocks vanish (block-diagonal G).
            prop_assert!(g_num.view((0, 3), (3, 12)).abs().max() < 1e-6);
            prop_assert!(g_num.view((3, 0), (12, 3)).abs().max() < 1e-6);
            prop_assert!(g.view((0, 3), (3, 12)).abs().max() == 0.0);
        }

        /// The engines' injection in one call (the parts' ⊞ and G together) gives
        /// exactly ⊞ and the block-wise reset, on a symmetric P of mixed scales.
        #[test]
        fn injection_in_one_call_is_boxplus_and_reset(x in state(), d in delta(), phase in 0.1..3.0f64) {
            let a = SMatrix::<f64, 15, 15>::from_fn(|i, j| ((i * 15 + j) as f64 * phase).sin() * 10f64.powi(i as i32 % 3));
            let p = a * a.transpose();
            let mut reset = p;
            x.reset_covariance_mut(&d, &mut reset);
            let mut injected = p;
            let y = x.boxplus_and_reset_mut(&d, &mut injected);
            prop_assert_eq!(y, x.boxplus(&d));
            prop_assert_eq!(injected, reset);
        }
    }
}
