//! The one update path shared by every engine: a measurement **source** (a fixed-size
//! model with its value and context, or a run-time-dimension measurement) linearised at
//! a state, and the products with H that its declared structure makes cheap.

use nalgebra::allocator::Allocator;
use nalgebra::{Cholesky, Const, DefaultAllocator, Dim, Dyn, OMatrix, OVector, RealField, SVector};

use crate::dynamic::DynMeasurement;
use crate::error::{FilterError, ModelError};
use crate::estimator::check_noise;
use crate::model::{MeasurementModel, Structure};

/// Where H's non-zeros are (see [`Structure`]).
pub(crate) enum Layout<'a> {
    Dense,
    Selection(&'a [usize]),
    Columns { start: usize, width: usize },
}

/// Linear maps with H, at the cost its layout allows.
pub(crate) struct HOp<'a, T: RealField + Copy, D: Dim, const N: usize>
where
    DefaultAllocator: Allocator<D, Const<N>>,
{
    pub h: Option<&'a OMatrix<T, D, Const<N>>>,
    pub layout: Layout<'a>,
    pub d: D,
}

impl<T: RealField + Copy, D: Dim, const N: usize> HOp<'_, T, D, N>
where
    DefaultAllocator: Allocator<D, Const<N>> + Allocator<D> + Allocator<D, D> + Allocator<Const<N>, D>,
{
    /// `A Hᵀ` for an R×N matrix A.
    pub fn mul_ht<R: Dim>(&self, a: &OMatrix<T, R, Const<N>>) -> OMatrix<T, R, D>
    where
        DefaultAllocator: Allocator<R, Const<N>> + Allocator<R, D>,
    {
        let (r, _) = a.shape_generic();
        match (&self.layout, self.h) {
            // The selected columns, copied whole (contiguous in column-major storage).
            (Layout::Selection(cols), _) => {
                let mut out = OMatrix::zeros_generic(r, self.d);
                for (j, &c) in cols.iter().enumerate().take(self.d.value()) {
                    out.column_mut(j).copy_from(&a.column(c));
                }
                out
            }
            // Σ over the block's columns only, written out (a transposed view of H would
            // be an owned, heap-allocated matrix: its row count is the run-time width):
            // column j is the combination of A's columns k with H[j, k], each a
            // contiguous run, summed in the order of k.
            (Layout::Columns { start, width }, Some(h)) => {
                let rows = r.value();
                let mut out = OMatrix::zeros_generic(r, self.d);
                let src = a.as_slice();
                for (j, col) in out.as_mut_slice().chunks_exact_mut(rows.max(1)).enumerate() {
                    for k in *start..*start + *width {
                        let hjk = h[(j, k)];
                        for (o, &v) in col.iter_mut().zip(&src[k * rows..(k + 1) * rows]) {
                            *o += v * hjk;
                        }
                    }
                }
                out
            }
            (_, Some(h)) => a * h.transpose(),
            (_, None) => OMatrix::zeros_generic(r, self.d),
        }
    }

    /// `H v`.
    pub fn mul_vec(&self, v: &SVector<T, N>) -> OVector<T, D> {
        match (&self.layout, self.h) {
            (Layout::Selection(cols), _) => OVector::from_fn_generic(self.d, Const::<1>, |i, _| v[cols[i]]),
            (_, Some(h)) => h * v,
            (_, None) => OVector::zeros_generic(self.d, Const::<1>),
        }
    }
}

/// A measurement ready for an engine.
pub(crate) trait Source<T: RealField + Copy, S, const N: usize>
where
    DefaultAllocator: Allocator<Self::D> + Allocator<Self::D, Self::D> + Allocator<Self::D, Const<N>>,
{
    type D: Dim;
    /// What the UKF keeps from the reference point (the predicted measurement).
    type Reference;

    fn dim(&self) -> Self::D;
    fn layout(&self) -> Layout<'_>;
    fn finite(&self) -> bool;
    /// ν = z ⊟ h(x).
    fn residual(&self, x: &S) -> Result<OVector<T, Self::D>, FilterError>;
    /// H at x (never called for a selection layout).
    fn jacobian(&self, x: &S) -> Result<OMatrix<T, Self::D, Const<N>>, FilterError>;
    fn noise(&self, x: &S) -> Result<OMatrix<T, Self::D, Self::D>, FilterError>;
    fn reference(&self, x0: &S) -> Result<Self::Reference, FilterError>;
    /// ν at the reference point.
    fn reference_residual(&self, r: &Self::Reference, x0: &S) -> Result<OVector<T, Self::D>, FilterError>;
    /// h(x) ⊟ h(reference).
    fn deviation(&self, r: &Self::Reference, x0: &S, x: &S) -> Result<OVector<T, Self::D>, FilterError>;
}

/// A fixed-size model with its measurement and context.
pub(crate) struct Fixed<'a, H, Z, C, const M: usize> {
    pub model: &'a H,
    pub z: &'a Z,
    pub ctx: &'a C,
    pub structure: Structure<M>,
}

/// Bind a fixed-size model for an engine; fails when the declared structure points
/// outside the state.
#[allow(clippy::type_complexity)]
pub(crate) fn fixed<'a, T, H, const N: usize, const M: usize>(
    model: &'a H,
    z: &'a H::Measurement,
    ctx: &'a H::Context,
) -> Result<Fixed<'a, H, H::Measurement, H::Context, M>, FilterError>
where
    T: RealField + Copy,
    H: MeasurementModel<T, N, M>,
{
    {
        let structure = model.structure();
        let bad = match &structure {
            Structure::Dense => None,
            Structure::Selection(cols) => cols.iter().copied().find(|&c| c >= N),
            Structure::Columns { start, width } => (start + width > N).then_some(start + width),
        };
        if let Some(got) = bad {
            return Err(FilterError::Dimension {
                what: "declared H structure (column index)",
                expected: N,
                got,
            });
        }
        Ok(Fixed {
            model,
            z,
            ctx,
            structure,
        })
    }
}

fn finite_vec<T: RealField + Copy, D: Dim>(
    v: OVector<T, D>,
    what: &'static str,
) -> Result<OVector<T, D>, FilterError>
where
    DefaultAllocator: Allocator<D>,
{
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(FilterError::NonFinite(what))
    }
}

impl<T, H, const N: usize, const M: usize> Source<T, H::State, N>
    for Fixed<'_, H, H::Measurement, H::Context, M>
where
    T: RealField + Copy,
    H: MeasurementModel<T, N, M>,
{
    type D = Const<M>;
    type Reference = H::Measurement;

    fn dim(&self) -> Const<M> {
        Const::<M>
    }
    fn layout(&self) -> Layout<'_> {
        match &self.structure {
            Structure::Dense => Layout::Dense,
            Structure::Selection(cols) => Layout::Selection(cols),
            Structure::Columns { start, width } => Layout::Columns {
                start: *start,
                width: *width,
            },
        }
    }
    fn finite(&self) -> bool {
        use crate::manifold::Manifold;
        self.z.is_finite()
    }
    fn residual(&self, x: &H::State) -> Result<OVector<T, Const<M>>, FilterError> {
        let z_pred = self.model.predict(x, self.ctx)?;
        finite_vec(self.model.innovation(self.z, &z_pred), "innovation")
    }
    fn jacobian(&self, x: &H::State) -> Result<OMatrix<T, Const<M>, Const<N>>, FilterError> {
        let h = self.model.jacobian(x, self.ctx)?;
        if !crate::linalg::all_finite(&h) {
            return Err(FilterError::NonFinite("H"));
        }
        Ok(h)
    }
    fn noise(&self, x: &H::State) -> Result<OMatrix<T, Const<M>, Const<M>>, FilterError> {
        let r = self.model.noise(x, self.ctx)?;
        check_noise(&r, "R")?;
        Ok(r)
    }
    fn reference(&self, x0: &H::State) -> Result<H::Measurement, FilterError> {
        Ok(self.model.predict(x0, self.ctx)?)
    }
    fn reference_residual(
        &self,
        r: &H::Measurement,
        _: &H::State,
    ) -> Result<OVector<T, Const<M>>, FilterError> {
        finite_vec(self.model.innovation(self.z, r), "innovation")
    }
    fn deviation(
        &self,
        r: &H::Measurement,
        _: &H::State,
        x: &H::State,
    ) -> Result<OVector<T, Const<M>>, FilterError> {
        let zx = self.model.predict(x, self.ctx)?;
        finite_vec(self.model.innovation(&zx, r), "innovation")
    }
}

/// A run-time-dimension measurement.
pub(crate) struct Runtime<'a, D: ?Sized> {
    pub m: &'a D,
    pub dim: usize,
    pub selection: Option<Vec<usize>>,
}

impl<'a, D: ?Sized> Runtime<'a, D> {
    pub fn new<T: RealField + Copy, const N: usize>(m: &'a D) -> Result<Self, FilterError>
    where
        D: DynMeasurement<T, N>,
    {
        let dim = m.dim();
        if dim == 0 {
            return Err(FilterError::Dimension {
                what: "measurement (run-time dimension)",
                expected: 1,
                got: 0,
            });
        }
        let selection = m.selection();
        if let Some(cols) = &selection {
            if cols.len() != dim || cols.iter().any(|&c| c >= N) {
                return Err(FilterError::Dimension {
                    what: "measurement selection",
                    expected: dim,
                    got: cols.len(),
                });
            }
        }
        Ok(Self { m, dim, selection })
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), FilterError> {
    if expected == got {
        Ok(())
    } else {
        Err(FilterError::Model(ModelError::Dimension { what, expected, got }))
    }
}

impl<T, S, M, const N: usize> Source<T, S, N> for Runtime<'_, M>
where
    T: RealField + Copy,
    M: DynMeasurement<T, N, State = S> + ?Sized,
{
    type D = Dyn;
    type Reference = ();

    fn dim(&self) -> Dyn {
        Dyn(self.dim)
    }
    fn layout(&self) -> Layout<'_> {
        match &self.selection {
            Some(cols) => Layout::Selection(cols),
            None => Layout::Dense,
        }
    }
    fn finite(&self) -> bool {
        true
    }
    fn residual(&self, x: &S) -> Result<OVector<T, Dyn>, FilterError> {
        let r = self.m.residual(x)?;
        check_len("residual", self.dim, r.len())?;
        finite_vec(r, "innovation")
    }
    fn jacobian(&self, x: &S) -> Result<OMatrix<T, Dyn, Const<N>>, FilterError> {
        let h = self.m.jacobian(x)?;
        if h.shape() != (self.dim, N) {
            return Err(FilterError::Model(ModelError::Dimension {
                what: "H (rows × N)",
                expected: self.dim * N,
                got: h.len(),
            }));
        }
        if !h.iter().all(|v| v.is_finite()) {
            return Err(FilterError::NonFinite("H"));
        }
        Ok(OMatrix::<T, Dyn, Const<N>>::from_column_slice(h.as_slice()))
    }
    fn noise(&self, x: &S) -> Result<OMatrix<T, Dyn, Dyn>, FilterError> {
        let r = self.m.noise(x)?;
        if r.shape() != (self.dim, self.dim) {
            return Err(FilterError::Model(ModelError::Dimension {
                what: "R (rows)",
                expected: self.dim,
                got: r.nrows(),
            }));
        }
        check_noise(&r, "R")?;
        Ok(r)
    }
    fn reference(&self, _: &S) -> Result<(), FilterError> {
        Ok(())
    }
    fn reference_residual(&self, _: &(), x0: &S) -> Result<OVector<T, Dyn>, FilterError> {
        Source::<T, S, N>::residual(self, x0)
    }
    fn deviation(&self, _: &(), x0: &S, x: &S) -> Result<OVector<T, Dyn>, FilterError> {
        let d = self.m.deviation(x, x0)?;
        check_len("deviation", self.dim, d.len())?;
        finite_vec(d, "innovation")
    }
}

/// Cholesky of S with a typed error.
pub(crate) fn cholesky_of<T: RealField + Copy, D: Dim>(
    s: OMatrix<T, D, D>,
    what: &'static str,
) -> Result<Cholesky<T, D>, FilterError>
where
    DefaultAllocator: Allocator<D, D>,
{
    if !s.iter().all(|v| v.is_finite()) {
        return Err(FilterError::NonFinite(what));
    }
    Cholesky::new(s).ok_or(FilterError::Factorisation { what })
}

/// `½ (A + Aᵀ)` for any square dimension.
pub(crate) fn symmetrize_d<T: RealField + Copy, D: Dim>(a: &OMatrix<T, D, D>) -> OMatrix<T, D, D>
where
    DefaultAllocator: Allocator<D, D>,
{
    (a + a.transpose()) * nalgebra::convert::<f64, T>(0.5)
}

/// NIS `νᵀ S⁻¹ ν`, refusing a non-finite value.
pub(crate) fn nis_of<T: RealField + Copy, D: Dim>(
    chol: &Cholesky<T, D>,
    nu: &OVector<T, D>,
) -> Result<T, FilterError>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    let nis = nu.dot(&chol.solve(nu));
    if nis.is_finite() {
        Ok(nis)
    } else {
        Err(FilterError::NonFinite("NIS"))
    }
}
