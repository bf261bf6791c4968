//! Up to four mechanization steps ([`step`](super::step)) over one input at once, the
//! state arithmetic of steps 3–4 on 4-vectors (one state per lane), for f64 on an
//! x86-64 CPU with AVX2 and FMA (pulp's `V3` token, checked once) and the Earth and
//! transport rates off (the pedestrian default). The sigma points of an unscented
//! transform are such a batch.
//!
//! Once: the checks of [`check_step`](super::check_step) with the first state (those
//! of dt, the input and gravity then hold for all). Per lane, in scalar code and the
//! library's own functions: the state's finiteness, the bias correction, the body
//! increments and their rotation `Exp(α)`, and the sine and cosine of the start
//! latitude (libm's for the first lane, the others from it by [`sin_cos_after`]). On the lanes together:
//! the attitude product and its normalisation, the velocity update with WGS-84 (or
//! constant) gravity, the radii and the position update of [`step`](super::step).
//! The numbers are those of [`step`](super::step) to rounding (fused multiply–adds;
//! tested). A lane the vector form does not cover exactly as [`step`](super::step)
//! would — a failed check, a domain error, a longitude to wrap, a latitude step too
//! large for the series, a non-finite result — makes it decline the whole batch
//! (`false`), which the caller then steps one state at a time, so every error is the
//! scalar step's.

use core::any::Any;

use estim_core::lie::exp_so3;
use estim_core::Manifold;
use nalgebra::{Quaternion, RealField, UnitQuaternion, Vector3};
use pulp::{f64x4, x86::V3, Simd};

use super::{check_step, BodyIncrements, ImuInterval, StrapdownConfig, StrapdownInput, LANES};
use crate::earth::{
    sin_cos_after, GravityModel, GAMMA_EQUATOR, OMEGA_IE, SIN_COS_AFTER_LIMIT, SOMIGLIANA_K, WGS84_A,
    WGS84_B, WGS84_E2, WGS84_F, WGS84_GM,
};
use crate::position::GeodeticPosition;
use crate::state::InsState;

/// What the vector part needs of each lane, and then what it returns.
#[derive(Debug, Clone, Copy, Default)]
struct Lanes {
    lat: [f64; 4],
    lon: [f64; 4],
    h: [f64; 4],
    sin_lat: [f64; 4],
    cos_lat: [f64; 4],
    /// v_n, q_bn = (w, i, j, k), Exp(α_nb), Δv_b, by component.
    v: [[f64; 4]; 3],
    q: [[f64; 4]; 4],
    dq: [[f64; 4]; 4],
    dv: [[f64; 4]; 3],
}

/// Steps `xs` (one to four states) over `u`, `dt` in place: the states of
/// [`step`](super::step), to rounding; `false`, `xs` untouched, when it does not apply
/// (another scalar, another CPU, Earth or transport rate on) or a lane falls outside
/// what it covers (module documentation).
pub(crate) fn steps<T, U>(config: &StrapdownConfig<T>, xs: &mut [InsState<T>], u: &U, dt: T) -> bool
where
    T: RealField + Copy,
    U: StrapdownInput<T>,
{
    if xs.is_empty() || xs.len() > LANES || config.earth_rate || config.transport_rate {
        return false;
    }
    // The checks of the step with the first state; those of the input, dt and gravity
    // hold then for all, and each further state's finiteness is checked below.
    if check_step(config, &xs[0], u, dt).is_err() {
        return false;
    }
    let Some(&dt64) = (&dt as &dyn Any).downcast_ref::<f64>() else {
        return false;
    };
    let gravity = match config.gravity {
        GravityModel::Wgs84 => None,
        GravityModel::Constant(g) => match (&g as &dyn Any).downcast_ref::<f64>() {
            Some(&g) => Some(g),
            None => return false,
        },
    };
    let Some(simd) = V3::try_new() else {
        return false;
    };
    let mut lanes = Lanes::default();
    if xs.iter().skip(1).any(|x| !x.is_finite()) {
        return false;
    }
    // The lanes' increments, from their biases (at once where the input form can).
    let b_g: [Vector3<T>; LANES] = core::array::from_fn(|l| xs[l.min(xs.len() - 1)].b_g);
    let b_a: [Vector3<T>; LANES] = core::array::from_fn(|l| xs[l.min(xs.len() - 1)].b_a);
    let zero = BodyIncrements {
        alpha_nb: Vector3::zeros(),
        dv_b: Vector3::zeros(),
    };
    let mut increments = [zero; LANES];
    let n = xs.len();
    u.corrected_body_increments(
        &b_g[..n],
        &b_a[..n],
        config.interpolation,
        dt,
        &mut increments[..n],
    );
    for (l, (x, inc)) in xs.iter().zip(&increments).enumerate() {
        let dq = exp_so3(&inc.alpha_nb);
        let (Some(x), Some(dq), Some(dv)) = (
            (x as &dyn Any).downcast_ref::<InsState<f64>>(),
            (&dq as &dyn Any).downcast_ref::<UnitQuaternion<f64>>(),
            (&inc.dv_b as &dyn Any).downcast_ref::<Vector3<f64>>(),
        ) else {
            return false;
        };
        let p = &x.position;
        (lanes.lat[l], lanes.lon[l], lanes.h[l]) = (p.lat, p.lon, p.h);
        let q = x.q_bn.quaternion();
        for c in 0..3 {
            lanes.v[c][l] = x.v_n[c];
            lanes.dv[c][l] = dv[c];
        }
        for (c, (a, b)) in [(q.w, dq.w), (q.i, dq.i), (q.j, dq.j), (q.k, dq.k)]
            .into_iter()
            .enumerate()
        {
            lanes.q[c][l] = a;
            lanes.dq[c][l] = b;
        }
    }
    // Sine and cosine of the start latitudes: libm's for the first lane, the others by
    // angle addition from it (their latitudes differ by metres).
    let (s0, c0) = lanes.lat[0].sin_cos();
    for l in 0..xs.len() {
        let (s, c) = if l == 0 {
            (s0, c0)
        } else {
            sin_cos_after(s0, c0, lanes.lat[l] - lanes.lat[0]).unwrap_or_else(|| lanes.lat[l].sin_cos())
        };
        (lanes.sin_lat[l], lanes.cos_lat[l]) = (s, c);
    }
    // Unused lanes repeat the first.
    for l in xs.len()..LANES {
        for a in [
            &mut lanes.lat,
            &mut lanes.lon,
            &mut lanes.h,
            &mut lanes.sin_lat,
            &mut lanes.cos_lat,
        ] {
            a[l] = a[0];
        }
        for a in lanes.v.iter_mut().chain(lanes.dv.iter_mut()) {
            a[l] = a[0];
        }
        for a in lanes.q.iter_mut().chain(lanes.dq.iter_mut()) {
            a[l] = a[0];
        }
    }
    let Some(next) = simd.vectorize(Step {
        simd,
        lanes: &lanes,
        dt: dt64,
        gravity,
    }) else {
        return false;
    };
    for (l, x) in xs.iter_mut().enumerate() {
        let Some(x) = (x as &mut dyn Any).downcast_mut::<InsState<f64>>() else {
            return false;
        };
        let q = Quaternion::new(next.q[0][l], next.q[1][l], next.q[2][l], next.q[3][l]);
        x.position = GeodeticPosition::new(next.lat[l], next.lon[l], next.h[l]);
        x.v_n = Vector3::new(next.v[0][l], next.v[1][l], next.v[2][l]);
        x.q_bn = UnitQuaternion::new_unchecked(q).into();
    }
    true
}

/// The vector part's arguments; `call` runs inside `V3::vectorize`, compiled for
/// AVX2/FMA, and returns the next positions, velocities and attitudes (in `Lanes`'
/// fields of the same names), or `None` where a lane leaves what the vector form
/// covers.
struct Step<'a> {
    simd: V3,
    lanes: &'a Lanes,
    dt: f64,
    gravity: Option<f64>,
}

#[inline(always)]
fn load(a: &[f64; 4]) -> f64x4 {
    pulp::cast(*a)
}

#[inline(always)]
fn store(a: f64x4) -> [f64; 4] {
    pulp::cast(a)
}

/// `a · b + c`.
#[inline(always)]
fn fma(simd: V3, a: f64x4, b: f64x4, c: f64x4) -> f64x4 {
    simd.mul_add_f64x4(a, b, c)
}

/// `a · b`.
#[inline(always)]
fn mul(simd: V3, a: f64x4, b: f64x4) -> f64x4 {
    simd.mul_f64x4(a, b)
}

type V3x4 = (f64x4, f64x4, f64x4);

/// `u × b`, lane by lane.
#[inline(always)]
fn cross(simd: V3, (ux, uy, uz): V3x4, (bx, by, bz): V3x4) -> V3x4 {
    (
        simd.sub_f64x4(mul(simd, uy, bz), mul(simd, uz, by)),
        simd.sub_f64x4(mul(simd, uz, bx), mul(simd, ux, bz)),
        simd.sub_f64x4(mul(simd, ux, by), mul(simd, uy, bx)),
    )
}

/// `(R_N, R_E)` from `sin L` (`radii_sin` in `earth.rs`).
#[inline(always)]
fn radii(simd: V3, s: f64x4) -> (f64x4, f64x4) {
    let one = simd.splat_f64x4(1.0);
    let w2 = simd.negate_mul_add_f64x4(simd.mul_f64x4(simd.splat_f64x4(WGS84_E2), s), s, one);
    let w = simd.sqrt_f64s(w2);
    let a = simd.splat_f64x4(WGS84_A);
    let meridian = simd.div_f64s(
        simd.splat_f64x4(WGS84_A * (1.0 - WGS84_E2)),
        simd.mul_f64x4(w2, w),
    );
    (meridian, simd.div_f64s(a, w))
}

/// Whether every lane of `a` is finite.
#[inline(always)]
#[allow(clippy::eq_op)] // `v − v` is the finiteness test.
fn finite(simd: V3, a: f64x4) -> bool {
    let z = store(simd.sub_f64x4(a, a));
    (z[0] + z[1]) + (z[2] + z[3]) == 0.0
}

/// [`StrapdownInput::corrected_body_increments`] of rate samples with the body-frame
/// interpolation, four states at a time on 4-vectors: the bias correction, then the
/// operations of `coning_rotation_vector` and `sculling_velocity_increment` in their
/// order (products and sums, never fused), so the numbers of the scalar calls to the
/// bit. `false`, with nothing written, for another scalar or CPU.
pub(crate) fn interval_increments<T: RealField + Copy>(
    u: &ImuInterval<T>,
    b_g: &[Vector3<T>],
    b_a: &[Vector3<T>],
    dt: T,
    out: &mut [BodyIncrements<T>],
) -> bool {
    let (Some(u), Some(&dt)) = (
        (u as &dyn Any).downcast_ref::<ImuInterval<f64>>(),
        (&dt as &dyn Any).downcast_ref::<f64>(),
    ) else {
        return false;
    };
    let Some(simd) = V3::try_new() else {
        return false;
    };
    let n = b_g.len().min(b_a.len()).min(out.len());
    for first in (0..n).step_by(LANES) {
        let m = (n - first).min(LANES);
        // The biases by component and lane (unused lanes zero, their results unread).
        let (mut bg, mut ba) = ([[0.0; 4]; 3], [[0.0; 4]; 3]);
        for l in 0..m {
            let (Some(g), Some(a)) = (
                (&b_g[first + l] as &dyn Any).downcast_ref::<Vector3<f64>>(),
                (&b_a[first + l] as &dyn Any).downcast_ref::<Vector3<f64>>(),
            ) else {
                return false;
            };
            for c in 0..3 {
                (bg[c][l], ba[c][l]) = (g[c], a[c]);
            }
        }
        let (alpha, dv) = simd.vectorize(Increments {
            simd,
            u,
            bg: &bg,
            ba: &ba,
            dt,
        });
        for (l, o) in out[first..first + m].iter_mut().enumerate() {
            let Some(o) = (o as &mut dyn Any).downcast_mut::<BodyIncrements<f64>>() else {
                return false;
            };
            o.alpha_nb = Vector3::new(alpha[0][l], alpha[1][l], alpha[2][l]);
            o.dv_b = Vector3::new(dv[0][l], dv[1][l], dv[2][l]);
        }
    }
    true
}

/// [`interval_increments`]' vector part: `(α_nb, Δv_b)` by component and lane.
struct Increments<'a> {
    simd: V3,
    u: &'a ImuInterval<f64>,
    bg: &'a [[f64; 4]; 3],
    ba: &'a [[f64; 4]; 3],
    dt: f64,
}

impl pulp::NullaryFnOnce for Increments<'_> {
    type Output = ([[f64; 4]; 3], [[f64; 4]; 3]);

    #[inline(always)]
    fn call(self) -> Self::Output {
        let Increments { simd, u, bg, ba, dt } = self;
        let (add, sub) = (|a, b| simd.add_f64x4(a, b), |a, b| simd.sub_f64x4(a, b));
        // x − b per lane, for a sample's vector x and the lanes' biases b.
        let corrected = |x: &Vector3<f64>, b: &[[f64; 4]; 3]| -> V3x4 {
            (
                sub(simd.splat_f64x4(x.x), load(&b[0])),
                sub(simd.splat_f64x4(x.y), load(&b[1])),
                sub(simd.splat_f64x4(x.z), load(&b[2])),
            )
        };
        let (w0, w1) = (
            corrected(&u.start.omega_ib_b, bg),
            corrected(&u.end.omega_ib_b, bg),
        );
        let (f0, f1) = (corrected(&u.start.f_ib_b, ba), corrected(&u.end.f_ib_b, ba));
        let half = simd.splat_f64x4(0.5);
        let half_dt = simd.splat_f64x4(0.5 * dt);
        let twelfth_dt2 = simd.splat_f64x4(1.0 / 12.0 * dt * dt);
        let trapezoid = |a: V3x4, b: V3x4| -> V3x4 {
            (
                mul(simd, add(a.0, b.0), half_dt),
                mul(simd, add(a.1, b.1), half_dt),
                mul(simd, add(a.2, b.2), half_dt),
            )
        };
        // α = ½(ω₀ + ω₁)Δt + (1/12)(ω₀ × ω₁)Δt².
        let alpha_1 = trapezoid(w0, w1);
        let coning = cross(simd, w0, w1);
        let alpha = [
            store(add(alpha_1.0, mul(simd, coning.0, twelfth_dt2))),
            store(add(alpha_1.1, mul(simd, coning.1, twelfth_dt2))),
            store(add(alpha_1.2, mul(simd, coning.2, twelfth_dt2))),
        ];
        // Δv_b = Δv + ½ α₁ × Δv + (1/12)(ω₀ × f₁ − ω₁ × f₀)Δt².
        let dv = trapezoid(f0, f1);
        let rotation = cross(simd, alpha_1, dv);
        let (s0, s1) = (cross(simd, w0, f1), cross(simd, w1, f0));
        let term = |d, r, a, b| add(add(d, mul(simd, r, half)), mul(simd, sub(a, b), twelfth_dt2));
        let dv_b = [
            store(term(dv.0, rotation.0, s0.0, s1.0)),
            store(term(dv.1, rotation.1, s0.1, s1.1)),
            store(term(dv.2, rotation.2, s0.2, s1.2)),
        ];
        (alpha, dv_b)
    }
}

impl pulp::NullaryFnOnce for Step<'_> {
    type Output = Option<Lanes>;

    #[inline(always)]
    fn call(self) -> Option<Lanes> {
        let Step {
            simd,
            lanes: x,
            dt,
            gravity,
        } = self;
        let (s, cl, h, lat) = (load(&x.sin_lat), load(&x.cos_lat), load(&x.h), load(&x.lat));
        let (meridian, transverse) = radii(simd, s);
        let (rn_h, re_h) = (simd.add_f64x4(meridian, h), simd.add_f64x4(transverse, h));
        let pole = f64::EPSILON.sqrt();
        let (cl_a, rn_a, re_a) = (store(cl), store(rn_h), store(re_h));
        if (0..4).any(|l| !(cl_a[l] > pole && rn_a[l] > 0.0 && re_a[l] > 0.0)) {
            return None;
        }

        // Attitude: q ⊗ Exp(α), normalised.
        let (qw, qi, qj, qk) = (load(&x.q[0]), load(&x.q[1]), load(&x.q[2]), load(&x.q[3]));
        let (dw, di, dj, dk) = (load(&x.dq[0]), load(&x.dq[1]), load(&x.dq[2]), load(&x.dq[3]));
        let nw = simd.sub_f64x4(
            simd.sub_f64x4(mul(simd, qw, dw), mul(simd, qi, di)),
            simd.add_f64x4(mul(simd, qj, dj), mul(simd, qk, dk)),
        );
        let ni = simd.add_f64x4(
            simd.add_f64x4(mul(simd, qw, di), mul(simd, qi, dw)),
            simd.sub_f64x4(mul(simd, qj, dk), mul(simd, qk, dj)),
        );
        let nj = simd.add_f64x4(
            simd.sub_f64x4(mul(simd, qw, dj), mul(simd, qi, dk)),
            simd.add_f64x4(mul(simd, qj, dw), mul(simd, qk, di)),
        );
        let nk = simd.add_f64x4(
            simd.add_f64x4(mul(simd, qw, dk), mul(simd, qi, dj)),
            simd.sub_f64x4(mul(simd, qk, dw), mul(simd, qj, di)),
        );
        let norm2 = fma(
            simd,
            nw,
            nw,
            fma(simd, ni, ni, fma(simd, nj, nj, mul(simd, nk, nk))),
        );
        let norm = simd.sqrt_f64s(norm2);
        let q_next = [
            store(simd.div_f64s(nw, norm)),
            store(simd.div_f64s(ni, norm)),
            store(simd.div_f64s(nj, norm)),
            store(simd.div_f64s(nk, norm)),
        ];

        // Velocity: v + C_b^n Δv_b + g Δt, the rotation `t = 2 u × Δv`, `Δv + w t + u × t`.
        let (vx, vy, vz) = (load(&x.v[0]), load(&x.v[1]), load(&x.v[2]));
        let (ax, ay, az) = (load(&x.dv[0]), load(&x.dv[1]), load(&x.dv[2]));
        let two = simd.splat_f64x4(2.0);
        let (tx, ty, tz) = cross(simd, (qi, qj, qk), (ax, ay, az));
        let (tx, ty, tz) = (mul(simd, tx, two), mul(simd, ty, two), mul(simd, tz, two));
        let (cx, cy, cz) = cross(simd, (qi, qj, qk), (tx, ty, tz));
        let rot = (
            simd.add_f64x4(fma(simd, qw, tx, cx), ax),
            simd.add_f64x4(fma(simd, qw, ty, cy), ay),
            simd.add_f64x4(fma(simd, qw, tz, cz), az),
        );
        let (g_n, g_d) = match gravity {
            Some(g) => (simd.splat_f64x4(0.0), simd.splat_f64x4(g)),
            None => {
                // WGS-84 normal gravity (`normal_gravity_n_trig` in `earth.rs`).
                let one = simd.splat_f64x4(1.0);
                let s2 = mul(simd, s, s);
                let somigliana = simd.div_f64s(
                    mul(
                        simd,
                        simd.splat_f64x4(GAMMA_EQUATOR),
                        fma(simd, simd.splat_f64x4(SOMIGLIANA_K), s2, one),
                    ),
                    simd.sqrt_f64s(simd.negate_mul_add_f64x4(simd.splat_f64x4(WGS84_E2), s2, one)),
                );
                let m = OMEGA_IE * OMEGA_IE * WGS84_A * WGS84_A * WGS84_B / WGS84_GM;
                let bracket = simd.add_f64x4(
                    fma(
                        simd,
                        simd.splat_f64x4(WGS84_F),
                        simd.negate_mul_add_f64x4(two, s2, one),
                        one,
                    ),
                    simd.splat_f64x4(m),
                );
                let height = simd.add_f64x4(
                    simd.negate_mul_add_f64x4(mul(simd, simd.splat_f64x4(2.0 / WGS84_A), bracket), h, one),
                    mul(simd, mul(simd, simd.splat_f64x4(3.0 / (WGS84_A * WGS84_A)), h), h),
                );
                let g_n = mul(
                    simd,
                    mul(simd, simd.splat_f64x4(-8.08e-9), h),
                    mul(simd, two, mul(simd, s, cl)),
                );
                (g_n, mul(simd, somigliana, height))
            }
        };
        let dt4 = simd.splat_f64x4(dt);
        let v_next = [
            fma(simd, g_n, dt4, simd.add_f64x4(vx, rot.0)),
            simd.add_f64x4(vy, rot.1),
            fma(simd, g_d, dt4, simd.add_f64x4(vz, rot.2)),
        ];

        // Position (Groves eq. 5.56).
        let half_dt = simd.splat_f64x4(0.5 * dt);
        let h_next = simd.negate_mul_add_f64x4(half_dt, simd.add_f64x4(vz, v_next[2]), h);
        let lat_next = fma(
            simd,
            half_dt,
            simd.add_f64x4(
                simd.div_f64s(vx, rn_h),
                simd.div_f64s(v_next[0], simd.add_f64x4(meridian, h_next)),
            ),
            lat,
        );
        // sin, cos of the next latitude by angle addition (`sin_cos_after`).
        let d = simd.sub_f64x4(lat_next, lat);
        let d_a = store(d);
        if (0..4).any(|l| d_a[l].abs() >= SIN_COS_AFTER_LIMIT || d_a[l].is_nan()) {
            return None;
        }
        let one = simd.splat_f64x4(1.0);
        let d2 = mul(simd, d, d);
        let sin_d = mul(
            simd,
            d,
            simd.negate_mul_add_f64x4(
                mul(simd, d2, simd.splat_f64x4(1.0 / 6.0)),
                simd.negate_mul_add_f64x4(d2, simd.splat_f64x4(1.0 / 20.0), one),
                one,
            ),
        );
        let one_minus_cos = mul(
            simd,
            mul(simd, d2, simd.splat_f64x4(0.5)),
            simd.negate_mul_add_f64x4(
                mul(simd, d2, simd.splat_f64x4(1.0 / 12.0)),
                simd.negate_mul_add_f64x4(d2, simd.splat_f64x4(1.0 / 30.0), one),
                one,
            ),
        );
        let s1 = simd.add_f64x4(
            s,
            simd.sub_f64x4(mul(simd, cl, sin_d), mul(simd, s, one_minus_cos)),
        );
        let c1 = simd.sub_f64x4(
            cl,
            simd.add_f64x4(mul(simd, s, sin_d), mul(simd, cl, one_minus_cos)),
        );
        let c1_a = store(c1);
        if (0..4).any(|l| c1_a[l] <= pole || c1_a[l].is_nan()) {
            return None;
        }
        let (_, transverse_next) = radii(simd, s1);
        let lon_next = fma(
            simd,
            half_dt,
            simd.add_f64x4(
                simd.div_f64s(vy, mul(simd, re_h, cl)),
                simd.div_f64s(v_next[1], mul(simd, simd.add_f64x4(transverse_next, h_next), c1)),
            ),
            load(&x.lon),
        );
        let lon_a = store(lon_next);
        let pi = core::f64::consts::PI;
        if (0..4).any(|l| !(lon_a[l] > -pi && lon_a[l] <= pi)) {
            return None;
        }
        let all = [
            lat_next, lon_next, h_next, v_next[0], v_next[1], v_next[2], nw, ni, nj, nk,
        ];
        if !all.iter().all(|&a| finite(simd, a)) || !q_next.iter().flatten().all(|v| v.is_finite()) {
            return None;
        }
        Some(Lanes {
            lat: store(lat_next),
            lon: lon_a,
            h: store(h_next),
            v: [store(v_next[0]), store(v_next[1]), store(v_next[2])],
            q: q_next,
            ..*x
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::{step, ImuIncrements, ImuInterval, ImuRates, SpecificForceInterpolation};
    use super::*;
    use proptest::prelude::*;

    fn vec3(scale: f64) -> impl Strategy<Value = Vector3<f64>> {
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(move |(a, b, c)| Vector3::new(a, b, c) * scale)
    }

    /// A state near latitude `lat` (a sigma point's spread: metres; or anywhere).
    fn state(lat: f64, near: bool) -> impl Strategy<Value = InsState<f64>> {
        let spread = if near { 1e-6 } else { 0.6 };
        (
            -1.0..1.0f64,
            -3.0..3.0f64,
            -50.0..500.0f64,
            vec3(5.0),
            vec3(3.0),
            vec3(0.05),
            vec3(0.01),
        )
            .prop_map(move |(dl, lon, h, v, rot, b_a, b_g)| InsState {
                position: GeodeticPosition::new(lat + dl * spread, lon, h),
                v_n: v,
                q_bn: UnitQuaternion::from_scaled_axis(rot).into(),
                b_a,
                b_g,
            })
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-13 * a.abs().max(1.0)
    }

    /// Every lane equals the scalar step to rounding, or the batch is declined.
    fn check<U: StrapdownInput<f64>>(
        config: &StrapdownConfig<f64>,
        xs: &[InsState<f64>],
        u: &U,
        dt: f64,
    ) -> Result<bool, TestCaseError> {
        let mut out = xs.to_vec();
        if !steps(config, &mut out, u, dt) {
            // (Compared as printed: a NaN state equals itself so.)
            prop_assert_eq!(format!("{out:?}"), format!("{xs:?}"), "declined, untouched");
            return Ok(false);
        }
        for (x, o) in xs.iter().zip(&out) {
            let want = step(config, x, u, dt).expect("the vector form ran, so the step succeeds");
            let (p, q) = (&o.position, &want.position);
            prop_assert!(
                close(p.lat, q.lat) && close(p.lon, q.lon) && close(p.h, q.h),
                "{p:?} vs {q:?}"
            );
            for c in 0..3 {
                prop_assert!(close(o.v_n[c], want.v_n[c]), "{} vs {}", o.v_n, want.v_n);
            }
            let (a, b) = (o.q_bn.quaternion(), want.q_bn.quaternion());
            prop_assert!((a.coords - b.coords).amax() <= 1e-15, "{a:?} vs {b:?}");
            prop_assert_eq!((o.b_a, o.b_g), (x.b_a, x.b_g));
        }
        Ok(true)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn lanes_equal_the_scalar_step(
            lat in -1.3..1.3f64,
            near in any::<bool>(),
            xs in proptest::collection::vec(state(0.0, true), 1..=4),
            w0 in vec3(4.0), w1 in vec3(4.0), f0 in vec3(15.0), f1 in vec3(15.0),
            dt in prop_oneof![Just(0.01), Just(1.0 / 820.0)],
            constant in any::<bool>(),
            navigation in any::<bool>(),
        ) {
            // The drawn states moved to `lat`, near each other or anywhere.
            let xs: Vec<InsState<f64>> = xs
                .into_iter()
                .enumerate()
                .map(|(l, mut x)| {
                    let offset = if near { 0.0 } else { 0.4 * l as f64 };
                    x.position.lat = (x.position.lat + lat + offset).clamp(-1.4, 1.4);
                    x
                })
                .collect();
            let config = StrapdownConfig {
                gravity: if constant { GravityModel::Constant(9.81) } else { GravityModel::Wgs84 },
                interpolation: if navigation {
                    SpecificForceInterpolation::Navigation
                } else {
                    SpecificForceInterpolation::Body
                },
                ..StrapdownConfig::default()
            };
            let g = Vector3::new(0.0, 0.0, -9.8);
            let rates = ImuInterval::new(ImuRates::new(w0, f0 + g), ImuRates::new(w1, f1 + g));
            // (Declined only where the CPU lacks AVX2.)
            let vector = V3::try_new().is_some();
            prop_assert_eq!(check(&config, &xs, &rates, dt)?, vector, "rate samples");
            let increments = ImuIncrements::new(w0 * dt, (f0 + g) * dt);
            prop_assert_eq!(check(&config, &xs, &increments, dt)?, vector, "increments");
        }
    }

    #[test]
    fn declines_what_it_does_not_cover() {
        let x = InsState {
            position: GeodeticPosition::new(0.9, 0.1, 50.0),
            v_n: Vector3::new(1.0, 0.5, 0.0),
            q_bn: UnitQuaternion::identity().into(),
            b_a: Vector3::zeros(),
            b_g: Vector3::zeros(),
        };
        let imu = ImuInterval::constant(ImuRates::new(
            Vector3::new(0.1, 0.2, 0.3),
            Vector3::new(0.0, 0.0, -9.8),
        ));
        let config = StrapdownConfig::default();
        let run = |config: &StrapdownConfig<f64>,
                   xs: &[InsState<f64>],
                   dt: f64|
         -> Result<bool, TestCaseError> { check(config, xs, &imu, dt) };
        let supported = V3::try_new().is_some();
        assert_eq!(run(&config, &[x, x], 0.01).unwrap(), supported);
        // Earth rate on, five states, none, a bad step or state, a longitude to wrap,
        // a pole: declined (the scalar step then runs and reports).
        assert!(!run(&StrapdownConfig::full(GravityModel::Wgs84), &[x], 0.01).unwrap());
        assert!(!run(&config, &[x; 5], 0.01).unwrap());
        assert!(!run(&config, &[], 0.01).unwrap());
        assert!(!run(&config, &[x], -0.01).unwrap());
        let mut bad = x;
        bad.v_n.x = f64::NAN;
        assert!(!run(&config, &[x, bad], 0.01).unwrap());
        let mut east = x;
        (east.position.lon, east.v_n.y) = (core::f64::consts::PI - 1e-12, 10.0);
        assert!(!run(&config, &[x, east], 0.01).unwrap());
        assert!(step(&config, &east, &imu, 0.01).unwrap().position.lon < 0.0);
        let mut pole = x;
        pole.position.lat = core::f64::consts::FRAC_PI_2;
        assert!(!run(&config, &[pole], 0.01).unwrap());
        // f32 is not covered.
        let x32 = InsState::<f32>::new(
            GeodeticPosition::new(0.9, 0.1, 50.0),
            Vector3::zeros(),
            UnitQuaternion::identity(),
        );
        let imu32 = ImuInterval::constant(ImuRates::new(Vector3::zeros(), Vector3::new(0.0, 0.0, -9.8f32)));
        assert!(!steps(&StrapdownConfig::default(), &mut [x32], &imu32, 0.01));
    }
}
