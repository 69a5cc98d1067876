//! Polynomial value-function bases with exact, sparse Jacobians (SPEC §4).
//!
//! A [`PolynomialBasis`] is a list of scaled monomials
//!
//! ```text
//! Phi_k(eta) = s_k * prod_v eta_v^(p_kv),     k = 1..N,
//! ```
//!
//! given by their exponent vectors `p_k ∈ N^D` and scales `s_k`. Its Jacobian row is
//!
//! ```text
//! dPhi_k/deta_v = s_k * p_kv * eta_v^(p_kv - 1) * prod_{w != v} eta_w^(p_kw),
//! ```
//!
//! which has at most as many non-zeros as the monomial has variables. Each monomial therefore
//! stores its `(variable, exponent)` list, and [`Basis::jacobian`] writes zeros and then only
//! those entries. No division is used, so the Jacobian is exact (to round-off) at `eta_v = 0`.
//!
//! The products the critic needs per evaluation point, `Y = ∇Phi v` ([`Basis::jacobian_mul`])
//! and `∇Phiᵀ W` ([`Basis::jacobian_tr_mul`]), are computed from the same sparse entries
//! without forming the dense `N × D` matrix (for the paper's basis: ≤ 2 non-zeros per row, 44
//! of 184 entries). The entries are evaluated by one routine with one order of operations,
//! so the dense and sparse one-shot routes give the same entries bit for bit; the prepared
//! route ([`Basis::prepare`]) of a basis with at most two entries per row (the paper's,
//! quadratic bases) takes them from a per-point power table in another order of the factors,
//! equal to round-off.
//!
//! Named instances:
//! - [`PolynomialBasis::paper`]: the paper's 23-term basis (N = 23, D = 8) in the SPEC §4 order,
//!   every term multiplied by ½ (so the "2 η_i η_j" terms have scale 1);
//! - [`PolynomialBasis::quadratic_e`]: all `e_i e_j` of the tracking error `e = eta[..4]`
//!   (N = 10), the linearised value exactly;
//! - [`PolynomialBasis::extended`]: the paper's 23 terms and the 12 they lack to represent the
//!   linearised value along the periodic reference (N = 35; why each term is there: its docs);
//! - [`PolynomialBasis::quadratic`]: all `x_i x_j`, `i <= j`, ordered `[x1², x1x2, …, x1xD, x2²,
//!   …]`, scale 1, so that `V = xᵀPx` has the weights `W* = [P11, 2P12, …, 2P1D, P22, …]`
//!   (SPEC §8);
//! - [`PolynomialBasis::quadratic_in`]: the same on a subset of the coordinates (e.g. only the
//!   error part `e = eta[..n]` of the tracking problem).
//!
//! Feature names are 1-based, e.g. `"eta1^2*eta5^2"`, `"eta1*eta3"`, and `"1"` for the constant
//! monomial.

use nalgebra::{DMatrix, DVector, SVector};

use crate::{Basis, Error, Result};

/// One scaled monomial: `scale * prod (eta[var])^exp` over its non-zero exponents.
#[derive(Debug, Clone, PartialEq)]
struct Monomial {
    /// `(variable index (0-based), exponent >= 1)`, in increasing variable order.
    factors: Vec<(usize, u32)>,
    /// Scale `s_k` (finite, non-zero).
    scale: f64,
}

impl Monomial {
    /// Calls `f(v, dPhi_k/deta_v)` for each non-zero Jacobian entry of this monomial, in
    /// increasing variable order. The entries are `(s_k p_v eta_v^(p_v − 1)) · prod_{w ≠ v}
    /// eta_w^(p_w)`, evaluated in exactly this order of operations by every Jacobian routine
    /// (dense and sparse), so they agree bit for bit.
    #[inline]
    fn for_each_partial<const D: usize>(
        &self,
        eta: &SVector<f64, D>,
        mut f: impl FnMut(usize, f64),
    ) {
        match self.factors.as_slice() {
            [] => {}
            &[(v, e)] => {
                let d = f64::from(e) * powu(eta[v], e - 1);
                f(v, self.scale * d);
            }
            &[(v0, e0), (v1, e1)] => {
                let p0 = powu(eta[v0], e0);
                let p1 = powu(eta[v1], e1);
                let d0 = f64::from(e0) * powu(eta[v0], e0 - 1);
                let d1 = f64::from(e1) * powu(eta[v1], e1 - 1);
                f(v0, self.scale * d0 * p1);
                f(v1, self.scale * d1 * p0);
            }
            factors => {
                for (i, &(v, e)) in factors.iter().enumerate() {
                    let d = f64::from(e) * powu(eta[v], e - 1);
                    f(v, self.scale * d * self.product_except(eta, Some(i)));
                }
            }
        }
    }

    /// `prod_{w != skip} eta_w^(p_w)` (all factors when `skip` is `None`).
    #[inline]
    fn product_except<const D: usize>(&self, eta: &SVector<f64, D>, skip: Option<usize>) -> f64 {
        let mut p = 1.0;
        for (i, &(v, e)) in self.factors.iter().enumerate() {
            if Some(i) != skip {
                p *= powu(eta[v], e);
            }
        }
        p
    }
}

/// `x^e` for a small non-negative integer exponent (exact repeated multiplication for e <= 4).
#[inline]
fn powu(x: f64, e: u32) -> f64 {
    match e {
        0 => 1.0,
        1 => x,
        2 => x * x,
        3 => x * x * x,
        4 => {
            let x2 = x * x;
            x2 * x2
        }
        _ => x.powi(i32::try_from(e).unwrap_or(i32::MAX)),
    }
}

/// The factors of a Jacobian entry other than its own variable's.
#[derive(Debug, Clone, PartialEq)]
enum Others {
    /// Single-variable monomial: the entry is `s · d`.
    None,
    /// One other factor `eta_w^e`: the entry is `(s · d) · eta_w^e`.
    One(usize, u32),
    /// Two or more: `(s · d) · (((1 · p_a) · p_b) · …)`, factors `range` of `others`.
    Many(std::ops::Range<usize>),
}

/// One structural non-zero `dPhi_row/deta_var` of the Jacobian, precomputed from the
/// exponents: `(s · e · eta_var^(e − 1)) · prod_{other factors}` in exactly the order of
/// operations of `Monomial::for_each_partial`, so that the values agree bit for bit.
#[derive(Debug, Clone, PartialEq)]
struct JacEntry {
    row: usize,
    var: usize,
    exp: u32,
    scale: f64,
    others: Others,
}

/// The sparse structure of the Jacobian: its non-zeros in row-major order (rows ascending,
/// variables ascending within a row), with `row_start[k]..row_start[k + 1]` the entries of
/// row `k` (N + 1 offsets). [`Basis::prepare`] writes the values of the entries, in this
/// order, into the first `nnz` elements of the scratch matrix.
#[derive(Debug, Clone, PartialEq)]
struct SparseJacobian {
    entries: Vec<JacEntry>,
    others: Vec<(usize, u32)>,
    row_start: Vec<usize>,
    /// The largest exponent of any variable in any monomial.
    max_exp: u32,
    /// The entries grouped by variable (variables ascending, rows ascending within one):
    /// `(entry index, row)`, group `v` at `var_start[v]..var_start[v + 1]`.
    by_var: Vec<(usize, usize)>,
    var_start: Vec<usize>,
    /// Per row its (at most two) entries as `(entry index, variable)`, when no row has more.
    row_pairs: Option<Vec<RowPair>>,
    /// The branch-free layout of [`PairLayout`], when the basis fits it.
    pairs: Option<PairLayout>,
}

/// The Jacobian of a basis whose rows have at most two entries, each entry at most one factor
/// besides its own variable's and exponents at most [`POWER_TABLE_MAX`] (the paper's basis,
/// quadratic bases), as two entries per row `a`, `b` (an absent one has coefficient 0 and the
/// row's variable): entry value `coef · t[own] · t[other]` from the per-point power table `t`
/// (`t[v (POWER_TABLE_MAX + 1) + k] = eta_v^k`, `t[0] = 1`), so that [`Basis::prepare`] is two
/// fixed-length loops without branches and the products are `y_k = a_k v[va_k] + b_k v[vb_k]`
/// and the scatter `g[va_k] += a_k w_k`, `g[vb_k] += b_k w_k`. The values agree with
/// [`SparseJacobian::values_direct`]'s to round-off (the factors are multiplied in another
/// order); the prepared layout is the `a` values, then the `b` values.
#[derive(Debug, Clone, PartialEq)]
struct PairLayout {
    coef: [Vec<f64>; 2],
    /// Power-table indices of the entry's own-variable power and of its other factor.
    own: [Vec<usize>; 2],
    other: [Vec<usize>; 2],
    var: [Vec<usize>; 2],
}

impl PairLayout {
    /// The layout of `entries` (row-major) over `rows` rows of `row_start`, when it fits (and
    /// the `2 · rows` values fit the `rows × d` scratch).
    fn new(
        entries: &[JacEntry],
        row_start: &[usize],
        rows: usize,
        max_exp: u32,
        d: usize,
    ) -> Option<Self> {
        if max_exp > POWER_TABLE_MAX || d < 2 {
            return None;
        }
        let stride = POWER_TABLE_MAX as usize + 1;
        let mut l = Self {
            coef: [vec![0.0; rows], vec![0.0; rows]],
            own: [vec![0; rows], vec![0; rows]],
            other: [vec![0; rows], vec![0; rows]],
            var: [vec![0; rows], vec![0; rows]],
        };
        for k in 0..rows {
            let row = &entries[row_start[k]..row_start[k + 1]];
            if row.len() > 2 {
                return None;
            }
            for (j, e) in row.iter().enumerate() {
                l.coef[j][k] = e.scale * f64::from(e.exp);
                l.own[j][k] = e.var * stride + (e.exp - 1) as usize;
                l.other[j][k] = match e.others {
                    Others::None => 0,
                    Others::One(w, x) => w * stride + x as usize,
                    Others::Many(_) => return None,
                };
                l.var[j][k] = e.var;
            }
            if row.len() == 1 {
                l.var[1][k] = row[0].var;
            }
        }
        Some(l)
    }

    /// The `a` values, then the `b` values, into `vals` (length >= 2 rows).
    #[inline]
    fn values<const D: usize>(&self, eta: &SVector<f64, D>, vals: &mut [f64]) {
        const S: usize = POWER_TABLE_MAX as usize + 1;
        let mut t = [[1.0; S]; D];
        for (tv, &x) in t.iter_mut().zip(eta.iter()) {
            let x2 = x * x;
            *tv = [1.0, x, x2, x2 * x, x2 * x2];
        }
        let t = t.as_flattened();
        let rows = self.coef[0].len();
        let (va, vb) = vals[..2 * rows].split_at_mut(rows);
        for (j, out) in [va, vb].into_iter().enumerate() {
            for (((o, &c), &i), &q) in out
                .iter_mut()
                .zip(&self.coef[j])
                .zip(&self.own[j])
                .zip(&self.other[j])
            {
                *o = c * t[i] * t[q];
            }
        }
    }

    /// `y = J v` from [`PairLayout::values`].
    #[inline]
    fn mul<const D: usize>(&self, vals: &[f64], v: &SVector<f64, D>, y: &mut [f64]) {
        let rows = self.coef[0].len();
        let (a, b) = vals[..2 * rows].split_at(rows);
        for ((((yk, &ak), &bk), &ia), &ib) in y
            .iter_mut()
            .zip(a)
            .zip(b)
            .zip(&self.var[0])
            .zip(&self.var[1])
        {
            *yk = ak * v[ia] + bk * v[ib];
        }
    }

    /// `Jᵀ w` from [`PairLayout::values`] (a scatter over the rows).
    #[inline]
    fn tr_mul<const D: usize>(&self, vals: &[f64], w: &[f64]) -> SVector<f64, D> {
        let rows = self.coef[0].len();
        let (a, b) = vals[..2 * rows].split_at(rows);
        let mut g = [0.0; D];
        for ((((&wk, &ak), &bk), &ia), &ib) in
            w.iter().zip(a).zip(b).zip(&self.var[0]).zip(&self.var[1])
        {
            g[ia] += ak * wk;
            g[ib] += bk * wk;
        }
        SVector::from(g)
    }
}

/// The entries of a row with at most two ([`SparseJacobian::mul`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct RowPair {
    len: u8,
    first: (usize, usize),
    second: (usize, usize),
}

/// Bases whose exponents are at most this take their powers from a per-point table.
const POWER_TABLE_MAX: u32 = 4;

impl SparseJacobian {
    fn new(monomials: &[Monomial], d: usize) -> Self {
        let mut entries = Vec::new();
        let mut others = Vec::new();
        let mut row_start = Vec::with_capacity(monomials.len() + 1);
        for (row, m) in monomials.iter().enumerate() {
            row_start.push(entries.len());
            for (i, &(var, exp)) in m.factors.iter().enumerate() {
                let rest: Vec<(usize, u32)> = m
                    .factors
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| j != i)
                    .map(|(_, &f)| f)
                    .collect();
                let others_of = match rest.as_slice() {
                    [] => Others::None,
                    &[(w, e)] => Others::One(w, e),
                    many => {
                        let start = others.len();
                        others.extend_from_slice(many);
                        Others::Many(start..others.len())
                    }
                };
                entries.push(JacEntry {
                    row,
                    var,
                    exp,
                    scale: m.scale,
                    others: others_of,
                });
            }
        }
        row_start.push(entries.len());
        let max_exp = monomials
            .iter()
            .flat_map(|m| m.factors.iter().map(|&(_, e)| e))
            .max()
            .unwrap_or(0);
        let vars = entries.iter().map(|e| e.var + 1).max().unwrap_or(0);
        let mut by_var = Vec::with_capacity(entries.len());
        let mut var_start = Vec::with_capacity(vars + 1);
        for v in 0..vars {
            var_start.push(by_var.len());
            by_var.extend(
                entries
                    .iter()
                    .enumerate()
                    .filter(|(_, e)| e.var == v)
                    .map(|(i, e)| (i, e.row)),
            );
        }
        var_start.push(by_var.len());
        let row_pairs = row_start
            .windows(2)
            .map(|r| {
                let at = |i: usize| (i, entries[i].var);
                match r[1] - r[0] {
                    0 => Some(RowPair {
                        len: 0,
                        first: (0, 0),
                        second: (0, 0),
                    }),
                    1 => Some(RowPair {
                        len: 1,
                        first: at(r[0]),
                        second: (0, 0),
                    }),
                    2 => Some(RowPair {
                        len: 2,
                        first: at(r[0]),
                        second: at(r[0] + 1),
                    }),
                    _ => None,
                }
            })
            .collect::<Option<Vec<_>>>();
        let pairs = PairLayout::new(&entries, &row_start, monomials.len(), max_exp, d);
        Self {
            pairs,
            entries,
            others,
            row_start,
            max_exp,
            by_var,
            var_start,
            row_pairs,
        }
    }

    /// The entry values at `eta` into `vals` (length >= nnz), in entry order.
    #[inline]
    fn values<const D: usize>(&self, eta: &SVector<f64, D>, vals: &mut [f64]) {
        if let Some(p) = &self.pairs {
            p.values(eta, vals);
        } else if self.max_exp <= POWER_TABLE_MAX {
            self.values_tabled(eta, vals);
        } else {
            self.values_direct(eta, vals);
        }
    }

    /// [`SparseJacobian::values`] with every power taken from a table of `powu(eta_v, k)`,
    /// `k <= POWER_TABLE_MAX`, built once per point: the same `powu` values, so the same bits
    /// as [`SparseJacobian::values_direct`], without its per-factor branches.
    #[inline]
    fn values_tabled<const D: usize>(&self, eta: &SVector<f64, D>, vals: &mut [f64]) {
        let pw: [[f64; POWER_TABLE_MAX as usize + 1]; D] =
            std::array::from_fn(|v| std::array::from_fn(|k| powu(eta[v], k as u32)));
        let at = |v: usize, k: u32| pw[v][k as usize];
        for (e, out) in self.entries.iter().zip(vals.iter_mut()) {
            let d = f64::from(e.exp) * at(e.var, e.exp - 1);
            let sd = e.scale * d;
            *out = match &e.others {
                Others::None => sd,
                &Others::One(w, x) => sd * at(w, x),
                Others::Many(r) => {
                    let mut p = 1.0;
                    for &(w, x) in &self.others[r.clone()] {
                        p *= at(w, x);
                    }
                    sd * p
                }
            };
        }
    }

    /// [`SparseJacobian::values`] calling `powu` per factor (any exponent).
    #[inline]
    fn values_direct<const D: usize>(&self, eta: &SVector<f64, D>, vals: &mut [f64]) {
        for (e, out) in self.entries.iter().zip(vals.iter_mut()) {
            let d = f64::from(e.exp) * powu(eta[e.var], e.exp - 1);
            let sd = e.scale * d;
            *out = match &e.others {
                Others::None => sd,
                &Others::One(w, x) => sd * powu(eta[w], x),
                Others::Many(r) => {
                    let mut p = 1.0;
                    for &(w, x) in &self.others[r.clone()] {
                        p *= powu(eta[w], x);
                    }
                    sd * p
                }
            };
        }
    }

    /// `y = J v` from the values (rows summed in variable order, from 0.0).
    #[inline]
    fn mul<const D: usize>(&self, vals: &[f64], v: &SVector<f64, D>, y: &mut [f64]) {
        if let Some(p) = &self.pairs {
            p.mul(vals, v, y);
            return;
        }
        if let Some(pairs) = &self.row_pairs {
            // The same sums (`0.0 + a`, then `+ b`) without the row offsets.
            for (yk, p) in y.iter_mut().zip(pairs) {
                let mut acc = 0.0;
                if p.len > 0 {
                    acc += vals[p.first.0] * v[p.first.1];
                }
                if p.len > 1 {
                    acc += vals[p.second.0] * v[p.second.1];
                }
                *yk = acc;
            }
            return;
        }
        for (k, yk) in y.iter_mut().enumerate() {
            let (a, b) = (self.row_start[k], self.row_start[k + 1]);
            let mut acc = 0.0;
            for (e, &val) in self.entries[a..b].iter().zip(&vals[a..b]) {
                acc += val * v[e.var];
            }
            *yk = acc;
        }
    }

    /// `Jᵀ w` from the values (each component summed in row order, from 0.0), one component
    /// at a time from the entries grouped by variable: per component the same additions, in
    /// the same (row) order, as adding each entry into its component in entry order — in a
    /// register instead of through memory.
    #[inline]
    fn tr_mul<const D: usize>(&self, vals: &[f64], w: &[f64]) -> SVector<f64, D> {
        if let Some(p) = &self.pairs {
            return p.tr_mul(vals, w);
        }
        let mut grad = SVector::<f64, D>::zeros();
        for (var, g) in grad.iter_mut().enumerate() {
            let Some(group) = self
                .var_start
                .get(var..var + 2)
                .and_then(|r| self.by_var.get(r[0]..r[1]))
            else {
                break;
            };
            let mut acc = 0.0;
            for &(idx, row) in group {
                // Rows ascend within a group: a short `w` ends the sum as a zip over rows would.
                let (Some(&wk), Some(&val)) = (w.get(row), vals.get(idx)) else {
                    break;
                };
                acc += val * wk;
            }
            *g = acc;
        }
        grad
    }
}

/// A basis of scaled monomials in `D` variables (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct PolynomialBasis<const D: usize> {
    exponents: Vec<[u32; D]>,
    monomials: Vec<Monomial>,
    sparse: SparseJacobian,
    names: Vec<String>,
    variable: String,
}

impl<const D: usize> PolynomialBasis<D> {
    /// A basis from exponent vectors and scales (one per feature).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if the lengths differ; [`Error::InvalidSetting`] if there
    /// are no features, a scale is non-finite or zero, an exponent exceeds 64, or two exponent
    /// vectors are equal (a duplicate monomial makes the weights non-identifiable).
    pub fn new(exponents: Vec<[u32; D]>, scales: Vec<f64>) -> Result<Self> {
        if exponents.len() != scales.len() {
            return Err(Error::DimensionMismatch {
                what: "basis scales (one per exponent vector)".into(),
                expected: exponents.len(),
                got: scales.len(),
            });
        }
        if exponents.is_empty() {
            return Err(Error::InvalidSetting {
                name: "basis".into(),
                field: None,
                value: 0.0,
                reason: "a basis needs at least one feature".into(),
            });
        }
        let mut monomials = Vec::with_capacity(exponents.len());
        for (k, (p, &s)) in exponents.iter().zip(&scales).enumerate() {
            if !s.is_finite() || s.abs() < f64::MIN_POSITIVE {
                return Err(Error::InvalidSetting {
                    name: format!("basis scale {}", k + 1),
                    field: None,
                    value: s,
                    reason: "scales must be finite and non-zero".into(),
                });
            }
            if let Some(&e) = p.iter().find(|&&e| e > 64) {
                return Err(Error::InvalidSetting {
                    name: format!("basis exponent of feature {}", k + 1),
                    field: None,
                    value: f64::from(e),
                    reason: "exponents above 64 are not supported".into(),
                });
            }
            if let Some(j) = exponents[..k].iter().position(|q| q == p) {
                return Err(Error::InvalidSetting {
                    name: format!("basis feature {}", k + 1),
                    field: None,
                    value: (j + 1) as f64,
                    reason: format!(
                        "duplicate monomial (same exponents as feature {}, given as value)",
                        j + 1
                    ),
                });
            }
            let factors = p
                .iter()
                .enumerate()
                .filter(|(_, &e)| e > 0)
                .map(|(v, &e)| (v, e))
                .collect();
            monomials.push(Monomial { factors, scale: s });
        }
        let variable = "eta".to_string();
        let names = exponents
            .iter()
            .map(|p| monomial_name(&variable, p))
            .collect();
        Ok(Self {
            exponents,
            sparse: SparseJacobian::new(&monomials, D),
            monomials,
            names,
            variable,
        })
    }

    /// Number of structural non-zeros of the Jacobian (the paper's basis: 44 of 184).
    #[must_use]
    pub fn jacobian_nonzeros(&self) -> usize {
        self.sparse.entries.len()
    }

    /// The same basis with features named after `variable` instead of `eta` (e.g. `"x"` gives
    /// `"x1*x2"`).
    #[must_use]
    pub fn with_variable_name(mut self, variable: &str) -> Self {
        self.variable = variable.to_string();
        self.names = self
            .exponents
            .iter()
            .map(|p| monomial_name(variable, p))
            .collect();
        self
    }

    /// All quadratic monomials `x_i x_j`, `i <= j`, ordered `[x1², x1x2, …, x1xD, x2², x2x3,
    /// …, xD²]`, scale 1 (N = D(D+1)/2). With this ordering `V = xᵀPx` has the weights
    /// `W* = [P11, 2P12, …, 2P1D, P22, 2P23, …, PDD]`.
    ///
    /// **Rank loss on some references.** Over the tracking problem's `eta = [e; x_r]` the
    /// features include the reference monomials `x_ri x_rj`. The critic's regressors are the
    /// features' time derivatives, so a quadratic form of `x_r` that the reference keeps
    /// constant has a zero regressor along every trajectory: its weight direction cannot be
    /// identified by any buffer (a built-in rank loss). The common case is a circular
    /// reference (`x_r1 = sin t`, `x_r2 = cos t`: `x_r1² + x_r2²` is constant, one rank lost).
    /// Prefer [`PolynomialBasis::quadratic_in`] over the error coordinates there, or check
    /// the basis with `control::basis_preflight` before a run.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] if `D = 0`.
    pub fn quadratic() -> Result<Self> {
        let vars: Vec<usize> = (0..D).collect();
        Self::quadratic_in(&vars)
    }

    /// Quadratic monomials in the coordinates `vars` only (0-based, in the given order):
    /// `[x_a², x_a x_b, …, x_b², …]` for `vars = [a, b, …]`, scale 1. For example
    /// `quadratic_in(&[0, 1])` on the tracking problem's `eta = [e; x_r]` gives `[e1², e1e2,
    /// e2²]`, whose weights for `V = eᵀPe` are `[P11, 2P12, P22]`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] if `vars` is empty, has an index `>= D` or a repeated index.
    pub fn quadratic_in(vars: &[usize]) -> Result<Self> {
        if vars.is_empty() {
            return Err(Error::InvalidSetting {
                name: "quadratic_in vars".into(),
                field: None,
                value: 0.0,
                reason: "at least one variable is needed".into(),
            });
        }
        for (k, &v) in vars.iter().enumerate() {
            if v >= D {
                return Err(Error::InvalidSetting {
                    name: "quadratic_in vars".into(),
                    field: None,
                    value: v as f64,
                    reason: format!("variable index must be < D = {D} (0-based)"),
                });
            }
            if vars[..k].contains(&v) {
                return Err(Error::InvalidSetting {
                    name: "quadratic_in vars".into(),
                    field: None,
                    value: v as f64,
                    reason: "repeated variable index".into(),
                });
            }
        }
        let exps = quadratic_exponents::<D>(vars);
        let scales = vec![1.0; exps.len()];
        Self::new(exps, scales)
    }

    /// Exponent vector of feature `k` (0-based), if it exists.
    #[must_use]
    pub fn exponents(&self, k: usize) -> Option<&[u32; D]> {
        self.exponents.get(k)
    }

    /// Scale of feature `k` (0-based), if it exists.
    #[must_use]
    pub fn scale(&self, k: usize) -> Option<f64> {
        self.monomials.get(k).map(|m| m.scale)
    }

    /// All feature names, in order.
    #[must_use]
    pub fn names(&self) -> &[String] {
        &self.names
    }
}

impl PolynomialBasis<8> {
    /// The paper's basis (SPEC §4), N = 23, in this order, all multiplied by ½:
    /// `η1², η2², 2η1η3, 2η1η4, 2η2η3, 2η2η4, η1²η2²`, then `ηi²ηj²` for `i = 1..4` (outer) and
    /// `j = 5..8` (inner). Scales are therefore ½, except 1 for the four `2ηiηj` terms.
    #[must_use]
    pub fn paper() -> Self {
        let mut t = Terms::default();
        t.push(&[(0, 2)], 0.5);
        t.push(&[(1, 2)], 0.5);
        t.push(&[(0, 1), (2, 1)], 1.0);
        t.push(&[(0, 1), (3, 1)], 1.0);
        t.push(&[(1, 1), (2, 1)], 1.0);
        t.push(&[(1, 1), (3, 1)], 1.0);
        t.push(&[(0, 2), (1, 2)], 0.5);
        for i in 0..4 {
            for j in 4..8 {
                t.push(&[(i, 2), (j, 2)], 0.5);
            }
        }
        Self::from_checked(t.exps, t.scales)
    }

    /// All quadratic monomials of the error part `e = eta[..4]` of the tracking problem's
    /// `eta = [e; x_r]` (N = 10): `[e1², e1e2, e1e3, e1e4, e2², …, e4²]`, scale 1, so that
    /// `V = eᵀPe` has the weights `[P11, 2P12, 2P13, 2P14, P22, …, P44]`. It represents the
    /// value of the linearised problem exactly; it cannot represent how that value changes
    /// along the reference.
    #[must_use]
    pub fn quadratic_e() -> Self {
        let exps = quadratic_exponents::<8>(&[0, 1, 2, 3]);
        let scales = vec![1.0; exps.len()];
        Self::from_checked(exps, scales)
    }

    /// The paper's 23 terms followed by the 12 it lacks to represent the linearised value
    /// along the periodic reference (N = 35), all multiplied by ½ as the paper's:
    ///
    /// - 24..27: `½e3², ½e4², ½·2e1e2, ½·2e3e4` (scales ½, ½, 1, 1, as the paper's) — the
    ///   quadratic terms missing from the paper's basis. With them `eᵀPe` of the linearisation at the origin is in the span exactly
    ///   (`W = [2P11, 2P22, 2P13, 2P14, 2P23, 2P24, 0, …, 0, 2P33, 2P44, 2P12, 2P34]`).
    /// - 28..35: `½·2e1e2·ηj²` then `½·2e3e4·ηj²`, `j = 5..8` — the products of the two missing
    ///   cross terms with the reference features `ηj² = x_r(j−4)²` that the paper uses for
    ///   its `ηi²ηj²` terms. Along the reference the linearisation `A(x_r), B(x_r)` (through
    ///   `M(q_r2)`) and hence the Riccati value `eᵀP(x_r)e` vary; to second order in `x_r`
    ///   each entry `P_ab(x_r)` has `x_rj²` terms, and the paper keeps them for the diagonal
    ///   (`ηi²ηj²`). These are the same corrections for the entries `P12`, `P34`.
    ///
    /// On the paper's reference (`4x_r1² + x_r3² = 1`, `x_r2² + x_r4² = 1`) the new terms
    /// add relations (`e3² = e3²(x_r2² + x_r4²)`, …) that the pre-flight reports as null
    /// directions: representable is not the same as identifiable.
    #[must_use]
    pub fn extended() -> Self {
        let paper = Self::paper();
        let mut t = Terms {
            exps: paper.exponents.clone(),
            scales: paper.monomials.iter().map(|m| m.scale).collect(),
        };
        t.push(&[(2, 2)], 0.5);
        t.push(&[(3, 2)], 0.5);
        t.push(&[(0, 1), (1, 1)], 1.0);
        t.push(&[(2, 1), (3, 1)], 1.0);
        for (a, b) in [(0, 1), (2, 3)] {
            for j in 4..8 {
                t.push(&[(a, 1), (b, 1), (j, 2)], 1.0);
            }
        }
        Self::from_checked(t.exps, t.scales)
    }

    /// A basis from a fixed, valid, duplicate-free list (the named instances): built directly
    /// rather than through [`PolynomialBasis::new`] and an unwrap, so that no panic path
    /// exists.
    fn from_checked(exps: Vec<[u32; 8]>, scales: Vec<f64>) -> Self {
        let variable = "eta".to_string();
        let names = exps.iter().map(|p| monomial_name(&variable, p)).collect();
        let monomials: Vec<Monomial> = exps
            .iter()
            .zip(&scales)
            .map(|(p, &scale)| Monomial {
                factors: p
                    .iter()
                    .enumerate()
                    .filter(|(_, &e)| e > 0)
                    .map(|(v, &e)| (v, e))
                    .collect(),
                scale,
            })
            .collect();
        Self {
            exponents: exps,
            sparse: SparseJacobian::new(&monomials, 8),
            monomials,
            names,
            variable,
        }
    }
}

/// Exponent vectors and scales of a named basis, term by term.
#[derive(Default)]
struct Terms {
    exps: Vec<[u32; 8]>,
    scales: Vec<f64>,
}

impl Terms {
    /// Appends the monomial `prod eta_v^e` over `(v, e)` in `pairs` (0-based) with scale `s`.
    fn push(&mut self, pairs: &[(usize, u32)], s: f64) {
        let mut p = [0u32; 8];
        for &(v, e) in pairs {
            p[v] += e;
        }
        self.exps.push(p);
        self.scales.push(s);
    }
}

/// The exponent vectors of `x_a x_b` for `a <= b` in `vars` (in the given order; indices
/// `< D`, checked by the callers).
fn quadratic_exponents<const D: usize>(vars: &[usize]) -> Vec<[u32; D]> {
    let mut exps = Vec::with_capacity(vars.len() * (vars.len() + 1) / 2);
    for (a, &i) in vars.iter().enumerate() {
        for &j in &vars[a..] {
            let mut p = [0u32; D];
            p[i] += 1;
            p[j] += 1;
            exps.push(p);
        }
    }
    exps
}

/// `"eta1^2*eta5^2"` (1-based), `"1"` for the constant monomial.
fn monomial_name<const D: usize>(variable: &str, p: &[u32; D]) -> String {
    let parts: Vec<String> = p
        .iter()
        .enumerate()
        .filter(|(_, &e)| e > 0)
        .map(|(v, &e)| {
            if e == 1 {
                format!("{variable}{}", v + 1)
            } else {
                format!("{variable}{}^{e}", v + 1)
            }
        })
        .collect();
    if parts.is_empty() {
        "1".to_string()
    } else {
        parts.join("*")
    }
}

impl<const D: usize> Basis<D> for PolynomialBasis<D> {
    fn len(&self) -> usize {
        self.monomials.len()
    }

    fn name(&self, i: usize) -> String {
        self.names
            .get(i)
            .cloned()
            .unwrap_or_else(|| format!("<feature {} out of range>", i + 1))
    }

    /// Writes `Phi(eta)`. If `phi` does not have length N it is resized first (this allocates;
    /// callers on the hot path pass correctly sized storage).
    fn eval(&self, eta: &SVector<f64, D>, phi: &mut DVector<f64>) {
        let n = self.monomials.len();
        if phi.len() != n {
            *phi = DVector::zeros(n);
        }
        for (k, m) in self.monomials.iter().enumerate() {
            phi[k] = m.scale * m.product_except(eta, None);
        }
    }

    /// Writes `dPhi/deta` (N × D): zeros, then the at most `#variables` non-zeros of each row.
    /// If `jac` is not N × D it is resized first (this allocates; see [`Basis::eval`]).
    fn jacobian(&self, eta: &SVector<f64, D>, jac: &mut DMatrix<f64>) {
        let n = self.monomials.len();
        if jac.nrows() != n || jac.ncols() != D {
            *jac = DMatrix::zeros(n, D);
        } else {
            jac.fill(0.0);
        }
        for (k, m) in self.monomials.iter().enumerate() {
            m.for_each_partial(eta, |v, d| jac[(k, v)] = d);
        }
    }

    /// `y = ∇Phi(eta) v` from the sparse structure (at most `#variables` terms per row); `jac`
    /// is not used. Each row is summed in increasing variable order, as a dense product would.
    /// `y` is resized to N if needed (allocates; see [`Basis::eval`]).
    fn jacobian_mul(
        &self,
        eta: &SVector<f64, D>,
        v: &SVector<f64, D>,
        _jac: &mut DMatrix<f64>,
        y: &mut DVector<f64>,
    ) {
        let n = self.monomials.len();
        if y.len() != n {
            *y = DVector::zeros(n);
        }
        for (yk, m) in y.iter_mut().zip(&self.monomials) {
            let mut acc = 0.0;
            m.for_each_partial(eta, |var, d| acc += d * v[var]);
            *yk = acc;
        }
    }

    /// `∇Phi(eta)ᵀ w` from the sparse structure; `jac` is not used. Each component is summed
    /// in increasing feature order, as a dense product would.
    fn jacobian_tr_mul(
        &self,
        eta: &SVector<f64, D>,
        w: &DVector<f64>,
        _jac: &mut DMatrix<f64>,
    ) -> SVector<f64, D> {
        let mut grad = SVector::<f64, D>::zeros();
        for (m, &wk) in self.monomials.iter().zip(w.iter()) {
            m.for_each_partial(eta, |var, d| grad[var] += d * wk);
        }
        grad
    }

    /// Writes the values of the Jacobian's structural non-zeros into the first elements of
    /// `jac` (resized to N × D if needed; the rest is not touched): for a basis whose rows have
    /// at most two entries of at most two factors and exponents at most 4 (the paper's,
    /// quadratic bases) the first and second entry of every row (`2N` values, absent ones 0),
    /// otherwise the non-zeros row-major (see [`PolynomialBasis::jacobian_nonzeros`]).
    fn prepare(&self, eta: &SVector<f64, D>, jac: &mut DMatrix<f64>) {
        let n = self.monomials.len();
        if jac.nrows() != n || jac.ncols() != D {
            *jac = DMatrix::zeros(n, D);
        }
        self.sparse.values(eta, jac.as_mut_slice());
    }

    /// `∇Phi v` from the prepared non-zeros: [`Basis::jacobian_mul`] to round-off (bit for bit
    /// unless the basis has the two-entry layout of the paper's and quadratic bases).
    fn prepared_mul(&self, jac: &DMatrix<f64>, v: &SVector<f64, D>, y: &mut DVector<f64>) {
        let n = self.monomials.len();
        if y.len() != n {
            *y = DVector::zeros(n);
        }
        self.sparse.mul(jac.as_slice(), v, y.as_mut_slice());
    }

    /// `∇Phiᵀ w` from the prepared non-zeros: [`Basis::jacobian_tr_mul`] to round-off (bit for
    /// bit unless the basis has the two-entry layout).
    fn prepared_tr_mul(&self, jac: &DMatrix<f64>, w: &DVector<f64>) -> SVector<f64, D> {
        self.sparse.tr_mul(jac.as_slice(), w.as_slice())
    }
}
