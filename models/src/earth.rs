//! The WGS-84 Earth model: ellipsoid constants, radii of curvature, normal gravity,
//! Earth rate and transport rate, all resolved in the local-level NED navigation
//! frame n.
//!
//! Sources: Groves, *Principles of GNSS, Inertial, and Multisensor Integrated
//! Navigation Systems*, 2nd ed., 2013 (§2.4 for the ellipsoid, the Earth rate and
//! gravity, §5.4 for the transport-rate term of the local-navigation-frame equations),
//! and NIMA TR8350.2 (2000) for the WGS-84 constants. The equation numbers cited were
//! checked against the comments of Groves' companion MATLAB code (`Gravity_NED.m`,
//! `Nav_equations_NED.m`; `Radii_of_curvature.m` cites 2.105 for both radii).
//!
//! Latitude L and longitude λ are geodetic, rad; height h is above the ellipsoid, m.

use nalgebra::{RealField, Vector3};

use crate::position::GeodeticPosition;

/// WGS-84 semi-major (equatorial) axis a = R₀, m.
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS-84 flattening f.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS-84 first eccentricity squared e² = f (2 − f).
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);
/// WGS-84 semi-minor (polar) axis b = R_P = a (1 − f), m.
pub const WGS84_B: f64 = WGS84_A * (1.0 - WGS84_F);
/// WGS-84 Earth gravitational constant μ = GM, m³/s².
pub const WGS84_GM: f64 = 3.986_004_418e14;
/// WGS-84 Earth rotation rate Ω_ie, rad/s.
pub const OMEGA_IE: f64 = 7.292_115e-5;
/// Normal gravity on the equator γ_e, m/s² (Somigliana; NIMA TR8350.2 eq. 4-1).
pub const GAMMA_EQUATOR: f64 = 9.780_325_335_9;
/// Somigliana constant k = b γ_p / (a γ_e) − 1 (NIMA TR8350.2 eq. 4-1; Groves
/// eq. 2.134 rounds it to 0.001931853).
pub const SOMIGLIANA_K: f64 = 0.001_931_852_652_41;
/// Standard gravity g₀ = 9.80665 m/s², for unit conversions (g ↔ m/s²) at the I/O
/// edge — not a model of local gravity.
pub const STANDARD_GRAVITY: f64 = 9.806_65;

fn c<T: RealField + Copy>(x: f64) -> T {
    nalgebra::convert::<f64, T>(x)
}

/// Radii of curvature of the WGS-84 ellipsoid at a latitude, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Radii<T> {
    /// Meridian (north–south) radius of curvature R_N.
    pub meridian: T,
    /// Transverse (prime-vertical, east–west) radius of curvature R_E.
    pub transverse: T,
}

/// R_N and R_E (m) at geodetic latitude `lat` (rad) (Groves eqs. 2.105–2.106):
/// `R_N = a (1 − e²) / (1 − e² sin² L)^{3/2}`, `R_E = a / √(1 − e² sin² L)`.
pub fn radii<T: RealField + Copy>(lat: T) -> Radii<T> {
    radii_sin(lat.sin())
}

/// [`radii`] from `sin L`, for a caller that already holds it.
pub(crate) fn radii_sin<T: RealField + Copy>(s: T) -> Radii<T> {
    let e2: T = c(WGS84_E2);
    let a: T = c(WGS84_A);
    let w2 = T::one() - e2 * s * s;
    let w = w2.sqrt();
    Radii {
        meridian: a * (T::one() - e2) / (w2 * w),
        transverse: a / w,
    }
}

/// Normal gravity magnitude on the ellipsoid surface by Somigliana's formula
/// (Groves eq. 2.134): `g₀(L) = γ_e (1 + k sin² L) / √(1 − e² sin² L)`, m/s²,
/// at geodetic latitude `lat` (rad).
///
/// Normal gravity is gravitation plus the centrifugal acceleration of the Earth's
/// rotation, so a body at rest on the Earth senses `f_b = −C_n^b g_n`.
pub fn somigliana<T: RealField + Copy>(lat: T) -> T {
    let s = lat.sin();
    somigliana_sin2(s * s)
}

/// [`somigliana`] from `sin² L`.
fn somigliana_sin2<T: RealField + Copy>(s2: T) -> T {
    c::<T>(GAMMA_EQUATOR) * (T::one() + c::<T>(SOMIGLIANA_K) * s2) / (T::one() - c::<T>(WGS84_E2) * s2).sqrt()
}

/// WGS-84 normal gravity vector `g_n` (NED, m/s²) at geodetic latitude `lat` (rad) and
/// height `h` above the ellipsoid (m) (Groves eq. 2.139 for down, 2.140 for north):
///
/// - down: `g_D = g₀(L) [1 − (2/R₀)(1 + f (1 − 2 sin² L) + Ω_ie² R₀² R_P / μ) h + (3/R₀²) h²]`,
/// - north: `g_N = −8.08·10⁻⁹ h sin 2L` m/s² (the small deflection of normal gravity
///   off the ellipsoid normal above the surface),
/// - east: 0.
///
/// Valid from about −10 km to +20 km of height (a Taylor expansion in h/R₀).
pub fn normal_gravity_n<T: RealField + Copy>(lat: T, h: T) -> Vector3<T> {
    let (sin_lat, cos_lat) = lat.sin_cos();
    normal_gravity_n_trig(sin_lat, cos_lat, h)
}

/// [`normal_gravity_n`] from `sin L`, `cos L` (`sin 2L = 2 sin L cos L`).
pub(crate) fn normal_gravity_n_trig<T: RealField + Copy>(sin_lat: T, cos_lat: T, h: T) -> Vector3<T> {
    let r0: T = c(WGS84_A);
    let s2 = sin_lat * sin_lat;
    let omega: T = c(OMEGA_IE);
    let m = omega * omega * r0 * r0 * c::<T>(WGS84_B) / c::<T>(WGS84_GM);
    let two: T = c(2.0);
    let three: T = c(3.0);
    let f: T = c(WGS84_F);
    let g_d = somigliana_sin2(s2)
        * (T::one() - two / r0 * (T::one() + f * (T::one() - two * s2) + m) * h + three / (r0 * r0) * h * h);
    let g_n = c::<T>(-8.08e-9) * h * (two * sin_lat * cos_lat);
    Vector3::new(g_n, T::zero(), g_d)
}

/// How the mechanization models gravity `g_n` (NED).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum GravityModel<T> {
    /// WGS-84 normal gravity at the current latitude and height
    /// ([`normal_gravity_n`]; gravitation plus centrifugal). The default.
    #[default]
    Wgs84,
    /// A constant `(0, 0, g)` m/s², `g > 0` pointing down — for short local trials
    /// where latitude is unknown.
    Constant(T),
}

impl<T: RealField + Copy> GravityModel<T> {
    /// Gravity `g_n` (NED, m/s²) at a geodetic position.
    pub fn gravity_n(&self, p: &GeodeticPosition<T>) -> Vector3<T> {
        match *self {
            GravityModel::Wgs84 => normal_gravity_n(p.lat, p.h),
            GravityModel::Constant(g) => Vector3::new(T::zero(), T::zero(), g),
        }
    }

    /// [`Self::gravity_n`] at height `h` from `sin L`, `cos L` of the latitude.
    pub(crate) fn gravity_n_trig(&self, sin_lat: T, cos_lat: T, h: T) -> Vector3<T> {
        match *self {
            GravityModel::Wgs84 => normal_gravity_n_trig(sin_lat, cos_lat, h),
            GravityModel::Constant(g) => Vector3::new(T::zero(), T::zero(), g),
        }
    }
}

/// Earth rotation rate `ω_ie^n` (the e frame's turn rate relative to inertial space)
/// resolved in the NED frame at geodetic latitude `lat` (rad), rad/s (Groves
/// eq. 2.123): `ω_ie^n = Ω_ie (cos L, 0, −sin L)`.
pub fn earth_rate_n<T: RealField + Copy>(lat: T) -> Vector3<T> {
    let (sin_lat, cos_lat) = lat.sin_cos();
    earth_rate_n_trig(sin_lat, cos_lat)
}

/// [`earth_rate_n`] from `sin L`, `cos L`.
pub(crate) fn earth_rate_n_trig<T: RealField + Copy>(sin_lat: T, cos_lat: T) -> Vector3<T> {
    let omega: T = c(OMEGA_IE);
    Vector3::new(omega * cos_lat, T::zero(), -omega * sin_lat)
}

/// Transport rate `ω_en^n` — the turn rate of the NED frame with respect to the Earth
/// as it is carried over the curved surface, resolved in NED — rad/s (Groves eq. 5.44):
/// `ω_en^n = (v_E/(R_E + h), −v_N/(R_N + h), −v_E tan L/(R_E + h))`,
/// with `v_n = v_eb^n = (v_N, v_E, v_D)` in m/s and the radii at the latitude of `p`.
/// Singular at the poles (tan L).
pub fn transport_rate_n<T: RealField + Copy>(p: &GeodeticPosition<T>, v_n: &Vector3<T>) -> Vector3<T> {
    let (sin_lat, cos_lat) = p.lat.sin_cos();
    transport_rate_n_trig(&radii_sin(sin_lat), sin_lat / cos_lat, p.h, v_n)
}

/// [`transport_rate_n`] from the radii and `tan L` at the latitude.
pub(crate) fn transport_rate_n_trig<T: RealField + Copy>(
    r: &Radii<T>,
    tan_lat: T,
    h: T,
    v_n: &Vector3<T>,
) -> Vector3<T> {
    let re_h = r.transverse + h;
    let rn_h = r.meridian + h;
    Vector3::new(v_n.y / re_h, -v_n.x / rn_h, -v_n.y * tan_lat / re_h)
}

/// The largest |δ| (rad, exclusive) for which [`sin_cos_after`] uses its series.
pub(crate) const SIN_COS_AFTER_LIMIT: f64 = 1.0 / 1024.0;

/// `sin(φ + δ)`, `cos(φ + δ)` from `sin φ`, `cos φ` by the angle-addition formulas,
/// with `sin δ`, `cos δ` from their Taylor series to δ⁵ and δ⁶, for |δ| < 2⁻¹⁰ rad
/// (the series' truncation error is then below 10⁻²⁴; a step's change of latitude is
/// far smaller: 10⁻⁷ rad at 100 Hz and 60 m/s); `None` for larger δ. It spares the
/// mechanization step a second evaluation of the libm pair.
#[inline]
pub(crate) fn sin_cos_after<T: RealField + Copy>(sin_phi: T, cos_phi: T, delta: T) -> Option<(T, T)> {
    let limit: T = nalgebra::convert(SIN_COS_AFTER_LIMIT);
    if delta.abs() >= limit || !delta.is_finite() {
        return None;
    }
    let d2 = delta * delta;
    let c = |k: f64| -> T { nalgebra::convert(k) };
    // sin δ = δ (1 − δ²/6 (1 − δ²/20)), cos δ = 1 − δ²/2 (1 − δ²/12 (1 − δ²/30)).
    let sin_d = delta * (T::one() - d2 * c(1.0 / 6.0) * (T::one() - d2 * c(1.0 / 20.0)));
    let one_minus_cos = d2 * c(0.5) * (T::one() - d2 * c(1.0 / 12.0) * (T::one() - d2 * c(1.0 / 30.0)));
    Some((
        sin_phi + (cos_phi * sin_d - sin_phi * one_minus_cos),
        cos_phi - (sin_phi * sin_d + cos_phi * one_minus_cos),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn sine_and_cosine_after_a_small_step_are_libms_to_rounding() {
        for k in 0..2000 {
            let phi = -1.5 + 3.0 * (k as f64 * 0.618_033_988_749_9).fract();
            let delta = (k as f64 * 0.414_213_562).fract() * 2e-3 - 1e-3;
            let (s, c) = phi.sin_cos();
            let Some((sin_next, cos_next)) = sin_cos_after(s, c, delta) else {
                assert!(delta.abs() >= SIN_COS_AFTER_LIMIT);
                continue;
            };
            let (want_sin, want_cos) = (phi + delta).sin_cos();
            assert!(
                (sin_next - want_sin).abs() <= 4.0 * f64::EPSILON,
                "φ {phi}, δ {delta}"
            );
            assert!(
                (cos_next - want_cos).abs() <= 4.0 * f64::EPSILON,
                "φ {phi}, δ {delta}"
            );
        }
        assert_eq!(sin_cos_after(0.5f64.sin(), 0.5f64.cos(), 1e-3), None);
        assert_eq!(sin_cos_after(0.5f64.sin(), 0.5f64.cos(), f64::NAN), None);
    }

    #[test]
    fn radii_at_equator_and_pole() {
        let eq = radii(0.0f64);
        assert_relative_eq!(eq.transverse, WGS84_A, epsilon = 1e-6);
        assert_relative_eq!(eq.meridian, WGS84_A * (1.0 - WGS84_E2), epsilon = 1e-6);
        // At the pole both equal a² / b.
        let pole = radii(std::f64::consts::FRAC_PI_2);
        assert_relative_eq!(pole.meridian, WGS84_A * WGS84_A / WGS84_B, max_relative = 1e-12);
        assert_relative_eq!(pole.transverse, WGS84_A * WGS84_A / WGS84_B, max_relative = 1e-12);
    }

    #[test]
    fn somigliana_at_equator_and_pole() {
        assert_relative_eq!(somigliana(0.0f64), GAMMA_EQUATOR, epsilon = 1e-12);
        // WGS-84 normal gravity at the pole, γ_p = 9.8321849378 m/s² (NIMA TR8350.2 Table 3.4).
        assert_relative_eq!(
            somigliana(std::f64::consts::FRAC_PI_2),
            9.832_184_937_8,
            epsilon = 1e-9
        );
    }

    #[test]
    fn free_air_gradient() {
        // The height term is the free-air gradient, about −3.086e-6 s⁻² at mid latitudes.
        let lat = 45f64.to_radians();
        let dg = (normal_gravity_n(lat, 100.0).z - normal_gravity_n(lat, 0.0).z) / 100.0;
        assert!((dg + 3.086e-6).abs() < 0.01e-6, "{dg}");
        assert_relative_eq!(normal_gravity_n(lat, 1000.0).x, -8.08e-6, epsilon = 1e-12);
        assert_eq!(normal_gravity_n(lat, 0.0).x, 0.0);
    }

    #[test]
    fn earth_rate_magnitude_and_direction() {
        let lat = 0.7f64;
        let w = earth_rate_n(lat);
        assert_relative_eq!(w.norm(), OMEGA_IE, epsilon = 1e-18);
        // Points along the Earth's axis: up (−D) in the northern hemisphere.
        assert!(w.z < 0.0 && w.x > 0.0);
    }

    #[test]
    fn transport_rate_of_eastward_motion() {
        // Moving east along the equator at v, the frame turns about north at v/(R_E+h).
        let p = GeodeticPosition::new(0.0f64, 0.0, 100.0);
        let w = transport_rate_n(&p, &Vector3::new(0.0, 10.0, 0.0));
        assert_relative_eq!(w.x, 10.0 / (WGS84_A + 100.0), epsilon = 1e-18);
        assert_eq!(w.y, 0.0);
        assert_relative_eq!(w.z, 0.0, epsilon = 1e-18);
        // Moving north, about −east at v/(R_N+h).
        let w = transport_rate_n(&p, &Vector3::new(10.0, 0.0, 0.0));
        assert_relative_eq!(w.y, -10.0 / (radii(0.0).meridian + 100.0), epsilon = 1e-18);
    }

    #[test]
    fn constant_gravity_model() {
        let p = GeodeticPosition::new(0.3f64, 0.1, 0.0);
        assert_eq!(
            GravityModel::Constant(9.81).gravity_n(&p),
            Vector3::new(0.0, 0.0, 9.81)
        );
        assert_eq!(
            GravityModel::<f64>::Wgs84.gravity_n(&p),
            normal_gravity_n(0.3, 0.0)
        );
    }
}
