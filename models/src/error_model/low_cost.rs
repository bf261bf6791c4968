//! The fast path of the low-cost model ([`ErrorModelTerms::LowCost`]): Φ and Q_d
//! written block by block from the known sparsity of F, and a covariance step that
//! touches only the non-zero blocks of that Φ.
//!
//! # Φ and Q_d in closed form
//! With the low-cost F (module documentation of [`super`]: `F_pv = I`, `F_vφ = A =
//! −[f̄^n×]`, `F_v,ba = F_φ,bg = B = −Ĉ_b^n`, `F_ba = diag(d_a)`, `F_bg = diag(d_g)`,
//! d = −1/τ or 0), the only non-zero blocks of F² are
//! `(p,φ) = A`, `(p,ba) = B`, `(v,ba) = B D_a`, `(v,bg) = A B`, `(φ,bg) = B D_g` and the
//! squared bias diagonals, so the second-order `Φ = I + FΔt + ½F²Δt²` is
//!
//! ```text
//! δp: [I  IΔt  ½AΔt²  ½BΔt²             0          ]
//! δv: [0  I    AΔt    BΔt + ½B D_a Δt²  ½A B Δt²   ]
//! φ:  [0  0    I      0                 BΔt + ½B D_g Δt²]
//! δb: diag(1 + dΔt + ½d²Δt²)              (first order: drop the Δt² terms)
//! ```
//!
//! Q_c is block-diagonal (`Q_v = Ĉ diag(σ_vrw²) Ĉᵀ`, `Q_φ = Ĉ diag(σ_arw²) Ĉᵀ`, the
//! bias PSDs), so `Φ Q_c Φᵀ = Σ_j Φ_{:,j} Q_jj Φ_{:,j}ᵀ` over the four noisy block
//! columns, written block by block; the second-order `Q_d = ½(Φ Q_c Φᵀ + Q_c)Δt` (the
//! first order `Q_c Δt`), symmetrised as [`discretise`](super::discretise) does. The
//! result equals the dense [`discretise`](super::discretise) of the same F and Q_c to
//! rounding (`tests/error_model_fast_path.rs`, a property test over random states,
//! inputs and noise models), at the cost of about twenty 3×3 products instead of three
//! 15×15 ones.
//!
//! # The covariance step
//! [`low_cost_covariance_step`] checks (exactly, without branches per entry) that Φ
//! has the pattern
//!
//! ```text
//! [I  D  X  X  X]     I: identity, D: diagonal, X: any 3×3 block,
//! [0  I  X  X  X]     0: zero (the second-order Φ above, the first-order one, and
//! [0  0  I  0  X]        Van Loan's exponential with its structurally exact
//! [0  0  0  D  0]        entries set, all have it)
//! [0  0  0  0  D]
//! ```
//!
//! and otherwise falls back to [`structured_covariance_step`]. With the pattern, `Z =
//! P Φᵀ` is formed column by column as combinations of P's columns (each column of Z
//! needs only the non-zero entries of one row of Φ: 11 columns of P at most), `X =
//! Zᵀ = Φ P`, then the upper triangle of `Y = X Φᵀ` the same way (a column of Y in
//! block j needs its first 3(j+1) rows only), mirrored, plus Q_d: about 1.7·10³
//! multiply–adds where the dense product takes 6.75·10³, and every inner loop runs
//! over a contiguous 15-vector, so the compiler vectorises it.
//!
//! # The fused step
//! When the engine needs neither Φ nor Q_d as matrices (an EKF whose observer does not
//! read Φ; [`ProcessModel::fused_step`](estim_core::ProcessModel)), the same
//! blocks give `Φ P Φᵀ + Q_d` directly, and Q_d need not be formed either: the
//! second-order (trapezoidal) `Q_d = ½(Φ Q_c Φᵀ + Q_c)Δt` gives
//!
//! ```text
//! Φ P Φᵀ + Q_d = Φ (P + ½Q_cΔt) Φᵀ + ½Q_cΔt
//! ```
//!
//! (first order: `Φ P Φᵀ + Q_cΔt`), where Q_c only touches the four diagonal blocks
//! v, φ, b_a, b_g. With `P'` that sum, `T = Φ P'` by block rows (`T_p• = P'_p• + Δt
//! P'_v• + Φ_pφ P'_φ• + Φ_p,ba P'_a•`, `T_v• = P'_v• + Φ_vφ P'_φ• + Φ_v,ba P'_a• +
//! Φ_v,bg P'_g•`, `T_φ• = P'_φ• + Φ_φ,bg P'_g•`, `T_a• = D_a P'_a•`, `T_g• = D_g
//! P'_g•`), then the upper blocks of `T Φᵀ` the same way, each written into the output
//! with its mirror, plus the rest of Q_c on the diagonal blocks: 36 3×3 products, the
//! 12 with the skew-symmetric `Φ_pφ`, `Φ_vφ` as cross products (about 0.9·10³
//! multiply–adds), no 15×15 Φ or Q_d written, read or checked, and no Q_d block formed
//! (those take another fifteen 3×3 products).
//!
//! In f64 on an x86-64 CPU with AVX2 and FMA (checked once, at run time), the same step
//! runs on 4-vectors instead: the rows of `Φ P'` as combinations of P's columns padded
//! to 16, then the rows of `(Φ P') Φᵀ` from the padded columns of `Φ − I`, the lower
//! triangle mirrored — the same numbers to rounding (a property test holds the two to
//! 1e-13), and exactly symmetric.

use estim_core::linalg::{all_finite, symmetrize};
use nalgebra::{Matrix3, RealField, SMatrix, Vector3};

use super::covariance::structured_covariance_step;
use super::dynamics::Linearisation;
use super::{Discretisation, ErrorModelError, ImuNoise};

#[cfg(target_arch = "x86_64")]
mod avx2;

/// Dimension of the low-cost error state.
const N: usize = 15;

/// The non-zero 3×3 blocks of the low-cost F and Q_c at one linearisation.
#[derive(Debug, Clone, Copy)]
struct Blocks<T: RealField + Copy> {
    /// `F_vφ = −[f̄^n×]`.
    a: Matrix3<T>,
    /// `F_v,ba = F_φ,bg = −Ĉ_b^n`.
    b: Matrix3<T>,
    /// Diagonal of `F_ba`, `F_bg` (s⁻¹).
    d_a: Vector3<T>,
    d_g: Vector3<T>,
    /// `Ĉ diag(σ_vrw²) Ĉᵀ`, `Ĉ diag(σ_arw²) Ĉᵀ`.
    q_v: Matrix3<T>,
    q_phi: Matrix3<T>,
    /// Bias driving-noise PSDs.
    q_a: Vector3<T>,
    q_g: Vector3<T>,
}

/// A 3×3 block entry by entry, inlined (nalgebra's `from_fn` is left out of line in
/// the larger callers here, one call per block).
#[inline(always)]
fn block<T: RealField + Copy>(f: impl Fn(usize, usize) -> T) -> Matrix3<T> {
    let mut m = Matrix3::zeros();
    for j in 0..3 {
        for i in 0..3 {
            m[(i, j)] = f(i, j);
        }
    }
    m
}

fn skew<T: RealField + Copy>(v: &Vector3<T>) -> Matrix3<T> {
    let z = T::zero();
    Matrix3::new(z, -v.z, v.y, v.z, z, -v.x, -v.y, v.x, z)
}

/// `C diag(s) Cᵀ` for a rotation C.
#[inline(always)]
fn rotate_diagonal<T: RealField + Copy>(c: &Matrix3<T>, s: &Vector3<T>) -> Matrix3<T> {
    let cs = block(|i, j| c[(i, j)] * s[j]);
    mmt(&cs, c)
}

/// `A B`, written out (3×3).
#[inline(always)]
fn mm<T: RealField + Copy>(a: &Matrix3<T>, b: &Matrix3<T>) -> Matrix3<T> {
    block(|i, j| a[(i, 0)] * b[(0, j)] + a[(i, 1)] * b[(1, j)] + a[(i, 2)] * b[(2, j)])
}

/// `A Bᵀ`, written out (3×3).
#[inline(always)]
fn mmt<T: RealField + Copy>(a: &Matrix3<T>, b: &Matrix3<T>) -> Matrix3<T> {
    block(|i, j| a[(i, 0)] * b[(j, 0)] + a[(i, 1)] * b[(j, 1)] + a[(i, 2)] * b[(j, 2)])
}

/// `[s×] X`, column by column as cross products: the same numbers as
/// `mm(&skew(s), x)` (the skew matrix's zeros add nothing), at two thirds of its
/// multiplications.
#[inline(always)]
fn skew_mm<T: RealField + Copy>(s: &Vector3<T>, x: &Matrix3<T>) -> Matrix3<T> {
    block(|i, j| match i {
        0 => s.y * x[(2, j)] - s.z * x[(1, j)],
        1 => s.z * x[(0, j)] - s.x * x[(2, j)],
        _ => s.x * x[(1, j)] - s.y * x[(0, j)],
    })
}

/// `X [s×]ᵀ`, row by row as cross products (`(X [s×]ᵀ)_{ij} = (s × x_i)_j` for row
/// `x_i` of X): the same numbers as `mmt(x, &skew(s))`.
#[inline(always)]
fn mm_skew_t<T: RealField + Copy>(x: &Matrix3<T>, s: &Vector3<T>) -> Matrix3<T> {
    block(|i, j| match j {
        0 => s.y * x[(i, 2)] - s.z * x[(i, 1)],
        1 => s.z * x[(i, 0)] - s.x * x[(i, 2)],
        _ => s.x * x[(i, 1)] - s.y * x[(i, 0)],
    })
}

/// `M diag(d)`.
#[inline(always)]
fn scale_columns<T: RealField + Copy>(m: &Matrix3<T>, d: &Vector3<T>) -> Matrix3<T> {
    block(|i, j| m[(i, j)] * d[j])
}

/// `M diag(d) Mᵀ`, i.e. `Σ_j d_j m_j m_jᵀ` over the columns of M.
#[inline(always)]
fn weighted_gram<T: RealField + Copy>(m: &Matrix3<T>, d: &Vector3<T>) -> Matrix3<T> {
    mmt(&scale_columns(m, d), m)
}

fn write<T: RealField + Copy>(out: &mut SMatrix<T, N, N>, r: usize, c: usize, block: &Matrix3<T>) {
    out.fixed_view_mut::<3, 3>(r, c).copy_from(block);
}

fn write_diagonal<T: RealField + Copy>(out: &mut SMatrix<T, N, N>, r: usize, d: &Vector3<T>) {
    for i in 0..3 {
        out[(r + i, r + i)] = d[i];
    }
}

/// `Some(true)` for the second-order closed form, `Some(false)` for the first order,
/// `None` for Van Loan (no block-wise closed form).
fn second_order(method: Discretisation) -> Option<bool> {
    match method {
        Discretisation::FirstOrder => Some(false),
        Discretisation::SecondOrder => Some(true),
        Discretisation::VanLoan => None,
    }
}

/// Φ and Q_d of the low-cost model by [`Discretisation::FirstOrder`] or
/// [`Discretisation::SecondOrder`] (module documentation); `None` for Van Loan (the
/// caller then takes the dense exponential). Validates like
/// [`discretise`](super::discretise): `dt` positive and finite, the blocks finite.
/// Φ and Q_d are written into `phi` and `q` (every entry), so that a caller can build
/// them in place (they are 1.8 kB each in f64). Returns `Ok(false)`, writing nothing,
/// for Van Loan.
pub(crate) fn low_cost_discrete_into<T: RealField + Copy>(
    method: Discretisation,
    lin: &Linearisation<T>,
    noise: &ImuNoise<T>,
    phi: &mut SMatrix<T, N, N>,
    q: &mut SMatrix<T, N, N>,
) -> Result<bool, ErrorModelError> {
    let Some(second) = second_order(method) else {
        return Ok(false);
    };
    discrete(second, lin, noise, phi, q)?;
    Ok(true)
}

/// Φ of the low-cost model by block (module documentation): the non-zero blocks of Φ
/// besides its identity diagonal and `Φ_pv = I Δt` (the first-order step has the `Δt²`
/// blocks zero), and the blocks of Q_c.
#[derive(Debug, Clone, Copy)]
struct StepBlocks<T: RealField + Copy> {
    /// Second-order (else first-order) discretisation.
    second: bool,
    dt: T,
    /// The vectors of the skew-symmetric `Φ_pφ = [s_pφ×]` and `Φ_vφ = [s_vφ×]`.
    s_p_phi: Vector3<T>,
    s_v_phi: Vector3<T>,
    /// `Φ_pφ`, `Φ_p,ba`, `Φ_vφ`, `Φ_v,ba`, `Φ_v,bg`, `Φ_φ,bg`.
    p_phi: Matrix3<T>,
    p_ba: Matrix3<T>,
    v_phi: Matrix3<T>,
    v_ba: Matrix3<T>,
    v_bg: Matrix3<T>,
    phi_bg: Matrix3<T>,
    /// Diagonals of `Φ_ba,ba`, `Φ_bg,bg`.
    diag_a: Vector3<T>,
    diag_g: Vector3<T>,
    /// Q_c: `Q_v`, `Q_φ` (exactly symmetric) and the bias PSDs.
    q_v: Matrix3<T>,
    q_phi: Matrix3<T>,
    q_a: Vector3<T>,
    q_g: Vector3<T>,
}

/// The upper blocks of Q_d (those not listed are zero); `q_pp`, `q_vv`, `q_ff`
/// symmetric. The first-order Q_d has only (v,v), (φ,φ) and the bias diagonals.
#[derive(Debug, Clone, Copy)]
struct NoiseBlocks<T: RealField + Copy> {
    q_pp: Matrix3<T>,
    q_pv: Matrix3<T>,
    q_pf: Matrix3<T>,
    q_pa: Matrix3<T>,
    q_vv: Matrix3<T>,
    q_vf: Matrix3<T>,
    q_va: Matrix3<T>,
    q_vg: Matrix3<T>,
    q_ff: Matrix3<T>,
    q_fg: Matrix3<T>,
    q_aa: Vector3<T>,
    q_gg: Vector3<T>,
}

/// The blocks of one step, validated like [`discretise`](super::discretise): `dt`
/// positive and finite, the blocks of F and Q_c finite. The noise model was validated
/// when the model was built (its fields are private).
#[inline(always)]
fn step_blocks<T: RealField + Copy>(
    second: bool,
    lin: &Linearisation<T>,
    noise: &ImuNoise<T>,
) -> Result<StepBlocks<T>, ErrorModelError> {
    let dt = lin.dt;
    if !(dt > T::zero() && dt.is_finite()) {
        return Err(ErrorModelError::InvalidTimeStep(
            nalgebra::try_convert(dt).unwrap_or(f64::NAN),
        ));
    }
    let k = Blocks {
        a: -skew(&lin.f_n),
        b: -lin.c_bn,
        d_a: noise.accel_bias.decay_rate(),
        d_g: noise.gyro_bias.decay_rate(),
        q_v: rotate_diagonal(&lin.c_bn, &noise.accel_vrw.component_mul(&noise.accel_vrw)),
        q_phi: rotate_diagonal(&lin.c_bn, &noise.gyro_arw.component_mul(&noise.gyro_arw)),
        q_a: noise.accel_bias.psd(),
        q_g: noise.gyro_bias.psd(),
    };
    let finite = all_finite(&k.a) && all_finite(&k.b);
    if !finite {
        return Err(ErrorModelError::NonFinite("F"));
    }
    let finite = all_finite(&k.q_v) && all_finite(&k.q_phi);
    if !finite {
        return Err(ErrorModelError::NonFinite("Q_c"));
    }
    let half: T = nalgebra::convert(0.5);
    let one = Vector3::repeat(T::one());
    let z = Matrix3::zeros();

    // Φ (module documentation); the second-order terms are (FΔt)² / 2.
    let a_dt = k.a * dt;
    // F_vφ Δt = [u×] with u = −f̄ Δt, entry for entry.
    let u = -lin.f_n * dt;
    let b_dt = k.b * dt;
    let da_dt = k.d_a * dt;
    let dg_dt = k.d_g * dt;
    let (q_v, q_phi, q_a, q_g) = (symmetrize(&k.q_v), symmetrize(&k.q_phi), k.q_a, k.q_g);
    if !second {
        return Ok(StepBlocks {
            second,
            dt,
            s_p_phi: Vector3::zeros(),
            s_v_phi: u,
            p_phi: z,
            p_ba: z,
            v_phi: a_dt,
            v_ba: b_dt,
            v_bg: z,
            phi_bg: b_dt,
            diag_a: one + da_dt,
            diag_g: one + dg_dt,
            q_v,
            q_phi,
            q_a,
            q_g,
        });
    }
    let h2 = half * dt;
    Ok(StepBlocks {
        second,
        dt,
        s_p_phi: u * h2, // Φ_pφ = [s_pφ×]
        s_v_phi: u,
        p_phi: a_dt * h2,
        p_ba: b_dt * h2,
        v_phi: a_dt,
        v_ba: b_dt + scale_columns(&b_dt, &da_dt) * half,
        v_bg: skew_mm(&u, &b_dt) * half,
        phi_bg: b_dt + scale_columns(&b_dt, &dg_dt) * half,
        diag_a: one + da_dt + da_dt.component_mul(&da_dt) * half,
        diag_g: one + dg_dt + dg_dt.component_mul(&dg_dt) * half,
        q_v,
        q_phi,
        q_a,
        q_g,
    })
}

/// The blocks of Q_d from those of Φ and Q_c: `Q_c Δt` (first order), or
/// `½(Φ Q_c Φᵀ + Q_c)Δt` (second order) with `Φ Q_c Φᵀ = Σ_j Φ_{:,j} Q_jj Φ_{:,j}ᵀ`
/// over the block columns v, φ, b_a, b_g, symmetrised as
/// [`discretise`](super::discretise) does.
fn noise_blocks<T: RealField + Copy>(k: &StepBlocks<T>) -> NoiseBlocks<T> {
    let z = Matrix3::zeros();
    let dt = k.dt;
    if !k.second {
        return NoiseBlocks {
            q_pp: z,
            q_pv: z,
            q_pf: z,
            q_pa: z,
            q_vv: symmetrize(&(k.q_v * dt)),
            q_vf: z,
            q_va: z,
            q_vg: z,
            q_ff: symmetrize(&(k.q_phi * dt)),
            q_fg: z,
            q_aa: k.q_a * dt,
            q_gg: k.q_g * dt,
        };
    }
    let half: T = nalgebra::convert(0.5);
    let (u, s_p_phi) = (k.s_v_phi, k.s_p_phi);
    let dt2 = dt * dt;
    let p_phi_q = skew_mm(&s_p_phi, &k.q_phi); // Φ_pφ Q_φ
    let v_phi_q = skew_mm(&u, &k.q_phi); // Φ_vφ Q_φ
    let p_ba_q = scale_columns(&k.p_ba, &k.q_a); // Φ_p,ba q_a
    let v_ba_q = scale_columns(&k.v_ba, &k.q_a);
    let v_bg_q = scale_columns(&k.v_bg, &k.q_g);
    let phi_bg_q = scale_columns(&k.phi_bg, &k.q_g);
    let pp = k.q_v * dt2 + mm_skew_t(&p_phi_q, &s_p_phi) + mmt(&p_ba_q, &k.p_ba);
    let pv = k.q_v * dt + mm_skew_t(&p_phi_q, &u) + mmt(&p_ba_q, &k.v_ba);
    let vv = k.q_v + mm_skew_t(&v_phi_q, &u) + mmt(&v_ba_q, &k.v_ba) + mmt(&v_bg_q, &k.v_bg);
    let vf = v_phi_q + mmt(&v_bg_q, &k.phi_bg);
    let ff = k.q_phi + weighted_gram(&k.phi_bg, &k.q_g);
    let s = half * dt;
    let (diag_a, diag_g) = (k.diag_a, k.diag_g);
    NoiseBlocks {
        // Exactly symmetric: the diagonal blocks from their own symmetric parts.
        q_pp: symmetrize(&(pp * s)),
        q_pv: pv * s,
        q_pf: p_phi_q * s,
        q_pa: scale_columns(&p_ba_q, &diag_a) * s,
        q_vv: symmetrize(&((vv + k.q_v) * s)),
        q_vf: vf * s,
        q_va: scale_columns(&v_ba_q, &diag_a) * s,
        q_vg: scale_columns(&v_bg_q, &diag_g) * s,
        q_ff: symmetrize(&((ff + k.q_phi) * s)),
        q_fg: scale_columns(&phi_bg_q, &diag_g) * s,
        q_aa: (diag_a.component_mul(&k.q_a).component_mul(&diag_a) + k.q_a) * s,
        q_gg: (diag_g.component_mul(&k.q_g).component_mul(&diag_g) + k.q_g) * s,
    }
}

fn discrete<T: RealField + Copy>(
    second: bool,
    lin: &Linearisation<T>,
    noise: &ImuNoise<T>,
    phi: &mut SMatrix<T, N, N>,
    q: &mut SMatrix<T, N, N>,
) -> Result<(), ErrorModelError> {
    let k = step_blocks(second, lin, noise)?;
    let q_d = noise_blocks(&k);
    let (p, v, f, ba, bg) = (0, 3, 6, 9, 12);
    // Slice fills (nalgebra's element iterators are much slower for 225 entries).
    phi.as_mut_slice().fill(T::zero());
    for i in 0..N {
        phi[(i, i)] = T::one();
    }
    for i in 0..3 {
        phi[(p + i, v + i)] = k.dt;
    }
    write(phi, p, f, &k.p_phi);
    write(phi, p, ba, &k.p_ba);
    write(phi, v, f, &k.v_phi);
    write(phi, v, ba, &k.v_ba);
    write(phi, v, bg, &k.v_bg);
    write(phi, f, bg, &k.phi_bg);
    write_diagonal(phi, ba, &k.diag_a);
    write_diagonal(phi, bg, &k.diag_g);

    write_noise(q, &q_d);
    Ok(())
}

/// Q_d alone of the low-cost model by [`Discretisation::FirstOrder`] or
/// [`Discretisation::SecondOrder`], written into every entry of `q`, validated like
/// [`low_cost_discrete_into`] (whose Q_d it equals to the bit); `Ok(false)`, `q`
/// untouched, for Van Loan.
pub(crate) fn low_cost_noise_into<T: RealField + Copy>(
    method: Discretisation,
    lin: &Linearisation<T>,
    noise: &ImuNoise<T>,
    q: &mut SMatrix<T, N, N>,
) -> Result<bool, ErrorModelError> {
    let Some(second) = second_order(method) else {
        return Ok(false);
    };
    let k = step_blocks(second, lin, noise)?;
    write_noise(q, &noise_blocks(&k));
    Ok(true)
}

/// Writes the blocks of Q_d into every entry of `q`.
fn write_noise<T: RealField + Copy>(q: &mut SMatrix<T, N, N>, q_d: &NoiseBlocks<T>) {
    let (p, v, f, ba, bg) = (0, 3, 6, 9, 12);
    q.as_mut_slice().fill(T::zero());
    for (r, c, blk) in [
        (p, p, &q_d.q_pp),
        (p, v, &q_d.q_pv),
        (p, f, &q_d.q_pf),
        (p, ba, &q_d.q_pa),
        (v, v, &q_d.q_vv),
        (v, f, &q_d.q_vf),
        (v, ba, &q_d.q_va),
        (v, bg, &q_d.q_vg),
        (f, f, &q_d.q_ff),
        (f, bg, &q_d.q_fg),
    ] {
        write(q, r, c, blk);
        if r != c {
            write(q, c, r, &blk.transpose());
        }
    }
    write_diagonal(q, ba, &q_d.q_aa);
    write_diagonal(q, bg, &q_d.q_gg);
}

/// `Φ P Φᵀ + Q_d` of the low-cost step from `lin` written straight from the blocks
/// of Φ and Q_d into every entry of `out`, without forming either (module
/// documentation, "The fused step"); `Ok(false)`, `out` untouched, for Van Loan.
/// Validates like [`low_cost_discrete_into`].
pub(crate) fn low_cost_fused_step<T: RealField + Copy>(
    method: Discretisation,
    lin: &Linearisation<T>,
    noise: &ImuNoise<T>,
    p: &SMatrix<T, N, N>,
    out: &mut SMatrix<T, N, N>,
) -> Result<bool, ErrorModelError> {
    let Some(second) = second_order(method) else {
        return Ok(false);
    };
    let k = step_blocks(second, lin, noise)?;
    #[cfg(target_arch = "x86_64")]
    if avx2::fused_kernel(&k, p, out) {
        return Ok(true);
    }
    fused_kernel(&k, p, out);
    Ok(true)
}

/// `D M` for a diagonal D.
#[inline(always)]
fn scale_rows<T: RealField + Copy>(d: &Vector3<T>, m: &Matrix3<T>) -> Matrix3<T> {
    block(|i, j| d[i] * m[(i, j)])
}

/// The fused kernel (module documentation, "The fused step"): with `P' = P + ½Q_cΔt`
/// (second order; `P` itself for the first), `T = Φ P'` by block rows (rows δp and δv
/// in full, row φ from its block column on, the bias rows diagonal scalings), then the
/// upper blocks of `Y = T Φᵀ`, mirrored, plus `½Q_cΔt` (or `Q_cΔt`) on the diagonal
/// blocks. Φ's identity blocks cost no products, and `T_vp` is not needed, so 36 3×3
/// products remain.
fn fused_kernel<T: RealField + Copy>(k: &StepBlocks<T>, p: &SMatrix<T, N, N>, out: &mut SMatrix<T, N, N>) {
    let dt = k.dt;
    let half: T = nalgebra::convert(0.5);
    // The diagonal blocks of Q_c scaled: h before the products, s after (h + s = Δt).
    let (h, s) = if k.second {
        (half * dt, half * dt)
    } else {
        (T::zero(), dt)
    };
    let diag = |d: &Vector3<T>| Matrix3::from_diagonal(d);
    let qc = [Matrix3::zeros(), k.q_v, k.q_phi, diag(&k.q_a), diag(&k.q_g)];
    let b = |i: usize, j: usize| -> Matrix3<T> {
        let m = p.fixed_view::<3, 3>(3 * i, 3 * j).into_owned();
        if i == j && i > 0 {
            m + qc[i] * h
        } else {
            m
        }
    };
    // Rows δp, δv of T = Φ P: T_pj = P_pj + Δt P_vj + Φ_pφ P_φj + Φ_p,ba P_aj,
    // T_vj = P_vj + Φ_vφ P_φj + Φ_v,ba P_aj + Φ_v,bg P_gj (j ≥ 1: the upper blocks of
    // Y do not use T_vp).
    // Written out per block column (a macro, so that every index is a constant).
    macro_rules! t_p {
        ($j:literal) => {
            b(0, $j) + b(1, $j) * dt + skew_mm(&k.s_p_phi, &b(2, $j)) + mm(&k.p_ba, &b(3, $j))
        };
    }
    macro_rules! t_v {
        ($j:literal) => {
            b(1, $j) + skew_mm(&k.s_v_phi, &b(2, $j)) + mm(&k.v_ba, &b(3, $j)) + mm(&k.v_bg, &b(4, $j))
        };
    }
    let tp = [t_p!(0), t_p!(1), t_p!(2), t_p!(3), t_p!(4)];
    let tv = [Matrix3::zeros(), t_v!(1), t_v!(2), t_v!(3), t_v!(4)];
    // Row φ from block column φ: T_φj = P_φj + Φ_φ,bg P_gj; the bias rows D P.
    let p_gg = b(4, 4);
    let t_ff = b(2, 2) + mm(&k.phi_bg, &b(4, 2));
    let t_fa = b(2, 3) + mm(&k.phi_bg, &b(4, 3));
    let t_fg = b(2, 4) + mm(&k.phi_bg, &p_gg);
    let t_aa = scale_rows(&k.diag_a, &b(3, 3));
    let t_ag = scale_rows(&k.diag_a, &b(3, 4));
    let t_gg = scale_rows(&k.diag_g, &p_gg);

    // Upper blocks of Y = T Φᵀ: Y_ip = T_ip + Δt T_iv + T_iφ Φ_pφᵀ + T_ia Φ_p,baᵀ,
    // Y_iv = T_iv + T_iφ Φ_vφᵀ + T_ia Φ_v,baᵀ + T_ig Φ_v,bgᵀ, Y_iφ = T_iφ + T_ig Φ_φ,bgᵀ,
    // Y_ia = T_ia D_a, Y_ig = T_ig D_g.
    let y_pp = tp[0] + tp[1] * dt + mm_skew_t(&tp[2], &k.s_p_phi) + mmt(&tp[3], &k.p_ba);
    let y_pv = tp[1] + mm_skew_t(&tp[2], &k.s_v_phi) + mmt(&tp[3], &k.v_ba) + mmt(&tp[4], &k.v_bg);
    let y_vv = tv[1] + mm_skew_t(&tv[2], &k.s_v_phi) + mmt(&tv[3], &k.v_ba) + mmt(&tv[4], &k.v_bg);
    let y_pf = tp[2] + mmt(&tp[4], &k.phi_bg);
    let y_vf = tv[2] + mmt(&tv[4], &k.phi_bg);
    let y_ff = t_ff + mmt(&t_fg, &k.phi_bg);
    // Each block (i, j), i ≤ j, of Y (plus the rest of Q_c on the diagonal) goes
    // straight into `out` with its mirror image, so that every entry of `out` is written.
    put_diagonal(out, 0, &y_pp);
    put(out, 0, 1, &y_pv);
    put(out, 0, 2, &y_pf);
    put(out, 0, 3, &scale_columns(&tp[3], &k.diag_a));
    put(out, 0, 4, &scale_columns(&tp[4], &k.diag_g));
    put_diagonal(out, 1, &(y_vv + qc[1] * s));
    put(out, 1, 2, &y_vf);
    put(out, 1, 3, &scale_columns(&tv[3], &k.diag_a));
    put(out, 1, 4, &scale_columns(&tv[4], &k.diag_g));
    put_diagonal(out, 2, &(y_ff + qc[2] * s));
    put(out, 2, 3, &scale_columns(&t_fa, &k.diag_a));
    put(out, 2, 4, &scale_columns(&t_fg, &k.diag_g));
    put_diagonal(out, 3, &(scale_columns(&t_aa, &k.diag_a) + qc[3] * s));
    put(out, 3, 4, &scale_columns(&t_ag, &k.diag_g));
    put_diagonal(out, 4, &(scale_columns(&t_gg, &k.diag_g) + qc[4] * s));
}

/// Block (i, j), i < j, of a symmetric 15×15 matrix and its mirror (j, i).
#[inline(always)]
fn put<T: RealField + Copy>(out: &mut SMatrix<T, N, N>, i: usize, j: usize, v: &Matrix3<T>) {
    out.fixed_view_mut::<3, 3>(3 * i, 3 * j).copy_from(v);
    out.fixed_view_mut::<3, 3>(3 * j, 3 * i).tr_copy_from(v);
}

/// Diagonal block i from the upper triangle of `v`, mirrored: exactly symmetric.
#[inline(always)]
fn put_diagonal<T: RealField + Copy>(out: &mut SMatrix<T, N, N>, i: usize, v: &Matrix3<T>) {
    for c in 0..3 {
        for r in 0..=c {
            out[(3 * i + r, 3 * i + c)] = v[(r, c)];
            out[(3 * i + c, 3 * i + r)] = v[(r, c)];
        }
    }
}

/// The dense column ranges of each 3-block row of the low-cost pattern (module
/// documentation), besides the diagonal and the δp–δv diagonal.
const fn row_support(block_row: usize) -> (usize, usize) {
    match block_row {
        0 | 1 => (6, 15),
        2 => (12, 15),
        _ => (0, 0),
    }
}

/// What the low-cost pattern requires of entry (r, c): 0 nothing, 1 exactly zero,
/// 2 exactly one.
const fn requirement(r: usize, c: usize) -> u8 {
    let (br, bc) = (r / 3, c / 3);
    if r == c {
        return if br < 3 { 2 } else { 0 };
    }
    if br == 0 && bc == 1 {
        return if r + 3 == c { 0 } else { 1 };
    }
    let (a, b) = row_support(br);
    if c >= a && c < b {
        0
    } else {
        1
    }
}

/// The pattern, column-major: the weight (1 where the entry is prescribed) and the
/// prescribed value per entry.
const WEIGHT: [f64; N * N] = pattern(false);
const TARGET: [f64; N * N] = pattern(true);

const fn pattern(target: bool) -> [f64; N * N] {
    let mut out = [0.0; N * N];
    let mut i = 0;
    while i < N * N {
        out[i] = match (requirement(i % N, i / N), target) {
            (1, false) | (2, false) | (2, true) => 1.0,
            _ => 0.0,
        };
        i += 1;
    }
    out
}

/// Whether `phi` has the low-cost pattern (module documentation): every entry outside
/// it is exactly zero and the identity blocks' diagonals exactly one. NaN fails.
fn has_low_cost_pattern<T: RealField + Copy>(phi: &SMatrix<T, N, N>) -> bool {
    // Σ w |Φ_rc − t_rc| without an early exit, one accumulator per row so that the
    // additions of a column are independent and the loop vectorises.
    let mut acc = [T::zero(); N];
    let weight: [T; N * N] = WEIGHT.map(nalgebra::convert);
    let target: [T; N * N] = TARGET.map(nalgebra::convert);
    for (c, column) in phi.data.0.iter().enumerate() {
        for r in 0..N {
            let i = c * N + r;
            acc[r] += weight[i] * (column[r] - target[i]).abs();
        }
    }
    acc.iter().fold(T::zero(), |sum, &s| sum + s) == T::zero()
}

/// `Φ P Φᵀ + Q_d` for the 15-state low-cost Φ (module documentation): the
/// block-sparse kernel when Φ has the low-cost pattern, else
/// [`structured_covariance_step`]. Equal to
/// [`dense_covariance_step`](super::dense_covariance_step) to rounding for any Φ and
/// symmetric P, and exactly symmetric when Q_d is.
pub fn low_cost_covariance_step<T: RealField + Copy>(
    p: &SMatrix<T, N, N>,
    phi: &SMatrix<T, N, N>,
    q_d: &SMatrix<T, N, N>,
) -> SMatrix<T, N, N> {
    if has_low_cost_pattern(phi) {
        low_cost_kernel(p, phi, q_d)
    } else {
        structured_covariance_step(p, phi, q_d)
    }
}

/// Columns as arrays: column c of a 15×15 matrix is `m[c]`.
type Columns<T> = [[T; N]; N];

/// `dst[c][0..R] = Σ_k Φ[c, k] src[k][0..R]` for every column c in `cols`: the first R
/// rows of columns of `src Φᵀ` from the non-zero entries of row c of the low-cost Φ
/// (module documentation). R is a constant so that the combination of R-vectors
/// unrolls and vectorises, and the accumulator stays in registers.
#[inline(always)]
fn column_combos<T: RealField + Copy, const R: usize>(
    phi: &Columns<T>,
    src: &Columns<T>,
    dst: &mut Columns<T>,
    cols: core::ops::Range<usize>,
) {
    for c in cols {
        let bc = c / 3;
        let mut acc = [T::zero(); R];
        let d = phi[c][c];
        for r in 0..R {
            acc[r] = d * src[c][r];
        }
        if bc == 0 {
            // The δp–δv diagonal entry Φ[c, c + 3].
            let e = phi[c + 3][c];
            for r in 0..R {
                acc[r] += e * src[c + 3][r];
            }
        }
        let (a, b) = row_support(bc);
        for k in a..b {
            let e = phi[k][c];
            for r in 0..R {
                acc[r] += e * src[k][r];
            }
        }
        dst[c][..R].copy_from_slice(&acc);
    }
}

/// The kernel (module documentation): Z = P Φᵀ, X = Zᵀ, upper triangle of X Φᵀ,
/// mirrored, plus Q_d.
fn low_cost_kernel<T: RealField + Copy>(
    p: &SMatrix<T, N, N>,
    phi: &SMatrix<T, N, N>,
    q_d: &SMatrix<T, N, N>,
) -> SMatrix<T, N, N> {
    let phi = &phi.data.0;
    let mut z = [[T::zero(); N]; N];
    column_combos::<T, N>(phi, &p.data.0, &mut z, 0..N);
    // X = Zᵀ.
    let mut x = [[T::zero(); N]; N];
    for (c, col) in z.iter().enumerate() {
        for (r, v) in col.iter().enumerate() {
            x[r][c] = *v;
        }
    }
    // Upper triangle of Y = X Φᵀ: a column in block j needs rows 0..3(j+1).
    let mut y = [[T::zero(); N]; N];
    column_combos::<T, 3>(phi, &x, &mut y, 0..3);
    column_combos::<T, 6>(phi, &x, &mut y, 3..6);
    column_combos::<T, 9>(phi, &x, &mut y, 6..9);
    column_combos::<T, N>(phi, &x, &mut y, 9..N);
    let mut out = *q_d;
    let o = &mut out.data.0;
    for c in 0..N {
        for r in 0..c {
            let v = y[c][r];
            o[c][r] += v;
            o[r][c] += v;
        }
        o[c][c] += y[c][c];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error_model::{BiasModel, PhiAngleModel};
    use crate::strapdown::{ImuInterval, ImuRates};
    use crate::{GeodeticPosition, InsState};
    use nalgebra::UnitQuaternion;

    /// The cross-product forms are the full products with the skew matrix, to the bit.
    #[test]
    fn skew_products_equal_the_full_products() {
        for seed in 0..50 {
            let f = |k: usize| ((seed * 31 + k * 7) as f64 * 0.713).sin() * 10f64.powi(k as i32 % 5 - 2);
            let s = Vector3::new(f(0), f(1), f(2));
            let x = Matrix3::from_fn(|i, j| f(3 + 3 * i + j));
            assert_eq!(skew_mm(&s, &x), mm(&skew(&s), &x));
            assert_eq!(mm_skew_t(&x, &s), mmt(&x, &skew(&s)));
        }
    }

    /// Every discretisation of the low-cost model has the pattern, so the engines run
    /// the kernel (not the fallback); the identity does too, a full Φ does not.
    #[test]
    fn low_cost_transitions_have_the_pattern() {
        let noise = ImuNoise::isotropic(
            1e-3,
            1e-2,
            BiasModel::GaussMarkov {
                sigma: Vector3::repeat(1e-3),
                tau: Vector3::new(100.0, 50.0, 300.0),
            },
            BiasModel::RandomWalk {
                density: Vector3::repeat(1e-4),
            },
        );
        let x = InsState::new(
            GeodeticPosition::new(0.9, 0.1, 50.0),
            Vector3::new(1.0, 0.5, 0.2),
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        );
        let u = ImuInterval::new(
            ImuRates::new(Vector3::new(0.1, 0.6, 0.0), Vector3::new(0.5, 0.2, -9.8)),
            ImuRates::new(Vector3::new(0.2, 0.5, 0.1), Vector3::new(0.4, 0.3, -9.7)),
        );
        let m = PhiAngleModel::low_cost(noise).unwrap();
        for method in [
            Discretisation::FirstOrder,
            Discretisation::SecondOrder,
            Discretisation::VanLoan,
        ] {
            for dt in [1e-3, 0.01, 1.0] {
                let (phi, _) = m.with_discretisation(method).discrete(&x, &u, dt).unwrap();
                assert!(has_low_cost_pattern(&phi), "{method:?} Δt {dt}");
            }
        }
        assert!(has_low_cost_pattern(&SMatrix::<f64, N, N>::identity()));
        let full = PhiAngleModel::full(crate::GravityModel::Wgs84, noise).unwrap();
        let (phi, _) = full.discrete(&x, &u, 0.01).unwrap();
        assert!(!has_low_cost_pattern(&phi));
        let mut nan = SMatrix::<f64, N, N>::identity();
        nan[(3, 3)] = f64::NAN;
        assert!(!has_low_cost_pattern(&nan));
        // Each prescribed entry is checked: disturbing any one leaves the pattern.
        for (i, &w) in WEIGHT.iter().enumerate() {
            if w == 1.0 {
                let mut phi = SMatrix::<f64, N, N>::identity();
                phi.as_mut_slice()[i] += 0.5;
                assert!(!has_low_cost_pattern(&phi), "entry {i}");
            }
        }
    }
}
