//! Observability of a linearised system along a trajectory: the stacked observability
//! matrix, its numerical rank and singular values, the unobservable directions named
//! by state, the information Gramian, and a per-state degree of observability from
//! the covariance recursion.
//!
//! # The system
//! A linear(ised) time-varying system over epochs `k = 0, 1, …, K`,
//!
//! ```text
//! x_{k+1} = Φ_k x_k + w_k,   w_k ~ N(0, Q_k)
//! z_k     = H_k x_k + v_k,   v_k ~ N(0, R_k)
//! ```
//!
//! for instance the error state of an estim [`ProcessModel`] / [`MeasurementModel`]
//! pair linearised along a nominal trajectory. An epoch may carry no measurement, one,
//! or several of different dimensions. [`LinearisedTrajectory`] records the sequence
//! (raw matrices, or straight from the models with
//! [`propagate_with`](LinearisedTrajectory::propagate_with) and
//! [`observe_with`](LinearisedTrajectory::observe_with)); with
//! `Φ_{k,0} = Φ_{k−1} ⋯ Φ_0` (`Φ_{0,0} = I`) it gives:
//!
//! - **the stacked observability matrix** `O = [H_0; H_1 Φ_{1,0}; H_2 Φ_{2,0}; …]`
//!   (`Σ M_k × N`; for a time-invariant pair over N epochs the Kalman matrix
//!   `[C; CA; …; CA^{N−1}]`), and its whitened form `Õ`, each block row `L_k⁻¹ H_k Φ_{k,0}`
//!   with `R_k = L_k L_kᵀ` (Cholesky), so that every row is in units of its own noise
//!   and no sensor's units distort the rank ([`observability_matrix`],
//!   [`whitened_observability_matrix`]);
//! - **the rank analysis** ([`analyse`] → [`ObservabilityReport`]): singular values,
//!   numerical rank, and the unobservable subspace — the right singular vectors whose
//!   singular value is at most `τ · σ_max` — for the initial state `x_0`;
//! - **the information Gramian** `W = Σ_k Φ_{k,0}ᵀ H_kᵀ R_k⁻¹ H_k Φ_{k,0} = ÕᵀÕ` and its
//!   eigenvalues, the squares of the singular values of `Õ`
//!   ([`information_gramian`]);
//! - **the degree of observability** per state ([`degree_of_observability`]): the
//!   posterior/prior variance ratio from the covariance recursion over the window.
//!
//! # Numerical rank (the tolerance)
//! The initial state is observable over the window iff `O` has full column rank N; a
//! direction `δx_0` is unobservable iff `O δx_0 = 0` (it changes no measurement).
//! Numerically, a singular value counts as zero when `σ_i ≤ τ σ_max`, with the relative
//! tolerance `τ = max(rows, N) · ε` by default (ε the machine epsilon, 2.2·10⁻¹⁶ in f64):
//! the default of MATLAB's `rank` and NumPy's `matrix_rank`, which also cite it from
//! the SVD solution of linear least squares in Press et al., *Numerical Recipes*, 3rd
//! ed., 2007, §2.6. It is only just above rounding: when
//! Φ or H are themselves exact only to a few ulps of something larger (a transition
//! built as `T A T⁻¹`, say), pass a larger
//! [`ObservabilityOptions::relative_tolerance`] — which also counts weakly observable
//! directions as unobservable (e.g. `1e-10`, or `1e-6` for "practically unobservable").
//!
//! The singular values come from a QR factorisation of `Õ` followed by the SVD of its
//! N×N triangular factor `R` (Golub & Van Loan, *Matrix Computations*, 4th ed., 2013,
//! the R-SVD): `Õ = Q R` with orthonormal Q gives `ÕᵀÕ = RᵀR`, so `R` has exactly the
//! singular values and right singular vectors of `Õ`, and the Householder QR is
//! backward stable — unlike an eigen-decomposition of the Gramian, which squares the
//! condition number and loses half the digits of the small singular values.
//!
//! Cost (release build, this project's 2-core machine): QR + SVD of R took 0.19–0.22 ms
//! for a 3000×15 matrix and 6.4–7.7 ms for 30000×24, against 0.45 and 15 ms for
//! nalgebra's SVD of the tall matrix; faer 0.24, whose SVD also starts with a QR for
//! tall matrices, took 0.26–0.30 and 5.8–7.5 ms (V only; 0.39–0.50 and 10.5–12.4 ms for
//! its thin SVD with U), within the run-to-run spread; on square-ish 4N×N matrices
//! (`backend/{nalgebra,faer}/svd/N`, feature `faer`) nalgebra wins up to N = 60 and faer
//! from N = 120, far above this module's state sizes. Building `Õ` itself costs more: one N×N product per epoch
//! for `Φ_{k,0}` (37 ms of the 40 ms [`analyse`] takes on 10000 epochs of N = 24).

//! # State scaling and named directions
//! The unobservable subspace is a subspace; its basis from the SVD is an arbitrary
//! rotation within it. [`ObservabilityReport::unobservable_directions`] returns a basis
//! a person can read: the reduced row-echelon form of the null-space basis (complete
//! pivoting), so that each direction has a *pivot* state of positive weight that no
//! other direction contains. When the subspace is spanned by vectors with disjoint
//! state supports (position alone; heading alone; a tilt–bias pair) this recovers
//! exactly those vectors. Each direction lists every state with its weight, largest
//! first; [`NamedDirection::dominant`] keeps the large ones.
//!
//! Weights compare states of different units, so a direction's weights are only
//! meaningful in chosen units: [`ObservabilityOptions::state_scale`] (for instance the
//! prior standard deviations) analyses `O diag(s)`, i.e. the state `ξ = x ./ s`; the
//! subspace is the same, its description is in units of `s`. The basis-independent
//! summary per state is the [unobservable fraction](ObservabilityReport::unobservable_fraction)
//! `‖P_null e_i‖ ∈ [0, 1]`: 0 when state i is observable (a function of the
//! measurements), 1 when its direction lies entirely in the unobservable subspace.
//!
//! # Degree of observability
//! [`degree_of_observability`] runs the Kalman covariance recursion (Joseph-form updates,
//! `P ← Φ P Φᵀ + Q` predictions, in recording order) from a prior `P_0` and reports per
//! state
//!
//! - `initial_i = [P_{0|K}]_ii / [P_0]_ii`: how much the whole window teaches about the
//!   initial state — the smoothed covariance of `x_0`, obtained by carrying `x_0` as a
//!   constant augmentation `[x_k; x_0]` through the recursion. This is the estimability
//!   of Baram & Kailath ("Estimability and regulability of linear systems", IEEE TAC
//!   33(12), 1988): 0 when the state is determined, 1 when the measurements say nothing
//!   about it. With `Q = 0` it equals `diag((P_0⁻¹ + W)⁻¹) ./ diag(P_0)`.
//! - `terminal_i = [P_{K|K}]_ii / [P_K^−]_ii`: the filtered variance at the last epoch
//!   over the variance the same recursion gives without any measurement. This also
//!   credits a state for observed states that *drive* it (an unobservable offset plus an
//!   observed drift is partly known at the end), so read `initial` for observability
//!   of the state itself.
//!
//! Both ratios lie in `[0, 1]` (measurements only reduce covariance; rounding outside
//! the interval is clipped); a state whose measurement-free variance is exactly zero
//! gets 1 (the measurements taught it nothing the dynamics had not).
//!
//! Related reading: Goshen-Meskin & Bar-Itzhack, "Observability analysis of piece-wise
//! constant systems", IEEE TAES 28(4), 1992; Ham & Brown, "Observability, eigenvalues,
//! and Kalman filtering", IEEE TAES 19(2), 1983.
//!
//! # Example
//! A 1-D constant-velocity model observed in velocity only: the position offset is
//! unobservable, and the report names it.
//! ```
//! use estim_core::observability::{LinearisedTrajectory, ObservabilityOptions};
//! use nalgebra::{Matrix1, Matrix2, RowVector2};
//!
//! let dt = 0.1;
//! let phi = Matrix2::<f64>::new(1.0, dt, 0.0, 1.0);
//! let mut traj = LinearisedTrajectory::<f64>::new(["p", "v"]).unwrap();
//! for _ in 0..10 {
//!     traj.observe(&RowVector2::new(0.0, 1.0), &Matrix1::new(0.01)).unwrap();
//!     traj.propagate(&phi, &Matrix2::zeros()).unwrap();
//! }
//! let report = traj.analyse(&ObservabilityOptions::default()).unwrap();
//! assert_eq!(report.rank, 1);
//! let d = &report.unobservable_directions[0];
//! assert_eq!(d.pivot_name(), "p");
//! assert!((d.weight_of("p") - 1.0).abs() < 1e-12);
//!
//! let dof = traj.degree_of_observability(&Matrix2::identity()).unwrap();
//! assert!((dof.initial_of("p").unwrap() - 1.0).abs() < 1e-12); // not observed at all
//! assert!(dof.initial_of("v").unwrap() < 0.01); // observed
//! ```
//!
//! [`observability_matrix`]: LinearisedTrajectory::observability_matrix
//! [`whitened_observability_matrix`]: LinearisedTrajectory::whitened_observability_matrix
//! [`analyse`]: LinearisedTrajectory::analyse
//! [`information_gramian`]: LinearisedTrajectory::information_gramian
//! [`degree_of_observability`]: LinearisedTrajectory::degree_of_observability

use core::cmp::Ordering;
use core::fmt;
use core::ops::Range;

use nalgebra::linalg::{Cholesky, SymmetricEigen, QR, SVD};
use nalgebra::{DMatrix, DVector, Dim, Matrix, RawStorage, RealField};
use thiserror::Error;

use crate::error::ModelError;
use crate::model::{MeasurementModel, ProcessModel};

/// Why an observability computation refused its input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ObservabilityError {
    /// A matrix or vector does not have the size the system needs.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    Dimension {
        /// What was mis-sized.
        what: &'static str,
        /// The expected size.
        expected: usize,
        /// The size given.
        got: usize,
    },
    /// A NaN or infinity in an input or an intermediate result (e.g. a product of
    /// transitions that overflowed).
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
    /// A matrix that must be symmetric is not (relative asymmetry above √ε).
    #[error("{0} is not symmetric")]
    NotSymmetric(&'static str),
    /// A matrix that must be positive definite (R, P_0, S) is not.
    #[error("{0} is not positive definite")]
    NotPositiveDefinite(&'static str),
    /// A matrix that must be positive semi-definite (Q) is not.
    #[error("{0} is not positive semi-definite")]
    NotPositiveSemidefinite(&'static str),
    /// An argument outside its domain (no states, a negative tolerance, a
    /// non-positive scale, an empty window, …).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// An iterative decomposition (SVD, symmetric eigen-decomposition) did not converge.
    #[error("{0} did not converge")]
    NoConvergence(&'static str),
    /// A model refused its input while the trajectory was recorded from it.
    #[error("model error: {0}")]
    Model(#[from] ModelError),
}

/// One recorded event, in order.
#[derive(Debug, Clone, PartialEq)]
enum Event<T: RealField + Copy> {
    /// A measurement at the current epoch: `H` (m×N), `R` (m×m), and `L⁻¹ H`.
    Measurement {
        h: DMatrix<T>,
        r: DMatrix<T>,
        whitened: DMatrix<T>,
    },
    /// The transition to the next epoch: Φ and Q_d (N×N).
    Transition { phi: DMatrix<T>, q_d: DMatrix<T> },
}

/// A recorded linear(ised) system along a trajectory: state names, and in order the
/// measurements `(H_k, R_k)` at each epoch and the transitions `(Φ_k, Q_k)` between
/// epochs (module documentation for the equations).
///
/// Every recording method validates its input (sizes, finiteness, symmetry, R positive
/// definite, Q positive semi-definite) and leaves the trajectory unchanged on error.
/// The recording keeps every matrix: about `2N²` scalars per transition (Φ and Q) plus
/// `2MN + M²` per measurement — 4.4 kB per epoch for N = 15 and a 3-row measurement,
/// in f64.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearisedTrajectory<T: RealField + Copy> {
    names: Vec<String>,
    events: Vec<Event<T>>,
    epochs: usize,
    rows: usize,
}

/// Copy any nalgebra matrix into a dynamic one.
fn to_dynamic<T, R, C, S>(m: &Matrix<T, R, C, S>) -> DMatrix<T>
where
    T: RealField + Copy,
    R: Dim,
    C: Dim,
    S: RawStorage<T, R, C>,
{
    DMatrix::from_iterator(m.nrows(), m.ncols(), m.iter().copied())
}

fn check_finite<T: RealField + Copy>(m: &DMatrix<T>, what: &'static str) -> Result<(), ObservabilityError> {
    if m.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(ObservabilityError::NonFinite(what))
    }
}

fn check_shape<T: RealField + Copy>(
    m: &DMatrix<T>,
    rows: usize,
    cols: usize,
    what_rows: &'static str,
    what_cols: &'static str,
) -> Result<(), ObservabilityError> {
    if m.nrows() != rows {
        return Err(ObservabilityError::Dimension {
            what: what_rows,
            expected: rows,
            got: m.nrows(),
        });
    }
    if m.ncols() != cols {
        return Err(ObservabilityError::Dimension {
            what: what_cols,
            expected: cols,
            got: m.ncols(),
        });
    }
    Ok(())
}

/// Finite and symmetric to a relative `√ε`; returns `½(A + Aᵀ)`.
fn symmetric_part<T: RealField + Copy>(
    m: &DMatrix<T>,
    what: &'static str,
) -> Result<DMatrix<T>, ObservabilityError> {
    check_finite(m, what)?;
    let scale = m.amax().max(T::one());
    if (m - m.transpose()).amax() > T::default_epsilon().sqrt() * scale {
        return Err(ObservabilityError::NotSymmetric(what));
    }
    Ok(symmetrize(m))
}

fn symmetrize<T: RealField + Copy>(m: &DMatrix<T>) -> DMatrix<T> {
    (m + m.transpose()) * nalgebra::convert::<f64, T>(0.5)
}

/// Positive semi-definite to `√ε · max|A|` (the test of `linalg::validate_covariance`).
fn check_psd<T: RealField + Copy>(m: &DMatrix<T>, what: &'static str) -> Result<(), ObservabilityError> {
    let jitter = T::default_epsilon().sqrt() * m.amax();
    if jitter == T::zero() {
        return Ok(()); // the zero matrix
    }
    let n = m.nrows();
    match Cholesky::new(m + DMatrix::<T>::identity(n, n) * jitter) {
        Some(_) => Ok(()),
        None => Err(ObservabilityError::NotPositiveSemidefinite(what)),
    }
}

/// An iteration budget for nalgebra's implicit-shift SVD / eigen loops.
fn max_iterations(n: usize) -> usize {
    1000 + 300 * n
}

impl<T: RealField + Copy> LinearisedTrajectory<T> {
    /// An empty trajectory (one epoch, no measurement yet) for a state with these
    /// component names, in state order (e.g. `["δp_N", …, "b_gz"]`); the state
    /// dimension N is their number.
    ///
    /// # Errors
    /// [`ObservabilityError::InvalidArgument`] when no name is given.
    pub fn new<I, S>(names: I) -> Result<Self, ObservabilityError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let names: Vec<String> = names.into_iter().map(Into::into).collect();
        if names.is_empty() {
            return Err(ObservabilityError::InvalidArgument(
                "the state needs at least one component".into(),
            ));
        }
        Ok(Self {
            names,
            events: Vec::new(),
            epochs: 1,
            rows: 0,
        })
    }

    /// An empty trajectory for an N-dimensional state named `x0`, `x1`, ….
    ///
    /// # Errors
    /// [`ObservabilityError::InvalidArgument`] for `n = 0`.
    pub fn with_dimension(n: usize) -> Result<Self, ObservabilityError> {
        Self::new((0..n).map(|i| format!("x{i}")))
    }

    /// The state dimension N.
    pub fn dimension(&self) -> usize {
        self.names.len()
    }

    /// The state component names.
    pub fn state_names(&self) -> &[String] {
        &self.names
    }

    /// Number of epochs: transitions recorded + 1.
    pub fn epochs(&self) -> usize {
        self.epochs
    }

    /// Total measurement rows `Σ M_k` (the row count of the stacked matrix).
    pub fn measurement_rows(&self) -> usize {
        self.rows
    }

    /// Number of measurements recorded.
    pub fn measurement_count(&self) -> usize {
        self.events
            .iter()
            .filter(|e| matches!(e, Event::Measurement { .. }))
            .count()
    }

    /// Record a measurement at the current epoch: `H` (M×N) and its noise covariance
    /// `R` (M×M, symmetric positive definite). Several measurements at one epoch stack.
    ///
    /// # Errors
    /// [`ObservabilityError::Dimension`] for mis-sized matrices, `NonFinite`,
    /// `NotSymmetric` or `NotPositiveDefinite` (R) for bad values.
    pub fn observe<R1, C1, S1, R2, C2, S2>(
        &mut self,
        h: &Matrix<T, R1, C1, S1>,
        r: &Matrix<T, R2, C2, S2>,
    ) -> Result<(), ObservabilityError>
    where
        R1: Dim,
        C1: Dim,
        S1: RawStorage<T, R1, C1>,
        R2: Dim,
        C2: Dim,
        S2: RawStorage<T, R2, C2>,
    {
        let h = to_dynamic(h);
        let r = to_dynamic(r);
        let m = h.nrows();
        check_shape(&h, m, self.dimension(), "H rows", "H columns (state dimension)")?;
        if m == 0 {
            return Err(ObservabilityError::InvalidArgument(
                "a measurement needs at least one row".into(),
            ));
        }
        check_shape(&r, m, m, "R rows (measurement dimension)", "R columns")?;
        check_finite(&h, "H")?;
        let r = symmetric_part(&r, "R")?;
        let chol = Cholesky::new(r.clone()).ok_or(ObservabilityError::NotPositiveDefinite("R"))?;
        let whitened = chol
            .l()
            .solve_lower_triangular(&h)
            .ok_or(ObservabilityError::NotPositiveDefinite("R"))?;
        check_finite(&whitened, "R⁻¹ᐟ² H")?;
        self.rows += m;
        self.events.push(Event::Measurement { h, r, whitened });
        Ok(())
    }

    /// Record the transition from the current epoch to the next: `Φ` (N×N) and the
    /// discrete process noise `Q_d` (N×N, symmetric positive semi-definite; pass zeros
    /// for a deterministic system — only the degree of observability uses Q).
    ///
    /// # Errors
    /// [`ObservabilityError::Dimension`], `NonFinite`, `NotSymmetric`,
    /// `NotPositiveSemidefinite`.
    pub fn propagate<R1, C1, S1, R2, C2, S2>(
        &mut self,
        phi: &Matrix<T, R1, C1, S1>,
        q_d: &Matrix<T, R2, C2, S2>,
    ) -> Result<(), ObservabilityError>
    where
        R1: Dim,
        C1: Dim,
        S1: RawStorage<T, R1, C1>,
        R2: Dim,
        C2: Dim,
        S2: RawStorage<T, R2, C2>,
    {
        let n = self.dimension();
        let phi = to_dynamic(phi);
        let q_d = to_dynamic(q_d);
        check_shape(&phi, n, n, "Φ rows", "Φ columns")?;
        check_shape(&q_d, n, n, "Q rows", "Q columns")?;
        check_finite(&phi, "Φ")?;
        let q_d = symmetric_part(&q_d, "Q")?;
        check_psd(&q_d, "Q")?;
        self.epochs += 1;
        self.events.push(Event::Transition { phi, q_d });
        Ok(())
    }

    /// Record a measurement from an estim-core [`MeasurementModel`] at the nominal
    /// state `x` with context `ctx`: `H = model.jacobian(x, ctx)`, `R = model.noise(x, ctx)`.
    ///
    /// # Errors
    /// [`ObservabilityError::Model`] when the model fails; those of
    /// [`observe`](Self::observe) (a model of another state dimension gives
    /// `Dimension`).
    pub fn observe_with<H, const N: usize, const M: usize>(
        &mut self,
        model: &H,
        x: &H::State,
        ctx: &H::Context,
    ) -> Result<(), ObservabilityError>
    where
        H: MeasurementModel<T, N, M>,
    {
        let h = model.jacobian(x, ctx)?;
        let r = model.noise(x, ctx)?;
        self.observe(&h, &r)
    }

    /// Record a transition from an estim-core [`ProcessModel`] at the nominal state `x`
    /// with input `u` over `dt` (`Φ` and `Q_d` from `model.discretise`, Φ by central
    /// differences when the model has no analytic one),
    /// and return the propagated nominal state `model.propagate(x, u, dt)`, the
    /// linearisation point of the next epoch.
    ///
    /// # Errors
    /// [`ObservabilityError::Model`] when the model fails; those of
    /// [`propagate`](Self::propagate).
    pub fn propagate_with<P, const N: usize>(
        &mut self,
        model: &P,
        x: &P::State,
        u: &P::Input,
        dt: T,
    ) -> Result<P::State, ObservabilityError>
    where
        P: ProcessModel<T, N>,
    {
        let step = model.discretise(x, u, dt)?;
        let q_d = step.noise;
        let phi = match step.transition {
            Some(phi) => phi,
            None => crate::jacobian::numerical_transition(model, x, u, dt, crate::jacobian::default_step())?,
        };
        let next = model.propagate(x, u, dt)?;
        self.propagate(&phi, &q_d)?;
        Ok(next)
    }

    /// The sub-trajectory of the epochs in `epochs` (half-open): the measurements at
    /// those epochs and the transitions between them. Its epoch 0 is `epochs.start`, so
    /// its analysis is of the state there.
    ///
    /// # Errors
    /// [`ObservabilityError::InvalidArgument`] for an empty range or one past the last
    /// epoch.
    pub fn window(&self, epochs: Range<usize>) -> Result<Self, ObservabilityError> {
        if epochs.start >= epochs.end || epochs.end > self.epochs {
            return Err(ObservabilityError::InvalidArgument(format!(
                "window {}..{} outside the {} recorded epochs",
                epochs.start, epochs.end, self.epochs
            )));
        }
        let mut out = Self {
            names: self.names.clone(),
            events: Vec::new(),
            epochs: 1,
            rows: 0,
        };
        let mut epoch = 0;
        for event in &self.events {
            match event {
                Event::Measurement { h, .. } => {
                    if epochs.contains(&epoch) {
                        out.rows += h.nrows();
                        out.events.push(event.clone());
                    }
                }
                Event::Transition { .. } => {
                    if epoch >= epochs.start && epoch + 1 < epochs.end {
                        out.epochs += 1;
                        out.events.push(event.clone());
                    }
                    epoch += 1;
                }
            }
        }
        Ok(out)
    }

    /// Visit every measurement with the transition product `Φ_{k,0}` of its epoch.
    fn for_each_measurement(
        &self,
        mut visit: impl FnMut(&DMatrix<T>, &DMatrix<T>, &DMatrix<T>, &DMatrix<T>),
    ) {
        let n = self.dimension();
        let mut cumulative = DMatrix::<T>::identity(n, n);
        let mut scratch = DMatrix::<T>::zeros(n, n);
        let last_measurement = self
            .events
            .iter()
            .rposition(|e| matches!(e, Event::Measurement { .. }));
        for (i, event) in self.events.iter().enumerate() {
            if last_measurement.is_none_or(|last| i > last) {
                break; // transitions after the last measurement change nothing
            }
            match event {
                Event::Measurement { h, r, whitened } => visit(h, r, whitened, &cumulative),
                Event::Transition { phi, .. } => {
                    scratch.gemm(T::one(), phi, &cumulative, T::zero());
                    core::mem::swap(&mut scratch, &mut cumulative);
                }
            }
        }
    }

    fn stacked(&self, whiten: bool) -> DMatrix<T> {
        let mut o = DMatrix::<T>::zeros(self.rows, self.dimension());
        let mut row = 0;
        self.for_each_measurement(|h, _, whitened, cumulative| {
            let block = if whiten { whitened } else { h };
            let m = block.nrows();
            o.rows_mut(row, m).gemm(T::one(), block, cumulative, T::zero());
            row += m;
        });
        o
    }

    /// The stacked observability matrix `O = [H_0; H_1 Φ_{1,0}; …]` (`Σ M_k × N`), block
    /// rows in recording order.
    ///
    /// # Errors
    /// [`ObservabilityError::NonFinite`] when the transition products overflow.
    pub fn observability_matrix(&self) -> Result<DMatrix<T>, ObservabilityError> {
        let o = self.stacked(false);
        check_finite(&o, "observability matrix")?;
        Ok(o)
    }

    /// The whitened stacked matrix `Õ`, block rows `L_k⁻¹ H_k Φ_{k,0}` with
    /// `R_k = L_k L_kᵀ`: every row in units of its measurement noise.
    ///
    /// # Errors
    /// [`ObservabilityError::NonFinite`] when the transition products overflow.
    pub fn whitened_observability_matrix(&self) -> Result<DMatrix<T>, ObservabilityError> {
        let o = self.stacked(true);
        check_finite(&o, "observability matrix")?;
        Ok(o)
    }

    /// Rank analysis of the (by default whitened) stacked matrix: singular values,
    /// numerical rank and the named unobservable directions (module documentation).
    ///
    /// # Errors
    /// [`ObservabilityError::InvalidArgument`] for a negative or non-finite tolerance or
    /// a non-positive scale, `Dimension` for a scale of the wrong length, `NonFinite`
    /// when the transition products overflow, `NoConvergence` if the SVD fails.
    pub fn analyse(
        &self,
        options: &ObservabilityOptions<T>,
    ) -> Result<ObservabilityReport<T>, ObservabilityError> {
        let n = self.dimension();
        let scale = match &options.state_scale {
            Some(s) => {
                if s.len() != n {
                    return Err(ObservabilityError::Dimension {
                        what: "state scale",
                        expected: n,
                        got: s.len(),
                    });
                }
                if !s.iter().all(|v| v.is_finite() && *v > T::zero()) {
                    return Err(ObservabilityError::InvalidArgument(
                        "state scale factors must be finite and > 0".into(),
                    ));
                }
                s.clone()
            }
            None => DVector::repeat(n, T::one()),
        };
        let rows = self.rows;
        let relative_tolerance = match options.relative_tolerance {
            Some(t) if t.is_finite() && t >= T::zero() => t,
            Some(_) => {
                return Err(ObservabilityError::InvalidArgument(
                    "the relative tolerance must be finite and ≥ 0".into(),
                ))
            }
            None => nalgebra::convert::<f64, T>(rows.max(n) as f64) * T::default_epsilon(),
        };

        let mut o = self.stacked(options.whiten);
        for (j, s) in scale.iter().enumerate() {
            o.column_mut(j).scale_mut(*s);
        }
        check_finite(&o, "observability matrix")?;
        // An N×N factor with the singular values and right singular vectors of O.
        let factor = if rows > n {
            QR::new(o).unpack_r()
        } else {
            let mut square = DMatrix::<T>::zeros(n, n);
            square.rows_mut(0, rows).copy_from(&o);
            square
        };
        let svd = SVD::try_new(
            factor.clone(),
            false,
            true,
            T::default_epsilon() * nalgebra::convert::<f64, T>(5.0),
            max_iterations(n),
        )
        .ok_or(ObservabilityError::NoConvergence(
            "SVD of the observability matrix",
        ))?;
        let v_t = svd.v_t.ok_or(ObservabilityError::NoConvergence(
            "SVD of the observability matrix",
        ))?;
        let singular_values = svd.singular_values;
        let sigma_max = singular_values.iter().fold(T::zero(), |a, b| a.max(*b));
        let tolerance = relative_tolerance * sigma_max;
        let rank = if sigma_max > T::zero() {
            singular_values.iter().filter(|s| **s > tolerance).count()
        } else {
            0
        };
        let right_singular_vectors = v_t.transpose();
        let null_space = right_singular_vectors.columns(rank, n - rank).into_owned();
        let unobservable_fraction = DVector::from_iterator(n, null_space.row_iter().map(|r| r.norm()));
        let unobservable_directions = echelon_basis(&null_space)
            .into_iter()
            .map(|(pivot, vector)| {
                let residual = (&factor * &vector).norm();
                NamedDirection::new(&self.names, pivot, vector, residual)
            })
            .collect();
        Ok(ObservabilityReport {
            singular_values,
            rank,
            relative_tolerance,
            tolerance,
            right_singular_vectors,
            unobservable_directions,
            unobservable_fraction,
            null_space,
            scale,
            names: self.names.clone(),
        })
    }

    /// The information Gramian `W = Σ_k Φ_{k,0}ᵀ H_kᵀ R_k⁻¹ H_k Φ_{k,0}` (N×N) and its
    /// eigen-decomposition. Its eigenvalues are the squared singular values of the
    /// whitened stacked matrix; use [`analyse`](Self::analyse) for the rank, which
    /// works on `Õ` and keeps twice the digits.
    ///
    /// # Errors
    /// `NonFinite` when the transition products overflow, `NoConvergence` if the
    /// eigen-decomposition fails.
    pub fn information_gramian(&self) -> Result<InformationGramian<T>, ObservabilityError> {
        let n = self.dimension();
        let mut w = DMatrix::<T>::zeros(n, n);
        let mut block = DMatrix::<T>::zeros(0, n);
        self.for_each_measurement(|_, _, whitened, cumulative| {
            block.resize_mut(whitened.nrows(), n, T::zero());
            block.gemm(T::one(), whitened, cumulative, T::zero());
            w.gemm_tr(T::one(), &block, &block, T::one());
        });
        let w = symmetrize(&w);
        check_finite(&w, "information Gramian")?;
        let eig = SymmetricEigen::try_new(w.clone(), T::default_epsilon(), max_iterations(n)).ok_or(
            ObservabilityError::NoConvergence("eigen-decomposition of the Gramian"),
        )?;
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|a, b| {
            eig.eigenvalues[*b]
                .partial_cmp(&eig.eigenvalues[*a])
                .unwrap_or(Ordering::Equal)
        });
        let eigenvalues = DVector::from_iterator(n, order.iter().map(|i| eig.eigenvalues[*i]));
        let mut eigenvectors = DMatrix::<T>::zeros(n, n);
        for (dst, src) in order.iter().enumerate() {
            eigenvectors.set_column(dst, &eig.eigenvectors.column(*src));
        }
        Ok(InformationGramian {
            matrix: w,
            eigenvalues,
            eigenvectors,
        })
    }

    /// Per-state degree of observability from the covariance recursion over the
    /// trajectory, starting from the prior `p0` (N×N, symmetric positive definite) at
    /// epoch 0 (module documentation: `initial` = smoothed/prior variance of `x_0`,
    /// `terminal` = filtered/measurement-free variance at the last epoch).
    ///
    /// # Errors
    /// `Dimension`, `NonFinite`, `NotSymmetric` or `NotPositiveDefinite` ("P_0") for a
    /// bad prior; `NotPositiveDefinite` ("innovation covariance S") or `NonFinite` if
    /// the recursion breaks down.
    pub fn degree_of_observability<R1, C1, S1>(
        &self,
        p0: &Matrix<T, R1, C1, S1>,
    ) -> Result<DegreeOfObservability<T>, ObservabilityError>
    where
        R1: Dim,
        C1: Dim,
        S1: RawStorage<T, R1, C1>,
    {
        let n = self.dimension();
        let p0 = to_dynamic(p0);
        check_shape(&p0, n, n, "P_0 rows", "P_0 columns")?;
        let p0 = symmetric_part(&p0, "P_0")?;
        if Cholesky::new(p0.clone()).is_none() {
            return Err(ObservabilityError::NotPositiveDefinite("P_0"));
        }
        // Augmented covariance of [x_k; x_0]; x_0 is a constant of the recursion.
        let mut p = DMatrix::<T>::zeros(2 * n, 2 * n);
        for (r0, c0) in [(0, 0), (0, n), (n, 0), (n, n)] {
            p.view_mut((r0, c0), (n, n)).copy_from(&p0);
        }
        let mut prior_only = p0.clone();
        for event in &self.events {
            match event {
                Event::Measurement { h, r, .. } => {
                    // Joseph form P ← A P Aᵀ + K R Kᵀ with A = I − K H_a, H_a = [H 0],
                    // evaluated through the rank-m structure of A − I:
                    // A P = P − K (P H_aᵀ)ᵀ, (A P) Aᵀ = X − (X H_aᵀ) Kᵀ.
                    let ph = p.columns(0, n) * h.transpose();
                    let s = symmetrize(&(h * ph.rows(0, n) + r));
                    let chol = Cholesky::new(s)
                        .ok_or(ObservabilityError::NotPositiveDefinite("innovation covariance S"))?;
                    let k = chol.solve(&ph.transpose()).transpose();
                    let x = &p - &k * ph.transpose();
                    let xh = x.columns(0, n) * h.transpose();
                    p = symmetrize(&(x - xh * k.transpose() + &k * r * k.transpose()));
                }
                Event::Transition { phi, q_d } => {
                    let p_kk = p.view((0, 0), (n, n)).into_owned();
                    let p_k0 = p.view((0, n), (n, n)).into_owned();
                    let p_kk = symmetrize(&(phi * p_kk * phi.transpose() + q_d));
                    let p_k0 = phi * p_k0;
                    p.view_mut((0, 0), (n, n)).copy_from(&p_kk);
                    p.view_mut((0, n), (n, n)).copy_from(&p_k0);
                    p.view_mut((n, 0), (n, n)).copy_from(&p_k0.transpose());
                    prior_only = symmetrize(&(phi * &prior_only * phi.transpose() + q_d));
                }
            }
            check_finite(&p, "covariance recursion")?;
            check_finite(&prior_only, "covariance recursion")?;
        }
        let terminal_posterior = p.view((0, 0), (n, n)).into_owned();
        let initial_posterior = p.view((n, n), (n, n)).into_owned();
        let ratio = |post: T, prior: T| {
            if prior > T::zero() {
                (post / prior).max(T::zero()).min(T::one())
            } else {
                T::one()
            }
        };
        let initial = DVector::from_iterator(n, (0..n).map(|i| ratio(initial_posterior[(i, i)], p0[(i, i)])));
        let terminal = DVector::from_iterator(
            n,
            (0..n).map(|i| ratio(terminal_posterior[(i, i)], prior_only[(i, i)])),
        );
        Ok(DegreeOfObservability {
            initial,
            terminal,
            initial_posterior,
            terminal_posterior,
            terminal_prior: prior_only,
            names: self.names.clone(),
        })
    }
}

/// The reduced row-echelon basis of the subspace spanned by the orthonormal columns of
/// `basis` (N×k), by Gauss–Jordan elimination with complete pivoting on `basisᵀ`:
/// `(pivot state, unit vector)` pairs, ordered by pivot, each vector with positive
/// weight at its pivot and zero weight at every other direction's pivot.
fn echelon_basis<T: RealField + Copy>(basis: &DMatrix<T>) -> Vec<(usize, DVector<T>)> {
    let (n, k) = basis.shape();
    let mut b = basis.transpose();
    let mut used = vec![false; n];
    let mut pivots = Vec::with_capacity(k);
    for r in 0..k {
        let mut best: Option<(usize, usize, T)> = None;
        for i in r..k {
            for (j, taken) in used.iter().enumerate() {
                let v = b[(i, j)].abs();
                if !taken && best.is_none_or(|(_, _, m)| v > m) {
                    best = Some((i, j, v));
                }
            }
        }
        let Some((i, j, magnitude)) = best else { break };
        if magnitude <= T::zero() {
            break; // cannot happen for an orthonormal basis
        }
        b.swap_rows(r, i);
        let scaled = b.row(r) / b[(r, j)];
        b.set_row(r, &scaled);
        for other in 0..k {
            let f = b[(other, j)];
            if other != r && f != T::zero() {
                let updated = b.row(other) - scaled.clone() * f;
                b.set_row(other, &updated);
            }
        }
        used[j] = true;
        pivots.push(j);
    }
    let mut out: Vec<(usize, DVector<T>)> = pivots
        .iter()
        .enumerate()
        .map(|(r, &j)| {
            let v = b.row(r).transpose();
            let norm = v.norm();
            (j, v / norm)
        })
        .collect();
    out.sort_by_key(|(j, _)| *j);
    out
}

/// Options of [`LinearisedTrajectory::analyse`].
#[derive(Debug, Clone, PartialEq)]
pub struct ObservabilityOptions<T: RealField + Copy> {
    /// Relative rank tolerance τ: singular values `≤ τ σ_max` count as zero. `None`:
    /// `max(rows, N) · ε`.
    pub relative_tolerance: Option<T>,
    /// Scale factors `s` (N, finite, > 0): analyse `O diag(s)`, i.e. the state in units
    /// of `s` (e.g. the prior standard deviations). `None`: unit scale.
    pub state_scale: Option<DVector<T>>,
    /// Whiten the rows by `R_k^{−½}` (default true).
    pub whiten: bool,
}

impl<T: RealField + Copy> Default for ObservabilityOptions<T> {
    fn default() -> Self {
        Self {
            relative_tolerance: None,
            state_scale: None,
            whiten: true,
        }
    }
}

impl<T: RealField + Copy> ObservabilityOptions<T> {
    /// Default options with the state scaled by `scale` (e.g. prior standard deviations).
    pub fn scaled(scale: DVector<T>) -> Self {
        Self {
            state_scale: Some(scale),
            ..Self::default()
        }
    }
}

/// One state's weight in a direction.
#[derive(Debug, Clone, PartialEq)]
pub struct StateWeight<T> {
    /// Index of the state component.
    pub index: usize,
    /// Its name.
    pub name: String,
    /// Its weight (component of the unit direction, in the analysis' scaled units).
    pub weight: T,
}

/// An unobservable direction of the initial state, named by state.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedDirection<T: RealField + Copy> {
    /// The unit direction in the analysis coordinates (`x ./ scale`).
    pub vector: DVector<T>,
    /// The pivot state: positive weight here, zero in every other direction of the basis.
    pub pivot: usize,
    /// Every state with its weight, largest |weight| first.
    pub components: Vec<StateWeight<T>>,
    /// `‖Õ v‖` (whitened, scaled): how far from exactly unobservable, at most about
    /// the rank threshold.
    pub residual: T,
}

impl<T: RealField + Copy> NamedDirection<T> {
    fn new(names: &[String], pivot: usize, vector: DVector<T>, residual: T) -> Self {
        let mut components: Vec<StateWeight<T>> = names
            .iter()
            .zip(vector.iter())
            .enumerate()
            .map(|(index, (name, w))| StateWeight {
                index,
                name: name.clone(),
                weight: *w,
            })
            .collect();
        components.sort_by(|a, b| {
            b.weight
                .abs()
                .partial_cmp(&a.weight.abs())
                .unwrap_or(Ordering::Equal)
                .then(a.index.cmp(&b.index))
        });
        Self {
            vector,
            pivot,
            components,
            residual,
        }
    }

    /// The pivot state's name.
    pub fn pivot_name(&self) -> &str {
        self.components
            .iter()
            .find(|c| c.index == self.pivot)
            .map_or("", |c| c.name.as_str())
    }

    /// The states with `|weight| ≥ min_abs_weight`, largest first.
    pub fn dominant(&self, min_abs_weight: T) -> impl Iterator<Item = &StateWeight<T>> {
        self.components
            .iter()
            .filter(move |c| c.weight.abs() >= min_abs_weight)
    }

    /// The weight of the named state (0 for an unknown name).
    pub fn weight_of(&self, name: &str) -> T {
        self.components
            .iter()
            .find(|c| c.name == name)
            .map_or(T::zero(), |c| c.weight)
    }
}

impl<T: RealField + Copy + fmt::Display> fmt::Display for NamedDirection<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let threshold = nalgebra::convert::<f64, T>(0.01);
        let mut first = true;
        for c in self.dominant(threshold) {
            if !first {
                write!(f, " ")?;
            }
            first = false;
            write!(f, "{}({:+.3})", c.name, c.weight)?;
        }
        Ok(())
    }
}

/// The result of [`LinearisedTrajectory::analyse`].
#[derive(Debug, Clone, PartialEq)]
pub struct ObservabilityReport<T: RealField + Copy> {
    /// The N singular values of the (whitened, scaled) stacked matrix, descending
    /// (zeros beyond the row count).
    pub singular_values: DVector<T>,
    /// The numerical rank: singular values above `tolerance`.
    pub rank: usize,
    /// The relative tolerance τ used.
    pub relative_tolerance: T,
    /// The absolute threshold `τ σ_max`.
    pub tolerance: T,
    /// The right singular vectors as columns (N×N), in the order of `singular_values`.
    pub right_singular_vectors: DMatrix<T>,
    /// A readable basis of the unobservable subspace (module documentation), ordered
    /// by pivot state.
    pub unobservable_directions: Vec<NamedDirection<T>>,
    /// Per state, `‖P_null e_i‖ ∈ [0, 1]`: 0 observable, 1 entirely unobservable.
    pub unobservable_fraction: DVector<T>,
    null_space: DMatrix<T>,
    scale: DVector<T>,
    names: Vec<String>,
}

impl<T: RealField + Copy> ObservabilityReport<T> {
    /// The state dimension N.
    pub fn dimension(&self) -> usize {
        self.names.len()
    }

    /// Dimension of the unobservable subspace, N − rank.
    pub fn nullity(&self) -> usize {
        self.dimension() - self.rank
    }

    /// Whether the rank is full.
    pub fn is_fully_observable(&self) -> bool {
        self.rank == self.dimension()
    }

    /// The state component names.
    pub fn state_names(&self) -> &[String] {
        &self.names
    }

    /// The scale the analysis used (ones if none).
    pub fn state_scale(&self) -> &DVector<T> {
        &self.scale
    }

    /// An orthonormal basis of the unobservable subspace (N × nullity; the right
    /// singular vectors of the zero singular values), in the analysis coordinates.
    pub fn null_space(&self) -> &DMatrix<T> {
        &self.null_space
    }

    /// The unobservable fraction of the named state (`None` for an unknown name).
    pub fn unobservable_fraction_of(&self, name: &str) -> Option<T> {
        let i = self.names.iter().position(|n| n == name)?;
        self.unobservable_fraction.get(i).copied()
    }

    /// The direction whose pivot is the named state, if any.
    pub fn direction_with_pivot(&self, name: &str) -> Option<&NamedDirection<T>> {
        let i = self.names.iter().position(|n| n == name)?;
        self.unobservable_directions.iter().find(|d| d.pivot == i)
    }

    /// How far a state-space direction `δx` (original units, not scaled) is from the
    /// unobservable subspace: `‖ξ − P_null ξ‖ / ‖ξ‖` with `ξ = δx ./ scale`; 0 when `δx`
    /// is unobservable, 1 when it is orthogonal to every unobservable direction.
    ///
    /// # Errors
    /// `Dimension` for a vector of the wrong length, `NonFinite`, and
    /// `InvalidArgument` for the zero vector.
    pub fn unobservable_residual(&self, direction: &DVector<T>) -> Result<T, ObservabilityError> {
        if direction.len() != self.dimension() {
            return Err(ObservabilityError::Dimension {
                what: "direction",
                expected: self.dimension(),
                got: direction.len(),
            });
        }
        if !direction.iter().all(|v| v.is_finite()) {
            return Err(ObservabilityError::NonFinite("direction"));
        }
        let xi = direction.component_div(&self.scale);
        let norm = xi.norm();
        if norm <= T::zero() {
            return Err(ObservabilityError::InvalidArgument("the zero direction".into()));
        }
        let projected = &self.null_space * (self.null_space.transpose() * &xi);
        Ok((xi - projected).norm() / norm)
    }
}

impl<T: RealField + Copy + fmt::Display + fmt::LowerExp> fmt::Display for ObservabilityReport<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "rank {} of {} (threshold {:.3e} = {:.1e} × σ_max)",
            self.rank,
            self.dimension(),
            self.tolerance,
            self.relative_tolerance
        )?;
        write!(f, "singular values:")?;
        for s in self.singular_values.iter() {
            write!(f, " {s:.3e}")?;
        }
        writeln!(f)?;
        for d in &self.unobservable_directions {
            writeln!(f, "unobservable: {d}")?;
        }
        write!(f, "unobservable fraction:")?;
        for (name, v) in self.names.iter().zip(self.unobservable_fraction.iter()) {
            write!(f, " {name} {v:.3}")?;
        }
        Ok(())
    }
}

/// The information Gramian and its eigen-decomposition
/// ([`LinearisedTrajectory::information_gramian`]).
#[derive(Debug, Clone, PartialEq)]
pub struct InformationGramian<T: RealField + Copy> {
    /// `W = Σ Φ_{k,0}ᵀ H_kᵀ R_k⁻¹ H_k Φ_{k,0}` (N×N, symmetric PSD).
    pub matrix: DMatrix<T>,
    /// Its eigenvalues, descending.
    pub eigenvalues: DVector<T>,
    /// The matching unit eigenvectors, as columns.
    pub eigenvectors: DMatrix<T>,
}

/// Per-state degree of observability ([`LinearisedTrajectory::degree_of_observability`]).
#[derive(Debug, Clone, PartialEq)]
pub struct DegreeOfObservability<T: RealField + Copy> {
    /// `[P_{0|K}]_ii / [P_0]_ii` per state, in `[0, 1]`: 0 fully observed, 1 not at all.
    pub initial: DVector<T>,
    /// `[P_{K|K}]_ii / [P_K^−]_ii` per state at the last epoch, in `[0, 1]`.
    pub terminal: DVector<T>,
    /// The smoothed covariance of the initial state given the whole window.
    pub initial_posterior: DMatrix<T>,
    /// The filtered covariance at the last epoch.
    pub terminal_posterior: DMatrix<T>,
    /// The covariance at the last epoch without any measurement.
    pub terminal_prior: DMatrix<T>,
    names: Vec<String>,
}

impl<T: RealField + Copy> DegreeOfObservability<T> {
    /// The state component names.
    pub fn state_names(&self) -> &[String] {
        &self.names
    }

    /// The initial-state ratio of the named state.
    pub fn initial_of(&self, name: &str) -> Option<T> {
        let i = self.names.iter().position(|n| n == name)?;
        self.initial.get(i).copied()
    }

    /// The last-epoch ratio of the named state.
    pub fn terminal_of(&self, name: &str) -> Option<T> {
        let i = self.names.iter().position(|n| n == name)?;
        self.terminal.get(i).copied()
    }
}

impl<T: RealField + Copy + fmt::Display> fmt::Display for DegreeOfObservability<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "state      initial  terminal")?;
        for ((name, a), b) in self
            .names
            .iter()
            .zip(self.initial.iter())
            .zip(self.terminal.iter())
        {
            writeln!(f, "{name:<10} {a:>7.4}  {b:>7.4}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Matrix3, RowVector3};

    #[test]
    fn echelon_basis_recovers_disjoint_directions() {
        // span{e0, (e2 + 2 e3)/√5} given as a rotated orthonormal basis.
        let a = DVector::from_vec(vec![1.0, 0.0, 0.0, 0.0]);
        let b = DVector::from_vec(vec![0.0, 0.0, 1.0, 2.0]) / 5f64.sqrt();
        let (c, s) = (0.6, 0.8);
        let basis = DMatrix::from_columns(&[&a * c + &b * s, &a * (-s) + &b * c]);
        let out = echelon_basis(&basis);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].0, 0);
        assert!((&out[0].1 - &a).norm() < 1e-12);
        assert_eq!(out[1].0, 3); // the larger entry of (1, 2)/√5
        assert!((&out[1].1 - &b).norm() < 1e-12);
    }

    #[test]
    fn runs_in_f32() {
        let mut t = LinearisedTrajectory::<f32>::new(["p", "v"]).unwrap();
        for _ in 0..10 {
            t.observe(
                &nalgebra::RowVector2::new(0.0f32, 1.0),
                &nalgebra::Matrix1::new(0.01f32),
            )
            .unwrap();
            t.propagate(&Matrix2::new(1.0f32, 0.1, 0.0, 1.0), &Matrix2::zeros())
                .unwrap();
        }
        let report = t.analyse(&ObservabilityOptions::default()).unwrap();
        assert_eq!(report.rank, 1);
        assert_eq!(report.unobservable_directions[0].pivot_name(), "p");
        let dof = t.degree_of_observability(&Matrix2::identity()).unwrap();
        assert!((dof.initial[0] - 1.0).abs() < 1e-5 && dof.initial[1] < 0.01);
    }

    #[test]
    fn window_keeps_the_epochs_asked_for() {
        let mut t = LinearisedTrajectory::<f64>::with_dimension(3).unwrap();
        let phi = Matrix3::identity() * 2.0;
        for k in 0..4 {
            t.observe(
                &RowVector3::new(k as f64 + 1.0, 0.0, 0.0),
                &nalgebra::Matrix1::new(1.0),
            )
            .unwrap();
            t.propagate(&phi, &Matrix3::zeros()).unwrap();
        }
        assert_eq!(t.epochs(), 5);
        let w = t.window(1..3).unwrap();
        assert_eq!(w.epochs(), 2);
        assert_eq!(w.measurement_rows(), 2);
        let o = w.observability_matrix().unwrap();
        assert_eq!(o[(0, 0)], 2.0);
        assert_eq!(o[(1, 0)], 3.0 * 2.0);
        assert!(t.window(2..2).is_err());
        assert!(t.window(0..6).is_err());
    }

    #[test]
    fn refuses_bad_input_and_stays_unchanged() {
        let mut t = LinearisedTrajectory::<f64>::new(["a", "b"]).unwrap();
        let before = t.clone();
        assert!(matches!(
            t.observe(&RowVector3::new(1.0, 0.0, 0.0), &nalgebra::Matrix1::new(1.0)),
            Err(ObservabilityError::Dimension { .. })
        ));
        assert!(matches!(
            t.observe(
                &nalgebra::RowVector2::new(1.0, 0.0),
                &nalgebra::Matrix1::new(-1.0)
            ),
            Err(ObservabilityError::NotPositiveDefinite("R"))
        ));
        assert!(matches!(
            t.propagate(&Matrix2::new(1.0, f64::NAN, 0.0, 1.0), &Matrix2::zeros()),
            Err(ObservabilityError::NonFinite("Φ"))
        ));
        assert!(matches!(
            t.propagate(&Matrix2::identity(), &Matrix2::new(1.0, 0.0, 0.5, 1.0)),
            Err(ObservabilityError::NotSymmetric("Q"))
        ));
        assert!(matches!(
            t.propagate(&Matrix2::identity(), &Matrix2::new(1.0, 2.0, 2.0, 1.0)),
            Err(ObservabilityError::NotPositiveSemidefinite("Q"))
        ));
        assert_eq!(t, before);
        assert!(LinearisedTrajectory::<f64>::with_dimension(0).is_err());
    }
}
