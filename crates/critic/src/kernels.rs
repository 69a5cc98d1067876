//! The dense per-step products of the law, laid out for SIMD and bit-identical to nalgebra's.
//!
//! The replayed term costs one or two dense matrix–vector products per evaluation: `S W`
//! (`Frozen`, N × N) and, in `Reevaluated`, `Cᵀ W` and `C κ` over the cached slot block `C`
//! (N × k(M+1)). nalgebra's `gemv` and `gemv_tr` compute them column by column through a
//! generic strided loop. The kernels here compute *the same floating-point operations in the
//! same order* — so the results are equal bit for bit, which the tests check against nalgebra
//! — but on padded, contiguous storage, eight independent lanes at a time:
//!
//! - [`gemv_acc`] (`out += A x`, column-major `A`): nalgebra's `gemv(1, A, x, 1)` forms, for
//!   every row `i`, `out_i ← A_ij x_j + out_i` for `j = 0, 1, …` in order; the kernel keeps eight
//!   rows in registers and walks the columns, so the lanes are rows.
//! - [`gemv_tr_rows`] (`z = Aᵀ w`, `A` stored transposed, i.e. row-major): nalgebra's
//!   `gemv_tr(1, A, w, 0)` takes `z_c = dot(A[:, c], w)` with its unrolled dot (eight partial
//!   sums over rows `i ≡ r mod 8`, combined as `((acc0 + acc4) + (acc1 + acc5)) …`, then the
//!   tail rows one by one); the kernel runs exactly that recurrence for eight columns at once,
//!   so the lanes are columns.
//!
//! No reassociation and no fused multiply–add are introduced (Rust never contracts `a * b + c`),
//! so the compiler may vectorise the lanes with any instruction set. At run time [`Simd`]
//! selects the widest one the CPU has (through `pulp`, which faer already uses: AVX2 on x86-64
//! when present, the baseline SSE2 otherwise) without `target-cpu=native` in the build.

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
/// `x.len()` columns, `acc.len() == ld` (rows beyond the matrix's are scratch):
/// bit-identical, row by row, to nalgebra's `out.gemv(1.0, A, x, 1.0)`.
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
        // Each row's sum is one dependent chain over the columns (nalgebra's order): up to
        // eight registers of rows are walked together so that their chains overlap.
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
    for (j, &xj) in x.iter().enumerate() {
        let xs = simd.splat_f64s(xj);
        let col = &a[j * cv + g0..j * cv + g0 + G];
        for g in 0..G {
            // nalgebra: `alpha * a_ij * x_j + beta * out_i` with alpha = beta = 1 (exact).
            r[g] = simd.add_f64s(simd.mul_f64s(col[g], xs), r[g]);
        }
    }
    acc.copy_from_slice(&r);
}

/// `z = Aᵀ w` for `A` (`w.len()` × `cols`) stored row-major with row stride `ld` (a multiple
/// of [`LANES`], `>= cols`), into `z[..cols]` (`z.len() == ld`; the rest is scratch):
/// bit-identical, column by column, to nalgebra's `z.gemv_tr(1.0, A, w, 0.0)`.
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
    let n = w.len();
    let full = n / LANES;
    let zero = simd.splat_f64s(0.0);
    let row = |i: usize| &at[i * rv + g0..i * rv + g0 + G];
    let mut res = [zero; G];
    // nalgebra's dot: `res += acc_r + acc_{r+4}` for r = 0..4, each acc over rows ≡ r mod 8
    // (from 0.0), then the rows after the last full block of eight, one by one.
    for r in 0..4 {
        let mut lo = [zero; G];
        let mut hi = [zero; G];
        for ch in 0..full {
            let (il, ih) = (ch * LANES + r, ch * LANES + r + 4);
            let (wl, wh) = (simd.splat_f64s(w[il]), simd.splat_f64s(w[ih]));
            let (al, ah) = (row(il), row(ih));
            for g in 0..G {
                lo[g] = simd.add_f64s(lo[g], simd.mul_f64s(al[g], wl));
                hi[g] = simd.add_f64s(hi[g], simd.mul_f64s(ah[g], wh));
            }
        }
        for g in 0..G {
            res[g] = simd.add_f64s(res[g], simd.add_f64s(lo[g], hi[g]));
        }
    }
    for (i, &wi) in w.iter().enumerate().skip(full * LANES) {
        let (a, ws) = (row(i), simd.splat_f64s(wi));
        for g in 0..G {
            res[g] = simd.add_f64s(res[g], simd.mul_f64s(a[g], ws));
        }
    }
    z[..G].copy_from_slice(&res);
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

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn gemv_acc_is_nalgebras_gemv_bit_for_bit() {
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
            assert_eq!(bits(&got[..n]), bits(expect.as_slice()), "n = {n}, m = {m}");
        }
    }

    #[test]
    fn gemv_tr_rows_is_nalgebras_gemv_tr_bit_for_bit() {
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
            assert_eq!(
                bits(&z[..cols]),
                bits(expect.as_slice()),
                "n = {n}, cols = {cols}"
            );
        }
    }
}
