//! States on manifolds: the ⊞ / ⊟ operators, their perturbation side, and the reset
//! Jacobian used after error injection.
//!
//! A state `x` lives on an N-dimensional manifold; its error (tangent) vector
//! δ ∈ ℝᴺ is defined by `x_true = x̂ ⊞ δ`. Engines keep a covariance over δ, inject a
//! correction with ⊞ and measure differences with ⊟ (Hertzberg et al., "Integrating
//! generic sensor fusion algorithms with sound state representations through
//! encapsulation of manifolds", Information Fusion 2013, §3).
//!
//! Laws every implementation must satisfy (and which the crate's property tests check
//! for the provided types):
//! - `x ⊞ 0 = x`
//! - `x ⊞ (y ⊟ x) = y`
//! - `(x ⊞ δ) ⊟ x = δ` for δ inside the injectivity radius (‖δ‖ < π on SO(3)).

use nalgebra::{RealField, SMatrix, SVector};

/// A state on an N-dimensional manifold with ⊞ and ⊟.
///
/// # Example
/// A scalar angle on the circle, with differences wrapped to (−π, π]:
/// ```
/// use estim_core::Manifold;
/// use nalgebra::{SMatrix, SVector};
///
/// #[derive(Clone, Debug)]
/// struct Angle(f64);
///
/// impl Manifold<f64, 1> for Angle {
///     fn boxplus(&self, d: &SVector<f64, 1>) -> Self {
///         Angle(estim_core::manifold::wrap_angle(self.0 + d[0]))
///     }
///     fn boxminus(&self, other: &Self) -> SVector<f64, 1> {
///         SVector::<f64, 1>::new(estim_core::manifold::wrap_angle(self.0 - other.0))
///     }
///     fn is_finite(&self) -> bool {
///         self.0.is_finite()
///     }
/// }
///
/// let a = Angle(3.0);
/// let b = a.boxplus(&SVector::<f64, 1>::new(0.5)); // crosses +π
/// assert!(b.0 < 0.0);
/// assert!((b.boxminus(&a)[0] - 0.5).abs() < 1e-12);
/// ```
pub trait Manifold<T: RealField + Copy, const N: usize>: Clone + core::fmt::Debug {
    /// `self ⊞ delta`: move along the tangent vector `delta`.
    fn boxplus(&self, delta: &SVector<T, N>) -> Self;

    /// `self ⊟ other`: the tangent vector δ with `other ⊞ δ = self`.
    fn boxminus(&self, other: &Self) -> SVector<T, N>;

    /// Whether every number in the state is finite.
    fn is_finite(&self) -> bool;

    /// `δ ↦ self ⊞ δ`, for many increments at one point (the sigma points of an
    /// unscented transform). It must give exactly what [`Self::boxplus`] gives; a
    /// manifold whose ⊞ evaluates something at the point (a metric scale) overrides it
    /// to evaluate that once. The default calls [`Self::boxplus`].
    fn boxplus_at(&self) -> impl Fn(&SVector<T, N>) -> Self + '_ {
        move |delta| self.boxplus(delta)
    }

    /// `y ↦ y ⊟ self`, for many points against one reference (the deviations from a
    /// mean). It must give exactly what [`Self::boxminus`] gives; a manifold whose ⊟
    /// evaluates something at the reference (a metric scale) overrides it to evaluate
    /// that once. The default calls [`Self::boxminus`].
    fn boxminus_from(&self) -> impl Fn(&Self) -> SVector<T, N> + '_ {
        move |y| y.boxminus(self)
    }

    /// Reset Jacobian `G = ∂δ'/∂δ` of the error-state reset after injecting `injected`:
    /// with `x⁺ = x̂ ⊞ δ̂`, the new error is `δ' = (x̂ ⊞ δ) ⊟ x⁺`, and the covariance
    /// becomes `G P Gᵀ` (Solà, "Quaternion kinematics for the error-state Kalman
    /// filter", 2017, the ESKF reset, eqs. 284–287). Identity unless the manifold is
    /// curved; implementations must match a finite-difference derivative of that
    /// definition (see [`crate::jacobian::numerical_reset_jacobian`]).
    fn reset_jacobian(&self, injected: &SVector<T, N>) -> SMatrix<T, N, N> {
        let _ = injected;
        SMatrix::identity()
    }

    /// The reset applied to a covariance, `G P Gᵀ` with `G = reset_jacobian(injected)`.
    /// Compound states override [`Self::reset_covariance_mut`] to transform only the
    /// blocks of their curved parts (G is block-diagonal), which is what makes the
    /// reset cheap for an INS state.
    fn reset_covariance(&self, injected: &SVector<T, N>, p: &SMatrix<T, N, N>) -> SMatrix<T, N, N> {
        let mut out = *p;
        self.reset_covariance_mut(injected, &mut out);
        out
    }

    /// `(self ⊞ δ̂, G)` with `G = reset_jacobian(δ̂)`: the injected state and its reset
    /// Jacobian together. It must give exactly what [`Self::boxplus`] and
    /// [`Self::reset_jacobian`] give; a manifold whose two evaluate the same things (a
    /// geodetic position's metric scale and latitude sine) overrides it to evaluate them
    /// once. The default calls both.
    fn boxplus_with_reset_jacobian(&self, injected: &SVector<T, N>) -> (Self, SMatrix<T, N, N>) {
        (self.boxplus(injected), self.reset_jacobian(injected))
    }

    /// The engines' injection of an update: returns `self ⊞ δ̂` and applies the reset to
    /// P in place, exactly as [`Self::boxplus`] and [`Self::reset_covariance_mut`] do.
    /// The default calls both; [`crate::compound_state!`] states assemble it from their
    /// parts' [`Self::boxplus_with_reset_jacobian`], so what a part's ⊞ and its G share
    /// is evaluated once.
    fn boxplus_and_reset_mut(&self, injected: &SVector<T, N>, p: &mut SMatrix<T, N, N>) -> Self {
        self.reset_covariance_mut(injected, p);
        self.boxplus(injected)
    }

    /// [`Self::reset_covariance`] in place, `P ← G P Gᵀ`, for a symmetric P (a
    /// covariance): the engines' reset, on their own copy of the posterior. An exactly
    /// symmetric P must stay exactly symmetric (the engines store the result as it
    /// is): the default forms the product and symmetrises it.
    fn reset_covariance_mut(&self, injected: &SVector<T, N>, p: &mut SMatrix<T, N, N>) {
        let g = self.reset_jacobian(injected);
        *p = g * *p * g.transpose();
        crate::linalg::symmetrize_mut(p);
    }
}

/// Euclidean states: ⊞ is `+`, ⊟ is `−`, G = I.
impl<T: RealField + Copy, const N: usize> Manifold<T, N> for SVector<T, N> {
    fn boxplus(&self, delta: &SVector<T, N>) -> Self {
        self + delta
    }
    fn boxminus(&self, other: &Self) -> SVector<T, N> {
        self - other
    }
    fn is_finite(&self) -> bool {
        crate::linalg::all_finite(self)
    }
}

/// Wrap an angle to (−π, π].
pub fn wrap_angle<T: RealField + Copy>(a: T) -> T {
    let pi = T::pi();
    if a > -pi && a <= pi {
        // Already in range: the remainder below would return `a` itself.
        return a;
    }
    let two_pi = T::two_pi();
    let mut w = a % two_pi;
    if w > pi {
        w -= two_pi;
    } else if w <= -pi {
        w += two_pi;
    }
    w
}

/// Declare a compound state from named parts; the macro derives the tangent layout.
///
/// Each field gives its type, its tangent dimension and the name of an associated
/// constant holding its index range in the error vector. The total dimension is the
/// sum; ⊞, ⊟ and the reset Jacobian act part by part (block-diagonal G).
///
/// ```
/// use estim_core::lie::GlobalSo3;
/// use estim_core::{compound_state, Manifold};
/// use nalgebra::{Vector3, SVector};
///
/// compound_state! {
///     /// Position, velocity and attitude.
///     #[derive(Clone, Debug, PartialEq)]
///     pub struct Pva<T> {
///         /// Position, m.
///         pub p: Vector3<T>; 3 => P,
///         /// Velocity, m/s.
///         pub v: Vector3<T>; 3 => V,
///         /// Attitude, global perturbation.
///         pub q: GlobalSo3<T>; 3 => PHI,
///     }
/// }
///
/// assert_eq!(Pva::<f64>::PHI, 6..9);
/// assert_eq!(Pva::<f64>::DIM, 9);
/// let x = Pva { p: Vector3::zeros(), v: Vector3::zeros(), q: GlobalSo3::identity() };
/// let d = SVector::<f64, 9>::from_fn(|i, _| 0.01 * i as f64);
/// let y = x.boxplus(&d);
/// assert!((y.boxminus(&x) - d).norm() < 1e-12);
/// ```
#[macro_export]
macro_rules! compound_state {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident<$t:ident> {
            $(
                $(#[$fmeta:meta])*
                $fvis:vis $field:ident : $fty:ty ; $dim:literal => $konst:ident
            ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        $vis struct $name<$t: nalgebra::RealField + Copy> {
            $( $(#[$fmeta])* $fvis $field: $fty, )+
        }

        impl<$t: nalgebra::RealField + Copy> $name<$t> {
            /// Tangent (error-state) dimension.
            pub const DIM: usize = 0 $(+ $dim)+;
            $crate::compound_state!(@offsets 0usize; $($konst $dim;)+);
        }

        impl<$t: nalgebra::RealField + Copy> $crate::Manifold<$t, { 0 $(+ $dim)+ }> for $name<$t> {
            fn boxplus(&self, delta: &nalgebra::SVector<$t, { 0 $(+ $dim)+ }>) -> Self {
                Self {
                    $(
                        $field: <$fty as $crate::Manifold<$t, $dim>>::boxplus(
                            &self.$field,
                            &delta.fixed_rows::<$dim>(Self::$konst.start).into_owned(),
                        ),
                    )+
                }
            }
            fn boxminus(&self, other: &Self) -> nalgebra::SVector<$t, { 0 $(+ $dim)+ }> {
                let mut out = nalgebra::SVector::<$t, { 0 $(+ $dim)+ }>::zeros();
                $(
                    out.fixed_rows_mut::<$dim>(Self::$konst.start).copy_from(
                        &<$fty as $crate::Manifold<$t, $dim>>::boxminus(&self.$field, &other.$field),
                    );
                )+
                out
            }
            fn is_finite(&self) -> bool {
                // Every part tested, without a branch per part.
                true $(& <$fty as $crate::Manifold<$t, $dim>>::is_finite(&self.$field))+
            }
            // The parts' own ⊞ and ⊟ at a point, each prepared once.
            fn boxplus_at(&self) -> impl Fn(&nalgebra::SVector<$t, { 0 $(+ $dim)+ }>) -> Self + '_ {
                $( let $field = <$fty as $crate::Manifold<$t, $dim>>::boxplus_at(&self.$field); )+
                move |delta| Self {
                    $( $field: $field(&delta.fixed_rows::<$dim>(Self::$konst.start).into_owned()), )+
                }
            }
            fn boxminus_from(&self) -> impl Fn(&Self) -> nalgebra::SVector<$t, { 0 $(+ $dim)+ }> + '_ {
                $( let $field = <$fty as $crate::Manifold<$t, $dim>>::boxminus_from(&self.$field); )+
                move |y| {
                    let mut out = nalgebra::SVector::<$t, { 0 $(+ $dim)+ }>::zeros();
                    $( out.fixed_rows_mut::<$dim>(Self::$konst.start).copy_from(&$field(&y.$field)); )+
                    out
                }
            }
            fn reset_jacobian(
                &self,
                injected: &nalgebra::SVector<$t, { 0 $(+ $dim)+ }>,
            ) -> nalgebra::SMatrix<$t, { 0 $(+ $dim)+ }, { 0 $(+ $dim)+ }> {
                let mut g = nalgebra::SMatrix::<$t, { 0 $(+ $dim)+ }, { 0 $(+ $dim)+ }>::zeros();
                $(
                    g.fixed_view_mut::<$dim, $dim>(Self::$konst.start, Self::$konst.start).copy_from(
                        &<$fty as $crate::Manifold<$t, $dim>>::reset_jacobian(
                            &self.$field,
                            &injected.fixed_rows::<$dim>(Self::$konst.start).into_owned(),
                        ),
                    );
                )+
                g
            }
            fn reset_covariance_mut(
                &self,
                injected: &nalgebra::SVector<$t, { 0 $(+ $dim)+ }>,
                p: &mut nalgebra::SMatrix<$t, { 0 $(+ $dim)+ }, { 0 $(+ $dim)+ }>,
            ) {
                // G is block-diagonal: each part's block G_k transforms its rows and
                // columns of P (`@reset_block`).
                $(
                    let g_k = <$fty as $crate::Manifold<$t, $dim>>::reset_jacobian(
                        &self.$field,
                        &injected.fixed_rows::<$dim>(Self::$konst.start).into_owned(),
                    );
                    $crate::compound_state!(@reset_block $t; $dim; Self::$konst.start; g_k; p);
                )+
            }
            fn boxplus_and_reset_mut(
                &self,
                injected: &nalgebra::SVector<$t, { 0 $(+ $dim)+ }>,
                p: &mut nalgebra::SMatrix<$t, { 0 $(+ $dim)+ }, { 0 $(+ $dim)+ }>,
            ) -> Self {
                // Each part's ⊞ and G_k in one call, then the same block transforms
                // as `reset_covariance_mut`.
                $(
                    let ($field, g_k) = <$fty as $crate::Manifold<$t, $dim>>::boxplus_with_reset_jacobian(
                        &self.$field,
                        &injected.fixed_rows::<$dim>(Self::$konst.start).into_owned(),
                    );
                    $crate::compound_state!(@reset_block $t; $dim; Self::$konst.start; g_k; p);
                )+
                Self { $( $field, )+ }
            }
        }
    };
    (@reset_block $t_:ty; $dim_:literal; $start_:expr; $g_:ident; $p_:ident) => {{
        // Rows k of P become G_k P_k•, columns k their transpose (P is symmetric, so
        // P_•k G_kᵀ = (G_k P_k•)ᵀ), and the diagonal block G_k P_kk G_kᵀ, symmetrised:
        // the result is exactly symmetric.
        let diagonal = (0..$dim_)
            .all(|i| (0..$dim_).all(|j| i == j || $g_[(i, j)] == nalgebra::zero::<$t_>()));
        if $g_ == nalgebra::SMatrix::<$t_, $dim_, $dim_>::identity() {
            // Nothing to transform.
        } else if diagonal {
            // The same numbers as the general branch below (whose products
            // with G_k's zeros add nothing), without the 3×N products: rows
            // and columns k scaled, the diagonal block by both sides and
            // symmetrised alike.
            let start = $start_;
            let half: $t_ = nalgebra::convert(0.5);
            let n = $p_.nrows();
            for i in 0..$dim_ {
                let (r, gi) = (start + i, $g_[(i, i)]);
                for c in (0..start).chain(start + $dim_..n) {
                    let v = gi * $p_[(r, c)];
                    $p_[(r, c)] = v;
                    $p_[(c, r)] = v;
                }
            }
            for j in 0..$dim_ {
                for i in 0..=j {
                    let (gi, gj) = ($g_[(i, i)], $g_[(j, j)]);
                    let pij = $p_[(start + i, start + j)];
                    let v = ((gi * pij) * gj + (gj * pij) * gi) * half;
                    $p_[(start + i, start + j)] = v;
                    $p_[(start + j, start + i)] = v;
                }
            }
        } else {
            let start = $start_;
            let rows = $g_ * $p_.fixed_rows::<$dim_>(start);
            let kk = rows.fixed_columns::<$dim_>(start) * $g_.transpose();
            $p_.fixed_rows_mut::<$dim_>(start).copy_from(&rows);
            $p_.fixed_columns_mut::<$dim_>(start).tr_copy_from(&rows);
            let half: $t_ = nalgebra::convert(0.5);
            $p_.fixed_view_mut::<$dim_, $dim_>(start, start)
                .copy_from(&((kk + kk.transpose()) * half));
        }
    }};
    (@offsets $acc:expr; $konst:ident $dim:literal; $($rest:tt)*) => {
        /// Index range of this part in the error vector.
        pub const $konst: core::ops::Range<usize> = ($acc)..($acc + $dim);
        $crate::compound_state!(@offsets $acc + $dim; $($rest)*);
    };
    (@offsets $acc:expr;) => {};
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jacobian::numerical_reset_jacobian;
    use crate::lie::{exp_so3, left_jacobian_so3, GlobalSo3};
    use nalgebra::Vector3;
    use proptest::prelude::*;

    fn vec3() -> impl Strategy<Value = Vector3<f64>> {
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(a, b, c)| Vector3::new(a, b, c))
    }

    /// A rotation vector with angle in [0, max_angle).
    fn rotvec(max_angle: f64) -> impl Strategy<Value = Vector3<f64>> {
        (vec3(), 0.0..max_angle).prop_filter_map("non-zero axis", |(v, a)| {
            (v.norm() > 1e-3).then(|| v.normalize() * a)
        })
    }

    crate::compound_state! {
        #[derive(Clone, Debug, PartialEq)]
        struct Test<T> {
            p: Vector3<T>; 3 => P,
            q: GlobalSo3<T>; 3 => Q,
            b: nalgebra::SVector<T, 2>; 2 => B,
        }
    }

    /// ⊞ and ⊟ prepared at a point give exactly what ⊞ and ⊟ give; G against its
    /// definition, then, for a fixed P (returned), the block-wise reset against the
    /// dense `G P Gᵀ`, and exactly symmetric (the engines store it as it is).
    fn check_blockwise_reset<S: Manifold<f64, 8> + PartialEq>(
        s: &S,
        d: &nalgebra::SVector<f64, 8>,
        phase: f64,
    ) -> Result<nalgebra::SMatrix<f64, 8, 8>, TestCaseError> {
        let y = s.boxplus(d);
        prop_assert_eq!(&s.boxplus_at()(d), &y);
        prop_assert_eq!(s.boxminus_from()(&y), y.boxminus(s));
        prop_assert_eq!(y.boxminus_from()(s), s.boxminus(&y));
        let g = s.reset_jacobian(d);
        prop_assert!((g - numerical_reset_jacobian(s, d)).abs().max() < 1e-6);
        let a = nalgebra::SMatrix::<f64, 8, 8>::from_fn(|i, j| ((i * 8 + j) as f64 * phase).sin());
        let p = a * a.transpose() + nalgebra::SMatrix::<f64, 8, 8>::identity();
        let dense = g * p * g.transpose();
        let blockwise = s.reset_covariance(d, &p);
        prop_assert!((dense - blockwise).abs().max() < 1e-12 * dense.abs().max());
        prop_assert_eq!(blockwise, blockwise.transpose());
        // The injection in one call: the same state and covariance, to the bit.
        let mut injected = p;
        let x_new = s.boxplus_and_reset_mut(d, &mut injected);
        prop_assert_eq!(&x_new, &y);
        prop_assert_eq!(injected, blockwise);
        Ok(p)
    }

    /// Coordinates with a metric that depends on the point (like a geodetic position's
    /// metres per radian): `x ⊞ δ = x + δ ∘ s(x)⁻¹`, `x ⊟ y = (x − y) ∘ s(y)`, `s(x) =
    /// 1 + x²` per axis, so the reset Jacobian `diag(s(x⁺) / s(x))` is diagonal.
    #[derive(Clone, Debug, PartialEq)]
    struct Scaled<T: RealField + Copy>(nalgebra::SVector<T, 2>);

    impl<T: RealField + Copy> Scaled<T> {
        fn scale(&self) -> nalgebra::SVector<T, 2> {
            self.0.map(|v| T::one() + v * v)
        }
    }

    impl<T: RealField + Copy> Manifold<T, 2> for Scaled<T> {
        fn boxplus(&self, delta: &nalgebra::SVector<T, 2>) -> Self {
            Scaled(self.0 + delta.component_div(&self.scale()))
        }
        fn boxminus(&self, other: &Self) -> nalgebra::SVector<T, 2> {
            (self.0 - other.0).component_mul(&other.scale())
        }
        fn is_finite(&self) -> bool {
            crate::linalg::all_finite(&self.0)
        }
        fn reset_jacobian(&self, injected: &nalgebra::SVector<T, 2>) -> nalgebra::SMatrix<T, 2, 2> {
            nalgebra::SMatrix::from_diagonal(&self.boxplus(injected).scale().component_div(&self.scale()))
        }
        // The scale evaluated once, as a geodetic position's metric is.
        fn boxplus_at(&self) -> impl Fn(&nalgebra::SVector<T, 2>) -> Self + '_ {
            let s = self.scale();
            move |delta| Scaled(self.0 + delta.component_div(&s))
        }
        fn boxminus_from(&self) -> impl Fn(&Self) -> nalgebra::SVector<T, 2> + '_ {
            let s = self.scale();
            move |y| (y.0 - self.0).component_mul(&s)
        }
    }

    crate::compound_state! {
        #[derive(Clone, Debug, PartialEq)]
        struct ScaledAttitude<T> {
            q: GlobalSo3<T>; 3 => Q,
            s: Scaled<T>; 2 => S,
            b: Vector3<T>; 3 => B,
        }
    }

    crate::compound_state! {
        #[derive(Clone, Debug, PartialEq)]
        struct PoseBias<T> {
            attitude: crate::lie::GlobalSo3<T>; 3 => PHI,
            pose: crate::lie::Se2<T, crate::lie::Right>; 3 => POSE,
            bias: Vector3<T>; 3 => BIAS,
        }
    }

    proptest! {
        #[test]
        fn compound_with_lie_group_parts_round_trips_and_resets(
            x in rotvec(3.0),
            d in prop::collection::vec(-1.0..1.0f64, 9),
            px in -3.0..3.0f64,
            heading in -3.1..3.1f64,
        ) {
            use crate::lie::{LieGroup, Se2, So2};
            let s = PoseBias {
                attitude: GlobalSo3::exp(&x),
                pose: Se2::new(So2::from_angle(heading), nalgebra::Vector2::new(px, 1.0)),
                bias: Vector3::new(0.1, 0.2, 0.3),
            };
            let d = nalgebra::SVector::<f64, 9>::from_column_slice(&d);
            let y = s.boxplus(&d);
            prop_assert!((y.boxminus(&s) - d).norm() < 1e-9);
            // The attitude part moves by the global perturbation Exp(φ) ∘ q.
            let phi = d.fixed_rows::<3>(PoseBias::<f64>::PHI.start).into_owned();
            let q_expected = exp_so3(&phi) * s.attitude.quaternion();
            prop_assert!(y.attitude.quaternion().angle_to(&q_expected) < 1e-12);
            let g = s.reset_jacobian(&d);
            let g_num = numerical_reset_jacobian(&s, &d);
            prop_assert!((g - g_num).abs().max() < 1e-6, "{g} vs {g_num}");
            let g_phi = g.fixed_view::<3, 3>(PoseBias::<f64>::PHI.start, PoseBias::<f64>::PHI.start);
            prop_assert!((g_phi - left_jacobian_so3(&phi)).abs().max() < 1e-15);
        }

        #[test]
        fn compound_round_trip_and_reset(p in vec3(), x in rotvec(3.0), d in prop::collection::vec(-1.0..1.0f64, 8)) {
            let s = Test { p, q: exp_so3(&x).into(), b: nalgebra::SVector::<f64, 2>::new(1.0, 2.0) };
            let d = nalgebra::SVector::<f64, 8>::from_column_slice(&d);
            prop_assert!((s.boxplus(&d).boxminus(&s) - d).norm() < 1e-9);
            let p = check_blockwise_reset(&s, &d, 0.37)?;
            // The default G P Gᵀ of a curved part on its own is exactly symmetric too.
            let p3 = p.fixed_view::<3, 3>(3, 3).into_owned();
            let q = s.q.reset_covariance(&d.fixed_rows::<3>(3).into_owned(), &p3);
            prop_assert_eq!(q, q.transpose());
        }

        /// A part with a diagonal reset Jacobian (a point-dependent metric, like a
        /// geodetic position's) beside a rotation: the definition's G, and the
        /// block-wise reset equal to the dense `G P Gᵀ`, exactly symmetric.
        #[test]
        fn diagonal_reset_block_beside_a_rotation(
            x in rotvec(3.0), c in vec3(), d in prop::collection::vec(-1.0..1.0f64, 8),
        ) {
            let s = ScaledAttitude {
                q: exp_so3(&x).into(),
                s: Scaled(nalgebra::SVector::<f64, 2>::new(c.x, c.y)),
                b: Vector3::zeros(),
            };
            let d = nalgebra::SVector::<f64, 8>::from_column_slice(&d);
            check_blockwise_reset(&s, &d, 0.61)?;
        }
    }

    #[test]
    fn compound_layout() {
        assert_eq!(Test::<f64>::P, 0..3);
        assert_eq!(Test::<f64>::Q, 3..6);
        assert_eq!(Test::<f64>::B, 6..8);
        assert_eq!(Test::<f64>::DIM, 8);
        assert_eq!(PoseBias::<f64>::PHI, 0..3);
        assert_eq!(PoseBias::<f64>::POSE, 3..6);
        assert_eq!(PoseBias::<f64>::BIAS, 6..9);
        assert_eq!(PoseBias::<f64>::DIM, 9);
        assert_eq!(ScaledAttitude::<f64>::S, 3..5);
        assert_eq!(ScaledAttitude::<f64>::DIM, 8);
    }

    #[test]
    fn wrap_angle_range() {
        let pi = std::f64::consts::PI;
        assert!((wrap_angle(3.0 * pi) - pi).abs() < 1e-12);
        assert!((wrap_angle(-pi) - pi).abs() < 1e-12);
        assert!((wrap_angle(0.5f64) - 0.5).abs() < 1e-15);
        assert!((wrap_angle(-7.0f64) - (-7.0 + 2.0 * pi)).abs() < 1e-12);
    }
}
