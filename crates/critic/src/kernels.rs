//! The dense per-step products of the law, laid out for SIMD, with fused multiply–adds.
//!
//! The replayed term costs one or two dense matrix–vector products per evaluation: `S W`
//! (`Frozen`, N × N) and, in `Reevaluated`, `Cᵀ W` and `C κ` over the cached slot block `C`
//! (N × k(M+1)). The kernels compute them on padded, contiguous storage, one SIMD register of
//! independent lanes at a time, with fused multiply–adds where the CPU has them:
//!
//! - [`gemv_acc`] (`out += A x`, column-major `A`): every row `i` accumulates
//!   `out_i ← fma(A_ij, x_j, out_i)` over the columns in order; the kernel keeps up to eight
//!   registers of rows and walks the columns, so the lanes are rows.
//! - [`gemv_tr_rows`] (`z = Aᵀ w`, `A` stored transposed, i.e. row-major): every column `c`
//!   sums `A_ic w_i` over the rows in two chains (even and odd rows) added at the end; the
//!   lanes are columns.
//!
//! Both agree with nalgebra's `gemv`/`gemv_tr` on the plain matrices to round-off (the tests
//! bound the difference by `1e-14` of the sum of the terms' magnitudes): the fused
//! multiply–adds round once where nalgebra rounds twice, and the transposed product sums in
//! another order. At run time [`Simd`] selects the widest instruction set the CPU has
//! (through `pulp`, which faer already uses: AVX2 and FMA on x86-64 when present, the baseline
//! SSE2 with separate multiply and add otherwise) without `target-cpu=native` in the build.

/// Lane count of the kernels, and the padding of their storage.
pub(crate) const LANES: usize = 8;

/// `n` rounded up to a multiple of [`LANES`].
pub(crate) fn padded(n: usize) -> usize {
    n.div_ceil(LANES) * LANES
}

/// The instruction set chosen once at construction (run-time detection).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Simd(pulp::Arch);

impl Simd {
    pub(crate) fn detect() -> Self {
        Self(pulp::Arch::new())
    }
}

/// `acc += A x` for column-major `A` with leading dimension `ld` (a multiple of [`LANES`]),
/// `x.len()` columns, `acc.len() == ld` (rows beyond the matrix's are scratch): nalgebra's
/// `out.gemv(1.0, A, x, 1.0)` to round-off (fused multiply–adds, the same order).
pub(crate) fn gemv_acc(simd: Simd, a: &[f64], ld: usize, x: &[f64], acc: &mut [f64]) {
    // A check in every build (the tests run the release profile): a few integer comparisons per
    // product, against the product's ld · x.len() multiply-adds.
    assert!(ld.is_multiple_of(LANES) && acc.len() == ld && a.len() >= ld * x.len());
    simd.0.dispatch(GemvAcc { a, x, acc });
}

struct GemvAcc<'a> {
    a: &'a [f64],
    x: &'a [f64],
    acc: &'a mut [f64],
}

impl pulp::WithSimd for GemvAcc<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let (a, _) = S::as_simd_f64s(self.a);
        let (acc, _) = S::as_mut_simd_f64s(self.acc);
        // Each row's sum is one dependent chain over the columns: up to eight registers of
        // rows are walked together so that their chains overlap.
        let cv = acc.len();
        let mut g0 = 0;
        while g0 < cv {
            let acc = &mut acc[g0..];
            match cv - g0 {
                1 => gemv_acc_group::<S, 1>(simd, a, cv, g0, self.x, acc),
                2 => gemv_acc_group::<S, 2>(simd, a, cv, g0, self.x, acc),
                3 => gemv_acc_group::<S, 3>(simd, a, cv, g0, self.x, acc),
                4 => gemv_acc_group::<S, 4>(simd, a, cv, g0, self.x, acc),
                5 => gemv_acc_group::<S, 5>(simd, a, cv, g0, self.x, acc),
                6 => gemv_acc_group::<S, 6>(simd, a, cv, g0, self.x, acc),
                7 => gemv_acc_group::<S, 7>(simd, a, cv, g0, self.x, acc),
                _ => gemv_acc_group::<S, 8>(simd, a, cv, g0, self.x, acc),
            }
            g0 += 8;
        }
    }
}

/// Registers `g0 .. g0 + G` of the rows (`cv` registers per column).
#[inline(always)]
fn gemv_acc_group<S: pulp::Simd, const G: usize>(
    simd: S,
    a: &[S::f64s],
    cv: usize,
    g0: usize,
    x: &[f64],
    acc: &mut [S::f64s],
) {
    let acc = &mut acc[..G];
    let mut r: [S::f64s; G] = core::array::from_fn(|g| acc[g]);
    // Column j's registers are `a[j cv + g0 ..][..G]`: one bounds check per product, not
    // one per column.
    let a = &a[g0..];
    for (colv, &xj) in a.chunks(cv).zip(x) {
        let xs = simd.splat_f64s(xj);
        let col = &colv[..G];
        for g in 0..G {
            r[g] = simd.mul_add_e_f64s(col[g], xs, r[g]);
        }
    }
    acc.copy_from_slice(&r);
}

/// `z = Aᵀ w` for `A` (`w.len()` × `cols`) stored row-major with row stride `ld` (a multiple
/// of [`LANES`], `>= cols`), into `z[..cols]` (`z.len() == ld`; the rest is scratch):
/// nalgebra's `z.gemv_tr(1.0, A, w, 0.0)` to round-off.
pub(crate) fn gemv_tr_rows(
    simd: Simd,
    at: &[f64],
    ld: usize,
    cols: usize,
    w: &[f64],
    z: &mut [f64],
) {
    assert!(ld.is_multiple_of(LANES) && ld >= cols && z.len() == ld && at.len() >= w.len() * ld);
    simd.0.dispatch(GemvTrRows { at, cols, w, z });
}

struct GemvTrRows<'a> {
    at: &'a [f64],
    cols: usize,
    w: &'a [f64],
    z: &'a mut [f64],
}

impl pulp::WithSimd for GemvTrRows<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let (at, _) = S::as_simd_f64s(self.at);
        let (z, _) = S::as_mut_simd_f64s(self.z);
        let rv = z.len();
        let lanes = core::mem::size_of::<S::f64s>() / core::mem::size_of::<f64>();
        let used = self.cols.div_ceil(lanes.max(1)).min(rv);
        // Four registers of columns at a time, so that four sets of the dot's chains overlap.
        let mut g0 = 0;
        while g0 < used {
            let z = &mut z[g0..];
            match used - g0 {
                1 => gemv_tr_group::<S, 1>(simd, at, rv, g0, self.w, z),
                2 => gemv_tr_group::<S, 2>(simd, at, rv, g0, self.w, z),
                3 => gemv_tr_group::<S, 3>(simd, at, rv, g0, self.w, z),
                _ => gemv_tr_group::<S, 4>(simd, at, rv, g0, self.w, z),
            }
            g0 += 4;
        }
    }
}

/// Registers `g0 .. g0 + G` of the columns (`rv` registers per row).
#[inline(always)]
fn gemv_tr_group<S: pulp::Simd, const G: usize>(
    simd: S,
    at: &[S::f64s],
    rv: usize,
    g0: usize,
    w: &[f64],
    z: &mut [S::f64s],
) {
    let zero = simd.splat_f64s(0.0);
    // Row i's registers are `at[i rv + g0 ..][..G]`; two rows at a time.
    let at = &at[..w.len() * rv];
    // Two chains (even and odd rows), so that consecutive rows' multiply–adds overlap.
    let mut even = [zero; G];
    let mut odd = [zero; G];
    let mut pairs = w.chunks_exact(2);
    for (wp, rows) in (&mut pairs).zip(at.chunks_exact(2 * rv)) {
        let (we, wo) = (simd.splat_f64s(wp[0]), simd.splat_f64s(wp[1]));
        let (ae, ao) = (&rows[g0..g0 + G], &rows[rv + g0..rv + g0 + G]);
        for g in 0..G {
            even[g] = simd.mul_add_e_f64s(ae[g], we, even[g]);
            odd[g] = simd.mul_add_e_f64s(ao[g], wo, odd[g]);
        }
    }
    if let [wl] = pairs.remainder() {
        let last = (w.len() - 1) * rv + g0;
        let (a, ws) = (&at[last..last + G], simd.splat_f64s(*wl));
        for g in 0..G {
            even[g] = simd.mul_add_e_f64s(a[g], ws, even[g]);
        }
    }
    for g in 0..G {
        z[g] = simd.add_f64s(even[g], odd[g]);
    }
}

/// Column `c` of [`gemv_tr_rows`]'s product alone: `Σ_i A_ic w_i` over the column `col`
/// (`col[i] = A_ic`), by the same operations, in the same order, as a lane of the kernel (the
/// same instruction set, splatted: every lane computes the same value), so the value is the
/// kernel's to the bit.
pub(crate) fn column_dot(simd: Simd, col: &[f64], w: &[f64]) -> f64 {
    simd.0.dispatch(ColumnDot { col, w })
}

struct ColumnDot<'a> {
    col: &'a [f64],
    w: &'a [f64],
}

impl pulp::WithSimd for ColumnDot<'_> {
    type Output = f64;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) -> f64 {
        let (col, w) = (self.col, self.w);
        let mut even = simd.splat_f64s(0.0);
        let mut odd = even;
        let mut pairs = w.chunks_exact(2);
        for (p, wp) in (&mut pairs).enumerate() {
            let (ae, ao) = (simd.splat_f64s(col[2 * p]), simd.splat_f64s(col[2 * p + 1]));
            even = simd.mul_add_e_f64s(ae, simd.splat_f64s(wp[0]), even);
            odd = simd.mul_add_e_f64s(ao, simd.splat_f64s(wp[1]), odd);
        }
        if let [wl] = pairs.remainder() {
            let a = simd.splat_f64s(col[w.len() - 1]);
            even = simd.mul_add_e_f64s(a, simd.splat_f64s(*wl), even);
        }
        let mut out = [0.0];
        simd.partial_store_f64s(&mut out, simd.add_f64s(even, odd));
        out[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    fn seq(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                // Wide magnitudes and both signs, some exact zeros: round-off differences show.
                let u = ((s >> 11) as f64) / ((1u64 << 53) as f64);
                if s.is_multiple_of(17) {
                    0.0
                } else {
                    (u - 0.5) * 10f64.powi(((s >> 3) % 7) as i32 - 3)
                }
            })
            .collect()
    }

    /// `got` and `expect` agree within `1e-14` of the sum of the terms' magnitudes `mag`.
    fn close(got: &[f64], expect: &[f64], mag: &[f64], what: &str) {
        for (i, ((g, e), m)) in got.iter().zip(expect).zip(mag).enumerate() {
            assert!(
                (g - e).abs() <= 1e-14 * m + f64::MIN_POSITIVE,
                "{what}, {i}: {g} vs {e} (terms {m})"
            );
        }
    }

    #[test]
    fn gemv_acc_is_nalgebras_gemv_to_round_off() {
        let simd = Simd::detect();
        for (n, m) in [
            (1, 1),
            (7, 3),
            (8, 8),
            (23, 23),
            (23, 75),
            (30, 9),
            (17, 50),
        ] {
            let a = DMatrix::from_vec(n, m, seq(n * m, 3 + n as u64));
            let x = DVector::from_vec(seq(m, 5 + m as u64));
            let out0 = DVector::from_vec(seq(n, 11));
            let mut expect = out0.clone();
            expect.gemv(1.0, &a, &x, 1.0);
            let ld = padded(n);
            let mut storage = vec![f64::NAN; ld * m];
            for j in 0..m {
                for i in 0..n {
                    storage[j * ld + i] = a[(i, j)];
                }
            }
            let mut got = vec![f64::NAN; ld];
            got[..n].copy_from_slice(out0.as_slice());
            gemv_acc(simd, &storage, ld, x.as_slice(), &mut got);
            let mag = a.abs() * x.abs() + out0.abs();
            close(
                &got[..n],
                expect.as_slice(),
                mag.as_slice(),
                &format!("{n} x {m}"),
            );
            assert!(expect.iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn gemv_tr_rows_is_nalgebras_gemv_tr_to_round_off() {
        let simd = Simd::detect();
        for (n, cols) in [
            (1, 1),
            (3, 9),
            (8, 8),
            (16, 3),
            (23, 75),
            (23, 78),
            (41, 13),
        ] {
            let a = DMatrix::from_vec(n, cols, seq(n * cols, 7 + cols as u64));
            let w = DVector::from_vec(seq(n, 13 + n as u64));
            let mut expect = DVector::from_element(cols, f64::NAN);
            expect.gemv_tr(1.0, &a, &w, 0.0);
            let ld = padded(cols);
            let mut at = vec![f64::NAN; n * ld];
            for i in 0..n {
                for c in 0..cols {
                    at[i * ld + c] = a[(i, c)];
                }
            }
            let mut z = vec![0.0; ld];
            gemv_tr_rows(simd, &at, ld, cols, w.as_slice(), &mut z);
            let mag = a.abs().transpose() * w.abs();
            close(
                &z[..cols],
                expect.as_slice(),
                mag.as_slice(),
                &format!("{n} x {cols}"),
            );
        }
    }
}
