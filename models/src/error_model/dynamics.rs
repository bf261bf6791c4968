//! The continuous-time error dynamics `δẋ = F δx + G w` of the 15 core states, built
//! block by block so that augmented models can reuse them at their own offsets.
//!
//! See the [module documentation](super) for the equations and their derivation.

use nalgebra::{Matrix3, RealField, SMatrix, Vector3};

use estim_core::lie::{exp_so3, skew};
use estim_core::Manifold;

use crate::attitude::quat_to_dcm;
use crate::earth::{
    earth_rate_n, radii, somigliana, transport_rate_n, GravityModel, OMEGA_IE, SOMIGLIANA_K, WGS84_A,
    WGS84_B, WGS84_E2, WGS84_F, WGS84_GM,
};
use crate::position::GeodeticPosition;
use crate::state::InsState;
use crate::strapdown::{BodyIncrements, StrapdownConfig, StrapdownInput};

use super::{BiasModel, ErrorModelError, ErrorModelTerms, ImuNoise};

fn c<T: RealField + Copy>(x: f64) -> T {
    nalgebra::convert::<f64, T>(x)
}

/// Where the five core 3-blocks (δp, δv, φ, δb_a, δb_g) sit in an error vector of
/// dimension N — the 15-state INS at [`CoreLayout::INS`], or the same blocks inside an
/// augmented state (scale factors, lever arm, platform states appended or interleaved).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CoreLayout {
    /// First index of δp (NED, m).
    pub pos: usize,
    /// First index of δv (NED, m/s).
    pub vel: usize,
    /// First index of φ (nav frame, rad).
    pub att: usize,
    /// First index of δb_a (body, m/s²).
    pub ba: usize,
    /// First index of δb_g (body, rad/s).
    pub bg: usize,
}

impl CoreLayout {
    /// The layout of [`InsState`]: δp 0..3, δv 3..6, φ 6..9, δb_a 9..12, δb_g 12..15.
    pub const INS: CoreLayout = CoreLayout {
        pos: InsState::<f64>::POS.start,
        vel: InsState::<f64>::VEL.start,
        att: InsState::<f64>::ATT.start,
        ba: InsState::<f64>::BA.start,
        bg: InsState::<f64>::BG.start,
    };

    /// Check that every block fits in an N-dimensional error vector.
    pub fn check(&self, n: usize) -> Result<(), ErrorModelError> {
        for (what, start) in [
            ("δp", self.pos),
            ("δv", self.vel),
            ("φ", self.att),
            ("δb_a", self.ba),
            ("δb_g", self.bg),
        ] {
            if start.checked_add(3).is_none_or(|end| end > n) {
                return Err(ErrorModelError::Layout {
                    block: what,
                    start,
                    dim: n,
                });
            }
        }
        Ok(())
    }
}

/// The nominal quantities the error dynamics are evaluated at over one step from
/// `x̂_k` over an IMU input of length Δt — rate samples
/// ([`ImuInterval`](crate::strapdown::ImuInterval)) or increments
/// ([`ImuIncrements`](crate::strapdown::ImuIncrements)), any [`StrapdownInput`]
/// (module documentation, "Linearisation point").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearisation<T: RealField + Copy> {
    /// Mid-interval attitude `Ĉ_b^n(t_k + Δt/2) = Ĉ_b^n(t_k) Exp(α/2)`, α the
    /// bias-corrected attitude increment (the coning rotation vector of the
    /// bias-corrected gyro samples, or `Δθ̃ − b̂_g Δt`), Earth terms off.
    pub c_bn: Matrix3<T>,
    /// Interval-mean specific force resolved in n, `f̄^n = Ĉ_b^n(t_k) Δv_b / Δt`, with
    /// `Δv_b` the mechanization's own bias-corrected specific-force increment
    /// (Earth terms off), m/s².
    pub f_n: Vector3<T>,
    /// Interval-mean bias-corrected angular rate, body, rad/s: `½(ω̃₀ + ω̃₁) − b̂_g`
    /// for rate samples, `α/Δt` for increments
    /// ([`StrapdownInput::mean_rates`]; for augmentations such as gyro scale factors).
    pub omega_ib_b: Vector3<T>,
    /// Interval-mean bias-corrected specific force, body, m/s²: `½(f̃₀ + f̃₁) − b̂_a`
    /// for rate samples, `Δv_b/Δt` for increments (for augmentations such as
    /// accelerometer scale factors).
    pub f_ib_b: Vector3<T>,
    /// Velocity at the start of the interval, NED, m/s.
    pub v_n: Vector3<T>,
    /// Position at the start of the interval.
    pub position: GeodeticPosition<T>,
    /// Step length, s.
    pub dt: T,
}

impl<T: RealField + Copy> Linearisation<T> {
    /// The linearisation point of a step of `config`'s mechanization from `x` over
    /// `imu`, `dt` s (finite, > 0).
    pub fn new(
        config: &StrapdownConfig<T>,
        x: &InsState<T>,
        imu: &impl StrapdownInput<T>,
        dt: T,
    ) -> Result<Self, ErrorModelError> {
        if !(dt > T::zero() && dt.is_finite()) {
            return Err(ErrorModelError::InvalidTimeStep(
                nalgebra::try_convert(dt).unwrap_or(f64::NAN),
            ));
        }
        if !x.is_finite() {
            return Err(ErrorModelError::NonFinite("state"));
        }
        if !imu.is_finite() {
            return Err(ErrorModelError::NonFinite("IMU sample"));
        }
        let corrected = imu.bias_corrected(&x.b_g, &x.b_a, dt);
        let inc = corrected.body_increments(None, config.interpolation, dt);
        Self::from_corrected(x, &corrected, &inc, dt)
    }

    /// The linearisation point from the bias-corrected input and its increments with
    /// the Earth terms off (`corrected.body_increments(None, …)`), after the checks of
    /// [`Self::new`].
    pub(crate) fn from_corrected(
        x: &InsState<T>,
        corrected: &impl StrapdownInput<T>,
        inc: &BodyIncrements<T>,
        dt: T,
    ) -> Result<Self, ErrorModelError> {
        let half: T = c(0.5);
        let mean = corrected.mean_rates(dt);
        let lin = Self {
            c_bn: quat_to_dcm(&(*x.q_bn * exp_so3(&(inc.alpha_nb * half)))),
            f_n: x.q_bn.transform_vector(&inc.dv_b) / dt,
            omega_ib_b: mean.omega_ib_b,
            f_ib_b: mean.f_ib_b,
            v_n: x.v_n,
            position: x.position,
            dt,
        };
        let finite = estim_core::linalg::all_finite(&lin.c_bn) && estim_core::linalg::all_finite(&lin.f_n);
        if !finite {
            return Err(ErrorModelError::NonFinite("linearisation point"));
        }
        Ok(lin)
    }
}

/// The non-zero 3×3 blocks of the core 15-state `F` and of the noise density
/// `G Q Gᵀ`, at one [`Linearisation`] (module documentation for every block).
///
/// Unlisted blocks are zero. `F_pv = I` always; `F_v,ba = F_φ,bg = −Ĉ_b^n`; the bias
/// blocks are diagonal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreBlocks<T: RealField + Copy> {
    /// `∂δṗ/∂δp`: curvilinear-to-NED-metre terms (Full only), s⁻¹.
    pub f_pp: Matrix3<T>,
    /// `∂δv̇/∂δp`: gravity gradient and the Coriolis/transport position terms, s⁻².
    pub f_vp: Matrix3<T>,
    /// `∂δv̇/∂δv`: `−[(2ω_ie + ω_en)×] + [v×] ∂ω_en/∂v`, s⁻¹.
    pub f_vv: Matrix3<T>,
    /// `∂δv̇/∂φ = −[f̄^n×]`, m/s² per rad.
    pub f_vphi: Matrix3<T>,
    /// `∂δv̇/∂δb_a = −Ĉ_b^n`.
    pub f_vba: Matrix3<T>,
    /// `∂φ̇/∂δp = −∂ω_in/∂δp`, rad/s per m.
    pub f_phip: Matrix3<T>,
    /// `∂φ̇/∂δv = −∂ω_en/∂v`, rad per m.
    pub f_phiv: Matrix3<T>,
    /// `∂φ̇/∂φ = −[ω_in×]`, s⁻¹.
    pub f_phiphi: Matrix3<T>,
    /// `∂φ̇/∂δb_g = −Ĉ_b^n`.
    pub f_phibg: Matrix3<T>,
    /// Diagonal of `∂δḃ_a/∂δb_a` (`−1/τ` for Gauss–Markov, else 0), s⁻¹.
    pub f_baba: Vector3<T>,
    /// Diagonal of `∂δḃ_g/∂δb_g`, s⁻¹.
    pub f_bgbg: Vector3<T>,
    /// `Ĉ diag(σ_vrw²) Ĉᵀ`, the velocity noise density, (m/s²)²/Hz.
    pub q_vv: Matrix3<T>,
    /// `Ĉ diag(σ_arw²) Ĉᵀ`, the attitude noise density, (rad/s)²/Hz.
    pub q_phiphi: Matrix3<T>,
    /// Diagonal accelerometer-bias driving-noise PSD, (m/s²)²/s.
    pub q_ba: Vector3<T>,
    /// Diagonal gyro-bias driving-noise PSD, (rad/s)²/s.
    pub q_bg: Vector3<T>,
}

impl<T: RealField + Copy> CoreBlocks<T> {
    /// The blocks for `terms` with `config`'s mechanization and `noise`'s densities.
    /// Fails like [`PhiAngleModel::new`](super::PhiAngleModel::new) on an invalid
    /// noise model, and with [`ErrorModelError::Domain`] at a pole (Full terms).
    ///
    /// With [`ErrorModelTerms::Full`] every term the mechanization contains is
    /// linearised (Earth rate, transport rate and Coriolis as `config` enables them,
    /// the gravity model's gradient, and the curvilinear position terms); with
    /// [`ErrorModelTerms::LowCost`] only the paper's eqs. 5 and 11.
    pub fn new(
        lin: &Linearisation<T>,
        terms: ErrorModelTerms,
        config: &StrapdownConfig<T>,
        noise: &ImuNoise<T>,
    ) -> Result<Self, ErrorModelError> {
        noise.validate()?;
        let zero = Matrix3::zeros();
        let c_bn = lin.c_bn;
        let mut b = Self {
            f_pp: zero,
            f_vp: zero,
            f_vv: zero,
            f_vphi: -skew(&lin.f_n),
            f_vba: -c_bn,
            f_phip: zero,
            f_phiv: zero,
            f_phiphi: zero,
            f_phibg: -c_bn,
            f_baba: noise.accel_bias.decay_rate(),
            f_bgbg: noise.gyro_bias.decay_rate(),
            q_vv: c_bn
                * Matrix3::from_diagonal(&noise.accel_vrw.component_mul(&noise.accel_vrw))
                * c_bn.transpose(),
            q_phiphi: c_bn
                * Matrix3::from_diagonal(&noise.gyro_arw.component_mul(&noise.gyro_arw))
                * c_bn.transpose(),
            q_ba: noise.accel_bias.psd(),
            q_bg: noise.gyro_bias.psd(),
        };
        if terms == ErrorModelTerms::Full {
            b.add_earth_terms(lin, config)?;
        }
        Ok(b)
    }

    /// The Full-model terms (module documentation, eqs. (F1)–(F4)).
    fn add_earth_terms(
        &mut self,
        lin: &Linearisation<T>,
        config: &StrapdownConfig<T>,
    ) -> Result<(), ErrorModelError> {
        let p = &lin.position;
        let v = &lin.v_n;
        let (s, cl) = p.lat.sin_cos();
        if !cl.is_finite() || cl <= T::default_epsilon().sqrt() {
            return Err(ErrorModelError::Domain("latitude at or beyond a pole"));
        }
        let tan = s / cl;
        let r = radii(p.lat);
        let rn = r.meridian + p.h;
        let re = r.transverse + p.h;
        if !(rn > T::zero() && re > T::zero()) {
            return Err(ErrorModelError::Domain("height below the centre of curvature"));
        }
        let e2: T = c(WGS84_E2);
        let w2 = T::one() - e2 * s * s;
        // dR_N/dL = 3 R_N e² sin L cos L / (1 − e² sin² L), dR_E/dL = R_E e² sin L cos L / (…).
        let drn = c::<T>(3.0) * r.meridian * e2 * s * cl / w2;
        let dre = r.transverse * e2 * s * cl / w2;
        let z = T::zero();

        // (F1) Curvilinear position → NED metres: δṗ = δv + F_pp δp.
        let k = dre / re - tan;
        self.f_pp = Matrix3::new(
            -v.z / rn,
            z,
            v.x / rn,
            -k * v.y / rn,
            k * v.x / rn - v.z / re,
            v.y / re,
            z,
            z,
            z,
        );

        // Rate partials. δL = δN / (R_N + h), δh = −δD.
        let (w_ie, dw_ie_dp) = if config.earth_rate {
            let omega: T = c(OMEGA_IE);
            let mut d = Matrix3::zeros();
            d.set_column(0, &(Vector3::new(-s, z, -cl) * (omega / rn)));
            (earth_rate_n(p.lat), d)
        } else {
            (Vector3::zeros(), Matrix3::zeros())
        };
        let (w_en, dw_en_dv, dw_en_dp) = if config.transport_rate {
            let dv = Matrix3::new(z, T::one() / re, z, -T::one() / rn, z, z, z, -tan / re, z);
            let d_lat = Vector3::new(
                -v.y * dre / (re * re),
                v.x * drn / (rn * rn),
                -v.y * (T::one() / (cl * cl * re) - tan * dre / (re * re)),
            );
            let d_h = Vector3::new(-v.y / (re * re), v.x / (rn * rn), v.y * tan / (re * re));
            let mut dp = Matrix3::zeros();
            dp.set_column(0, &(d_lat / rn));
            dp.set_column(2, &(-d_h));
            (transport_rate_n(p, v), dv, dp)
        } else {
            (Vector3::zeros(), Matrix3::zeros(), Matrix3::zeros())
        };

        // (F2) Attitude: φ̇ = −ω_in × φ − δω_in − Ĉ δb_g.
        self.f_phiphi = -skew(&(w_ie + w_en));
        self.f_phip = -(dw_ie_dp + dw_en_dp);
        self.f_phiv = -dw_en_dv;

        // (F3) Velocity: −(2ω_ie + ω_en) × δv − (2δω_ie + δω_en) × v.
        if config.coriolis {
            let two: T = c(2.0);
            let v_x = skew(v);
            self.f_vv = -skew(&(w_ie * two + w_en)) + v_x * dw_en_dv;
            self.f_vp = v_x * (dw_ie_dp * two + dw_en_dp);
        }
        // (F4) Gravity gradient δg.
        if let GravityModel::Wgs84 = config.gravity {
            self.f_vp += normal_gravity_gradient(p)?;
        }
        Ok(())
    }

    /// Write the core blocks of `F` into `f` at `layout` (entries outside the core
    /// blocks are left untouched; the core blocks' zero entries are written).
    pub fn write_dynamics<const N: usize>(
        &self,
        f: &mut SMatrix<T, N, N>,
        layout: &CoreLayout,
    ) -> Result<(), ErrorModelError> {
        layout.check(N)?;
        let l = layout;
        let zero = Matrix3::zeros();
        let rows = [
            (
                l.pos,
                [
                    (l.pos, self.f_pp),
                    (l.vel, Matrix3::identity()),
                    (l.att, zero),
                    (l.ba, zero),
                    (l.bg, zero),
                ],
            ),
            (
                l.vel,
                [
                    (l.pos, self.f_vp),
                    (l.vel, self.f_vv),
                    (l.att, self.f_vphi),
                    (l.ba, self.f_vba),
                    (l.bg, zero),
                ],
            ),
            (
                l.att,
                [
                    (l.pos, self.f_phip),
                    (l.vel, self.f_phiv),
                    (l.att, self.f_phiphi),
                    (l.ba, zero),
                    (l.bg, self.f_phibg),
                ],
            ),
            (
                l.ba,
                [
                    (l.pos, zero),
                    (l.vel, zero),
                    (l.att, zero),
                    (l.ba, Matrix3::from_diagonal(&self.f_baba)),
                    (l.bg, zero),
                ],
            ),
            (
                l.bg,
                [
                    (l.pos, zero),
                    (l.vel, zero),
                    (l.att, zero),
                    (l.ba, zero),
                    (l.bg, Matrix3::from_diagonal(&self.f_bgbg)),
                ],
            ),
        ];
        for (r, cols) in rows {
            for (col, block) in cols {
                f.fixed_view_mut::<3, 3>(r, col).copy_from(&block);
            }
        }
        Ok(())
    }

    /// Write the core blocks of the noise density `Q_c = G Q Gᵀ` into `q_c` at
    /// `layout` (the 5×5 core block grid is written, zeros included).
    pub fn write_noise_density<const N: usize>(
        &self,
        q_c: &mut SMatrix<T, N, N>,
        layout: &CoreLayout,
    ) -> Result<(), ErrorModelError> {
        layout.check(N)?;
        let l = layout;
        let blocks = [l.pos, l.vel, l.att, l.ba, l.bg];
        for r in blocks {
            for col in blocks {
                q_c.fixed_view_mut::<3, 3>(r, col).fill(T::zero());
            }
        }
        q_c.fixed_view_mut::<3, 3>(l.vel, l.vel).copy_from(&self.q_vv);
        q_c.fixed_view_mut::<3, 3>(l.att, l.att).copy_from(&self.q_phiphi);
        q_c.fixed_view_mut::<3, 3>(l.ba, l.ba)
            .copy_from(&Matrix3::from_diagonal(&self.q_ba));
        q_c.fixed_view_mut::<3, 3>(l.bg, l.bg)
            .copy_from(&Matrix3::from_diagonal(&self.q_bg));
        Ok(())
    }
}

impl<T: RealField + Copy> BiasModel<T> {
    /// Diagonal of the bias block of F: `−1/τ` (Gauss–Markov) or 0, s⁻¹.
    pub fn decay_rate(&self) -> Vector3<T> {
        match self {
            BiasModel::GaussMarkov { tau, .. } => tau.map(|t| -T::one() / t),
            _ => Vector3::zeros(),
        }
    }

    /// Diagonal driving-noise PSD: 0, `density²`, or `2σ²/τ` (Gauss–Markov, so that
    /// the stationary standard deviation is σ).
    pub fn psd(&self) -> Vector3<T> {
        match self {
            BiasModel::RandomConstant => Vector3::zeros(),
            BiasModel::RandomWalk { density } => density.component_mul(density),
            BiasModel::GaussMarkov { sigma, tau } => {
                let two: T = c(2.0);
                sigma.component_mul(sigma).component_div(tau) * two
            }
        }
    }

    /// Per-axis factor the nominal bias is multiplied by over `dt`: `exp(−Δt/τ)` for
    /// Gauss–Markov, 1 otherwise.
    pub fn decay(&self, dt: T) -> Vector3<T> {
        match self {
            BiasModel::GaussMarkov { tau, .. } => {
                // One exponential per distinct time constant (the axes usually share
                // one): the same numbers as three.
                let x = (-dt / tau.x).exp();
                let y = if tau.y == tau.x { x } else { (-dt / tau.y).exp() };
                let z = if tau.z == tau.x {
                    x
                } else if tau.z == tau.y {
                    y
                } else {
                    (-dt / tau.z).exp()
                };
                Vector3::new(x, y, z)
            }
            _ => Vector3::repeat(T::one()),
        }
    }
}

/// The gradient of WGS-84 normal gravity ([`crate::earth::normal_gravity_n`]) with
/// respect to the NED position error, `∂g^n/∂δp` (columns δN, δE, δD), s⁻²:
/// analytic derivatives of Groves eqs. 2.134, 2.139–2.140 in L and h, with
/// `δL = δN/(R_N + h)`, `δh = −δD`. Its dominant entry is the free-air gradient
/// `∂g_D/∂δD ≈ +2g/R ≈ 3.1·10⁻⁶ s⁻²` (gravity grows going down).
pub fn normal_gravity_gradient<T: RealField + Copy>(
    p: &GeodeticPosition<T>,
) -> Result<Matrix3<T>, ErrorModelError> {
    let r0: T = c(WGS84_A);
    let (s, cl) = p.lat.sin_cos();
    let s2 = s * s;
    let sin2 = (p.lat + p.lat).sin();
    let cos2 = (p.lat + p.lat).cos();
    let h = p.h;
    let one = T::one();
    let two: T = c(2.0);
    let k: T = c(SOMIGLIANA_K);
    let e2: T = c(WGS84_E2);
    let f: T = c(WGS84_F);
    let omega: T = c(OMEGA_IE);
    let m = omega * omega * r0 * r0 * c::<T>(WGS84_B) / c::<T>(WGS84_GM);
    let g0 = somigliana(p.lat);
    let dg0 = g0 * sin2 * (k / (one + k * s2) + e2 / (two * (one - e2 * s2)));
    let k1 = two / r0 * (one + f * (one - two * s2) + m);
    let bracket = one - k1 * h + c::<T>(3.0) / (r0 * r0) * h * h;
    // dk1/dL = (2/R₀) f (−4 sin L cos L).
    let dk1 = two / r0 * f * (c::<T>(-4.0) * s * cl);
    let dgd_dlat = dg0 * bracket - g0 * dk1 * h;
    let dgd_dh = g0 * (-k1 + c::<T>(6.0) * h / (r0 * r0));
    let deflection: T = c(-8.08e-9);
    let dgn_dlat = deflection * h * two * cos2;
    let dgn_dh = deflection * sin2;
    let rn = radii(p.lat).meridian + h;
    if !rn.is_finite() || rn <= T::zero() {
        return Err(ErrorModelError::Domain("height below the centre of curvature"));
    }
    let z = T::zero();
    Ok(Matrix3::new(
        dgn_dlat / rn,
        z,
        -dgn_dh,
        z,
        z,
        z,
        dgd_dlat / rn,
        z,
        -dgd_dh,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::earth::normal_gravity_n;
    use crate::error_model::BiasModel;
    use approx::assert_relative_eq;

    #[test]
    fn gravity_gradient_matches_finite_differences() {
        for (lat, h) in [(0.0f64, 0.0f64), (0.7, 350.0), (-1.2, 2500.0), (0.3, -80.0)] {
            let p = GeodeticPosition::new(lat, 0.2, h);
            let grad = normal_gravity_gradient(&p).unwrap();
            // Central differences in metres (gravity varies on the scale of R, so a
            // 10 m step is accurate to ~1e-12 relative).
            let step = 10.0;
            for j in 0..3 {
                let mut e = Vector3::zeros();
                e[j] = step;
                let gp = normal_gravity_n(p.boxplus(&e).lat, p.boxplus(&e).h);
                let gm = normal_gravity_n(p.boxplus(&(-e)).lat, p.boxplus(&(-e)).h);
                let col = (gp - gm) / (2.0 * step);
                assert_relative_eq!(
                    grad.column(j).into_owned(),
                    col,
                    epsilon = 1e-14,
                    max_relative = 1e-6
                );
            }
            // The free-air gradient, down = more gravity.
            assert!((grad[(2, 2)] - 3.08e-6).abs() < 0.02e-6, "{}", grad[(2, 2)]);
        }
    }

    /// The nominal point of a step at `p` moving at `v_n`, NED, m/s (attitude and
    /// specific force do not enter the Earth blocks).
    fn at(p: GeodeticPosition<f64>, v_n: Vector3<f64>) -> Linearisation<f64> {
        Linearisation {
            c_bn: Matrix3::identity(),
            f_n: Vector3::new(0.0, 0.0, -9.8),
            omega_ib_b: Vector3::zeros(),
            f_ib_b: Vector3::new(0.0, 0.0, -9.8),
            v_n,
            position: p,
            dt: 0.01,
        }
    }

    /// `ω_in^n = ω_ie^n + ω_en^n` (Groves eqs. 2.123, 5.44).
    fn omega_in(p: &GeodeticPosition<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        earth_rate_n(p.lat) + transport_rate_n(p, v)
    }

    /// The velocity rate without the specific force, `g^n − (2ω_ie^n + ω_en^n) × v^n`.
    fn accel(p: &GeodeticPosition<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        normal_gravity_n(p.lat, p.h) - (earth_rate_n(p.lat) * 2.0 + transport_rate_n(p, v)).cross(v)
    }

    /// Curvilinear Euler step of `(L, λ, h)` along `v_n` over `tau` s:
    /// `L̇ = v_N/(R_N+h)`, `λ̇ = v_E/((R_E+h) cos L)`, `ḣ = −v_D`.
    fn flow(p: &GeodeticPosition<f64>, v: &Vector3<f64>, tau: f64) -> GeodeticPosition<f64> {
        let r = radii(p.lat);
        GeodeticPosition::new(
            p.lat + tau * v.x / (r.meridian + p.h),
            p.lon + tau * v.y / ((r.transverse + p.h) * p.lat.cos()),
            p.h - tau * v.z,
        )
    }

    /// Central differences of `g` in the NED position error (through ⊞) and in `v_n`.
    fn partials(
        g: impl Fn(&GeodeticPosition<f64>, &Vector3<f64>) -> Vector3<f64>,
        p: &GeodeticPosition<f64>,
        v: &Vector3<f64>,
        (dp, dv): (f64, f64),
    ) -> (Matrix3<f64>, Matrix3<f64>) {
        let mut by_p = Matrix3::zeros();
        let mut by_v = Matrix3::zeros();
        for j in 0..3 {
            let e = Vector3::ith(j, 1.0);
            let gp = g(&p.boxplus(&(e * dp)), v) - g(&p.boxplus(&(e * -dp)), v);
            by_p.set_column(j, &(gp / (2.0 * dp)));
            by_v.set_column(j, &((g(p, &(v + e * dv)) - g(p, &(v - e * dv))) / (2.0 * dv)));
        }
        (by_p, by_v)
    }

    /// Entrywise agreement to `rtol` relative, with an absolute floor of `floor` times
    /// the block's largest entry (for the zero and the small entries).
    fn assert_block(
        analytic: &Matrix3<f64>,
        numerical: &Matrix3<f64>,
        (rtol, floor): (f64, f64),
        what: &str,
    ) {
        let floor = floor * numerical.amax();
        for (a, n) in analytic.iter().zip(numerical.iter()) {
            assert!(
                (a - n).abs() <= rtol * n.abs().max(a.abs()) + floor,
                "{what}: analytic {analytic} numerical {numerical}"
            );
        }
    }

    /// The Earth-rate, transport-rate, Coriolis and curvilinear blocks of the full F
    /// against central differences of the functions they linearise, entry by entry
    /// to 1e-6 relative — including the ellipsoid's ∂R/∂L terms, which are 10⁻²–10⁻³
    /// of their blocks and so below the 1 % tolerance of the Φ-vs-mechanization test
    /// (`tests/error_model.rs`): `∂ω_en,E/∂δN = v_N R_N'/(R_N+h)³` (ω_en,E depends on
    /// L only through R_N), `∂ω_en,N/∂δN = −v_E R_E'/((R_E+h)²(R_N+h))`, the
    /// `tan L · R_E'` part of `∂ω_en,D/∂δN`, and `R_E'/(R_E+h)` against `tan L` in
    /// F_pp. Fast (up to 300 m/s), high (10 km) and at high latitude so that every
    /// transport term is large.
    #[test]
    fn earth_blocks_match_finite_differences_of_the_earth_functions() {
        let noise = ImuNoise::isotropic(1e-3, 1e-2, BiasModel::RandomConstant, BiasModel::RandomConstant);
        let config = StrapdownConfig::full(GravityModel::Wgs84);
        let cases = [
            (0.3, 0.0, Vector3::new(250.0, -280.0, 30.0)),
            (-0.9, 3000.0, Vector3::new(-300.0, 120.0, -40.0)),
            (1.3, 10_000.0, Vector3::new(200.0, 260.0, 10.0)),
            (0.7, 500.0, Vector3::new(300.0, 0.0, 0.0)),
            (-1.1, 8000.0, Vector3::new(0.0, -300.0, 5.0)),
        ];
        for (lat, h, v) in cases {
            let p = GeodeticPosition::new(lat, 0.4, h);
            let b = CoreBlocks::new(&at(p, v), ErrorModelTerms::Full, &config, &noise).unwrap();
            let what = |block: &str| format!("{block} at L {lat}, h {h}, v {v:?}");
            // Measured worst: 3·10⁻⁹ relative (FD truncation, (δ/R)² and tan L terms).
            let tol = (1e-6, 1e-9);
            // (F2) φ̇ = −ω_in × φ − δω_in: F_φp = −∂ω_in/∂δp, F_φv = −∂ω_en/∂v.
            let (w_p, w_v) = partials(omega_in, &p, &v, (100.0, 1.0));
            assert_block(&b.f_phip, &-w_p, tol, &what("F_φp"));
            assert_block(&b.f_phiv, &-w_v, tol, &what("F_φv"));
            assert_eq!(b.f_phiphi, -skew(&omega_in(&p, &v)), "{}", what("F_φφ"));
            // ω_en,E = −v_N/(R_N+h) depends on L through R_N alone: its entry is
            // −v_N R_N'/(R_N+h)³ with dR_N/dL from differences of the radius itself.
            let rn = radii(lat).meridian + h;
            let drn_dlat = (radii(lat + 1e-6).meridian - radii(lat - 1e-6).meridian) / 2e-6;
            assert_relative_eq!(
                b.f_phip[(1, 0)],
                -v.x * drn_dlat / rn.powi(3),
                max_relative = 1e-6
            );
            // (F3), (F4) δv̇ = ∂(g − (2ω_ie + ω_en) × v)/∂(δp, δv).
            let (a_p, a_v) = partials(accel, &p, &v, (100.0, 1.0));
            assert_block(&b.f_vp, &a_p, tol, &what("F_vp"));
            assert_block(&b.f_vv, &a_v, tol, &what("F_vv"));
            // (F1) δṗ = ∂/∂δp of d/dτ[(p ⊞ δp)(τ) ⊟ p(τ)] at τ = 0, both moving at v:
            // central differences in τ and in δp. Their error, ≤ 3·10⁻⁸ of the block
            // (the latitude's rounding, 1.4 nm, over 4τδ, and the O((τ L̇)²)
            // truncation of the τ difference), sets the floor.
            let rate = |d: &Vector3<f64>| {
                let tau = 3.0;
                let q = p.boxplus(d);
                (flow(&q, &v, tau).boxminus(&flow(&p, &v, tau))
                    - flow(&q, &v, -tau).boxminus(&flow(&p, &v, -tau)))
                    / (2.0 * tau)
            };
            let step = 300.0;
            let f_pp = Matrix3::from_fn(|i, j| {
                let e = Vector3::ith(j, step);
                (rate(&e) - rate(&-e))[i] / (2.0 * step)
            });
            assert_block(&b.f_pp, &f_pp, (1e-6, 1e-7), &what("F_pp"));
        }
    }

    #[test]
    fn layout_checks_bounds() {
        assert!(CoreLayout::INS.check(15).is_ok());
        assert!(matches!(
            CoreLayout::INS.check(14),
            Err(ErrorModelError::Layout { block: "δb_g", .. })
        ));
        let far = CoreLayout {
            bg: usize::MAX - 1,
            ..CoreLayout::INS
        };
        assert!(far.check(30).is_err());
    }
}
