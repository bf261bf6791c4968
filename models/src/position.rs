//! Geodetic position on the WGS-84 ellipsoid as a manifold state with a local NED
//! metric tangent, plus exact conversions to ECEF and to a local NED frame.
//!
//! # Tangent (error) convention
//! The error δp = (δN, δE, δD) is in **metres along the local north, east and down
//! axes** at the point (Groves, 2nd ed., 2013, §2.4.2 for the curvilinear ↔
//! metric relation):
//!
//! ```text
//! p ⊞ δp:  L' = L + δN / (R_N(L) + h)
//!          λ' = λ + δE / ((R_E(L) + h) cos L)      (wrapped to (−π, π])
//!          h' = h − δD
//! q ⊟ p:   δN = (L_q − L_p)(R_N(L_p) + h_p)
//!          δE = wrap(λ_q − λ_p)(R_E(L_p) + h_p) cos L_p
//!          δD = −(h_q − h_p)
//! ```
//!
//! so `(p ⊞ δ) ⊟ p = δ` and `p ⊞ (q ⊟ p) = q` exactly (to rounding). The scale factors
//! are evaluated at the point being perturbed, so the reset Jacobian is not the
//! identity but diagonal: `G = diag((R_N(L⁺)+h⁺)/(R_N(L)+h),
//! (R_E(L⁺)+h⁺) cos L⁺ / ((R_E(L)+h) cos L), 1)` with `p⁺ = p ⊞ δ̂` — within
//! ‖δ̂‖/R of identity (≈ 1.6·10⁻⁷ per metre injected). The chart is singular at the
//! poles (cos L = 0).

use nalgebra::{Matrix3, RealField, SMatrix, SVector, Vector3};

use estim_core::manifold::wrap_angle;
use estim_core::Manifold;

use crate::earth::{radii, radii_sin, sin_cos_after, WGS84_A, WGS84_E2};

fn c<T: RealField + Copy>(x: f64) -> T {
    nalgebra::convert::<f64, T>(x)
}

/// A geodetic position: latitude L (rad), longitude λ (rad), height h above the
/// WGS-84 ellipsoid (m). Its tangent is the local NED displacement in metres (see
/// the module documentation for ⊞ and ⊟).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeodeticPosition<T> {
    /// Geodetic latitude L, rad, in [−π/2, π/2].
    pub lat: T,
    /// Longitude λ, rad, in (−π, π].
    pub lon: T,
    /// Height above the ellipsoid h, m.
    pub h: T,
}

impl<T: RealField + Copy> GeodeticPosition<T> {
    /// A position from latitude and longitude in rad and height in m.
    pub fn new(lat: T, lon: T, h: T) -> Self {
        Self { lat, lon, h }
    }

    /// A position from latitude and longitude in degrees and height in m (input edge).
    pub fn from_degrees(lat_deg: T, lon_deg: T, h: T) -> Self {
        Self::new(
            crate::attitude::deg_to_rad(lat_deg),
            crate::attitude::deg_to_rad(lon_deg),
            h,
        )
    }

    /// The metres per radian of latitude and of longitude here:
    /// `(R_N + h, (R_E + h) cos L)` (Groves §2.4.2).
    fn metric_scale(&self) -> (T, T) {
        let (sin_lat, cos_lat) = self.lat.sin_cos();
        metric_scale_trig(sin_lat, cos_lat, self.h)
    }

    /// Earth-centred Earth-fixed Cartesian position `r_eb^e`, m (Groves eq. 2.112):
    /// `((R_E + h) cos L cos λ, (R_E + h) cos L sin λ, ((1 − e²) R_E + h) sin L)`.
    ///
    /// In f32 the ECEF coordinates (~6.4·10⁶ m) carry about 0.5 m of resolution.
    pub fn to_ecef(&self) -> Vector3<T> {
        let r_e = radii(self.lat).transverse;
        let (sl, cl) = self.lat.sin_cos();
        let (so, co) = self.lon.sin_cos();
        let e2: T = c(WGS84_E2);
        Vector3::new(
            (r_e + self.h) * cl * co,
            (r_e + self.h) * cl * so,
            ((T::one() - e2) * r_e + self.h) * sl,
        )
    }

    /// The geodetic position of an ECEF point `r_eb^e` (m), by the fixed-point
    /// iteration `L ← atan2(z + e² R_E(L) sin L, √(x² + y²))` (contraction ≈ e² per
    /// step, so 12 iterations reach rounding) and the pole-safe height
    /// `h = p cos L + z sin L − a √(1 − e² sin² L)` (cf. Groves §2.4.2). Non-finite
    /// input gives a non-finite result.
    pub fn from_ecef(r_e: &Vector3<T>) -> Self {
        let e2: T = c(WGS84_E2);
        let a: T = c(WGS84_A);
        let p = (r_e.x * r_e.x + r_e.y * r_e.y).sqrt();
        let lon = r_e.y.atan2(r_e.x);
        let mut lat = r_e.z.atan2(p * (T::one() - e2));
        for _ in 0..12 {
            let s = lat.sin();
            let r_transverse = a / (T::one() - e2 * s * s).sqrt();
            lat = (r_e.z + e2 * r_transverse * s).atan2(p);
        }
        let (s, cl) = lat.sin_cos();
        let h = p * cl + r_e.z * s - a * (T::one() - e2 * s * s).sqrt();
        Self::new(lat, lon, h)
    }

    /// The rotation from ECEF to the local NED frame at this point, `C_e^n`
    /// (`v_n = C_e^n v_e`; Groves eq. 2.150):
    /// rows `(−sin L cos λ, −sin L sin λ, cos L)`, `(−sin λ, cos λ, 0)`,
    /// `(−cos L cos λ, −cos L sin λ, −sin L)`.
    pub fn c_en(&self) -> Matrix3<T> {
        let (sl, cl) = self.lat.sin_cos();
        let (so, co) = self.lon.sin_cos();
        Matrix3::new(
            -sl * co,
            -sl * so,
            cl,
            -so,
            co,
            T::zero(),
            -cl * co,
            -cl * so,
            -sl,
        )
    }
}

/// [`GeodeticPosition`]'s metric scale `(R_N + h, (R_E + h) cos L)` from `sin L`,
/// `cos L` and h.
#[inline]
fn metric_scale_trig<T: RealField + Copy>(sin_lat: T, cos_lat: T, h: T) -> (T, T) {
    let r = radii_sin(sin_lat);
    (r.meridian + h, (r.transverse + h) * cos_lat)
}

impl<T: RealField + Copy> GeodeticPosition<T> {
    /// `self ⊞ δ` given this point's metric scale `(s_N, s_E)`.
    #[inline]
    fn boxplus_scaled(&self, delta: &SVector<T, 3>, (sn, se): (T, T)) -> Self {
        Self {
            lat: self.lat + delta.x / sn,
            lon: wrap_angle(self.lon + delta.y / se),
            h: self.h - delta.z,
        }
    }
}

impl<T: RealField + Copy> Manifold<T, 3> for GeodeticPosition<T> {
    fn boxplus(&self, delta: &SVector<T, 3>) -> Self {
        self.boxplus_at()(delta)
    }

    fn boxminus(&self, other: &Self) -> SVector<T, 3> {
        other.boxminus_from()(self)
    }

    /// ⊞ with the metric scale of this point evaluated once.
    fn boxplus_at(&self) -> impl Fn(&SVector<T, 3>) -> Self + '_ {
        let scale = self.metric_scale();
        move |delta| self.boxplus_scaled(delta, scale)
    }

    /// ⊟ with the metric scale of the reference (this point) evaluated once.
    fn boxminus_from(&self) -> impl Fn(&Self) -> SVector<T, 3> + '_ {
        let (sn, se) = self.metric_scale();
        move |q| {
            Vector3::new(
                (q.lat - self.lat) * sn,
                wrap_angle(q.lon - self.lon) * se,
                self.h - q.h,
            )
        }
    }

    fn is_finite(&self) -> bool {
        self.lat.is_finite() & self.lon.is_finite() & self.h.is_finite()
    }

    /// `G = ∂[(p ⊞ δ) ⊟ (p ⊞ δ̂)]/∂δ` at δ = δ̂: diagonal, the ratio of the metric
    /// scales at `p⁺ = p ⊞ δ̂` and at `p` (module documentation).
    fn reset_jacobian(&self, injected: &SVector<T, 3>) -> SMatrix<T, 3, 3> {
        self.boxplus_with_reset_jacobian(injected).1
    }

    /// `p⁺ = p ⊞ δ̂` and G from one latitude sine and cosine: the scale at p is ⊞'s,
    /// and the scale at p⁺ comes from the sine and cosine at p by angle addition (p⁺ is
    /// metres away), so one libm pair serves both.
    fn boxplus_with_reset_jacobian(&self, injected: &SVector<T, 3>) -> (Self, SMatrix<T, 3, 3>) {
        let (sin_lat, cos_lat) = self.lat.sin_cos();
        let (sn, se) = metric_scale_trig(sin_lat, cos_lat, self.h);
        let plus = self.boxplus_scaled(injected, (sn, se));
        let (sin_plus, cos_plus) =
            sin_cos_after(sin_lat, cos_lat, plus.lat - self.lat).unwrap_or_else(|| plus.lat.sin_cos());
        let (sn_plus, se_plus) = metric_scale_trig(sin_plus, cos_plus, plus.h);
        (
            plus,
            Matrix3::from_diagonal(&Vector3::new(sn_plus / sn, se_plus / se, T::one())),
        )
    }
}

/// A local-level NED frame fixed to the Earth at an origin, for output and for
/// comparing with truth: exact conversions through ECEF (Groves §2.4),
/// `p_n = C_e^n(origin) (r_e(p) − r_e(origin))`.
///
/// Far from the origin the NED axes of this frame no longer match the local ones (the
/// frame does not follow the Earth's curvature): a point 1 km north lies about
/// 8 cm below the origin's horizontal plane (`d²/2R`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalNed<T: RealField + Copy> {
    origin: GeodeticPosition<T>,
    r_origin_e: Vector3<T>,
    c_en: Matrix3<T>,
}

impl<T: RealField + Copy> LocalNed<T> {
    /// The frame at `origin`.
    pub fn new(origin: GeodeticPosition<T>) -> Self {
        Self {
            origin,
            r_origin_e: origin.to_ecef(),
            c_en: origin.c_en(),
        }
    }

    /// The origin.
    pub fn origin(&self) -> &GeodeticPosition<T> {
        &self.origin
    }

    /// NED coordinates `p_n` (m) of a geodetic position in this frame.
    pub fn to_ned(&self, p: &GeodeticPosition<T>) -> Vector3<T> {
        self.c_en * (p.to_ecef() - self.r_origin_e)
    }

    /// The geodetic position of NED coordinates `p_n` (m) in this frame.
    pub fn to_geodetic(&self, p_n: &Vector3<T>) -> GeodeticPosition<T> {
        GeodeticPosition::from_ecef(&(self.r_origin_e + self.c_en.transpose() * p_n))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use estim_core::jacobian::numerical_reset_jacobian;
    use proptest::prelude::*;

    fn position() -> impl Strategy<Value = GeodeticPosition<f64>> {
        (-1.4..1.4f64, -3.1..3.1f64, -500.0..5000.0f64).prop_map(|(l, o, h)| GeodeticPosition::new(l, o, h))
    }

    fn ned(max: f64) -> impl Strategy<Value = Vector3<f64>> {
        (-max..max, -max..max, -max.min(1e3)..max.min(1e3)).prop_map(|(n, e, d)| Vector3::new(n, e, d))
    }

    #[test]
    fn small_displacement_matches_local_ned() {
        let p = GeodeticPosition::from_degrees(51.0, -1.2, 80.0);
        let frame = LocalNed::new(p);
        let d = Vector3::new(3.0, -4.0, 0.5);
        let q = p.boxplus(&d);
        // Over metres the curvilinear tangent and the Cartesian NED frame agree to µm.
        assert_relative_eq!(frame.to_ned(&q), d, epsilon = 1e-5);
        assert_relative_eq!(q.boxminus(&p), d, epsilon = 1e-9);
    }

    #[test]
    fn ecef_of_known_points() {
        let eq = GeodeticPosition::new(0.0f64, 0.0, 0.0).to_ecef();
        assert_relative_eq!(eq, Vector3::new(WGS84_A, 0.0, 0.0), epsilon = 1e-9);
        let pole = GeodeticPosition::new(std::f64::consts::FRAC_PI_2, 0.3, 10.0);
        let r = pole.to_ecef();
        assert_relative_eq!(r.z, crate::earth::WGS84_B + 10.0, epsilon = 1e-6);
        let back = GeodeticPosition::from_ecef(&r);
        assert_relative_eq!(back.lat, std::f64::consts::FRAC_PI_2, epsilon = 1e-12);
        assert_relative_eq!(back.h, 10.0, epsilon = 1e-6);
    }

    #[test]
    fn longitude_wraps_across_antimeridian() {
        let p = GeodeticPosition::new(0.1f64, std::f64::consts::PI - 1e-7, 0.0);
        let q = p.boxplus(&Vector3::new(0.0, 2000.0, 0.0));
        assert!(q.lon < 0.0);
        assert_relative_eq!(q.boxminus(&p), Vector3::new(0.0, 2000.0, 0.0), epsilon = 1e-6);
    }

    proptest! {
        /// ⊞ and ⊟ prepared at a point (the metric scale evaluated once) give exactly
        /// what ⊞ and ⊟ give.
        #[test]
        fn prepared_operators_are_the_operators(p in position(), q in position(), d in ned(1e4)) {
            prop_assert_eq!(p.boxplus_at()(&d), p.boxplus(&d));
            prop_assert_eq!(p.boxminus_from()(&q), q.boxminus(&p));
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]

        #[test]
        fn boxplus_boxminus_round_trip(p in position(), d in ned(1e5)) {
            let q = p.boxplus(&d);
            prop_assert!((q.boxminus(&p) - d).norm() < 1e-7 * (1.0 + d.norm() * 1e-3));
            let back = p.boxplus(&q.boxminus(&p));
            prop_assert!((back.lat - q.lat).abs() < 1e-13);
            prop_assert!(wrap_angle(back.lon - q.lon).abs() < 1e-12);
            prop_assert!((back.h - q.h).abs() < 1e-9);
        }

        #[test]
        fn reset_jacobian_matches_definition(p in position(), d in ned(5e5)) {
            let g = p.reset_jacobian(&d);
            // ⊞ and G in one call: ⊞'s own result.
            prop_assert_eq!(p.boxplus_with_reset_jacobian(&d), (p.boxplus(&d), g));
            // Rounding in the latitude (≈1e-16 rad ≈ 1 nm) over the 6e-6 m step limits
            // the oracle to about 1e-4.
            let g_num = numerical_reset_jacobian(&p, &d);
            prop_assert!((g - g_num).abs().max() < 3e-4, "{g} vs {g_num}");
            // δ' is affine in δ, so a large step is exact and precise.
            let x_plus = p.boxplus(&d);
            for j in 0..3 {
                let mut e = Vector3::zeros();
                e[j] = 10.0;
                let col = (p.boxplus(&(d + e)).boxminus(&x_plus) - p.boxplus(&(d - e)).boxminus(&x_plus)) / 20.0;
                prop_assert!((g.column(j) - col).abs().max() < 1e-8, "{g} vs column {j} {col}");
            }
        }

        #[test]
        fn ecef_round_trip(p in position()) {
            let back = GeodeticPosition::from_ecef(&p.to_ecef());
            prop_assert!((back.lat - p.lat).abs() < 1e-13);
            prop_assert!(wrap_angle(back.lon - p.lon).abs() < 1e-13);
            prop_assert!((back.h - p.h).abs() < 1e-7);
        }

        #[test]
        fn local_ned_round_trip(p in position(), d in ned(2e4)) {
            let frame = LocalNed::new(p);
            let q = frame.to_geodetic(&d);
            prop_assert!((frame.to_ned(&q) - d).norm() < 1e-7);
            // The origin's axes: C_e^n is a rotation.
            let c_en = p.c_en();
            prop_assert!((c_en * c_en.transpose() - Matrix3::identity()).abs().max() < 1e-14);
        }
    }
}
