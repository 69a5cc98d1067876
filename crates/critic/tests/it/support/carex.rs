//! Generators of the CAREX benchmark examples (Abels & Benner 1999, "CAREX — A Collection of
//! Benchmark Examples for Continuous-Time Algebraic Riccati Equations (Version 2.0)", SLICOT
//! Working Note 1999-14), written from the definitions in SLICOT's `BB01AD` (the examples that
//! need no data file): the CARE `0 = Q + AᵀX + XA − X B R⁻¹ Bᵀ X` in factored form
//! `Q = Cᵀ W C`, with the exact solution where the collection gives one.
//!
//! Numbering as in the collection: group 1 parameter-free fixed size, group 2 parameter
//! dependent fixed size, group 3 parameter-free scalable, group 4 parameter-dependent scalable.
//! Not generated: 1.3–1.6, 2.9, 4.4 (they read data files).

#![allow(dead_code)]

use nalgebra::DMatrix;

/// One CARE of the collection.
pub struct Example {
    /// `"2.3 (eps = 1e6)"` and the like.
    pub name: String,
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub q: DMatrix<f64>,
    pub r: DMatrix<f64>,
    /// The exact solution the collection documents (1.1, 1.2, 2.1, 2.3–2.6, 3.2).
    pub x: Option<DMatrix<f64>>,
}

fn m(rows: usize, cols: usize, v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(rows, cols, v)
}

fn example(
    name: String,
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    w: DMatrix<f64>,
    r: DMatrix<f64>,
    x: Option<DMatrix<f64>>,
) -> Example {
    let q = c.transpose() * w * &c;
    let q = 0.5 * (&q + q.transpose());
    Example {
        name,
        a,
        b,
        q,
        r,
        x,
    }
}

/// Laub 1979, Ex. 1.
pub fn ex1_1() -> Example {
    example(
        "1.1".into(),
        m(2, 2, &[0.0, 1.0, 0.0, 0.0]),
        m(2, 1, &[0.0, 1.0]),
        DMatrix::identity(2, 2),
        m(2, 2, &[1.0, 0.0, 0.0, 2.0]),
        DMatrix::identity(1, 1),
        Some(m(2, 2, &[2.0, 1.0, 1.0, 2.0])),
    )
}

/// Laub 1979, Ex. 2: uncontrollable-unobservable data.
pub fn ex1_2() -> Example {
    let t = 1.0 + 2f64.sqrt();
    example(
        "1.2".into(),
        m(2, 2, &[4.0, 3.0, -4.5, -3.5]),
        m(2, 1, &[1.0, -1.0]),
        DMatrix::identity(2, 2),
        m(2, 2, &[9.0, 6.0, 6.0, 4.0]),
        DMatrix::identity(1, 1),
        Some(m(2, 2, &[9.0 * t, 6.0 * t, 6.0 * t, 4.0 * t])),
    )
}

/// Arnold/Laub 1984, Ex. 1: (A, B) unstabilisable as eps → 0 (default eps = 1e-6).
pub fn ex2_1(eps: f64) -> Example {
    let t = (1.0 + eps * eps).sqrt();
    let x11 = (1.0 + t) / eps / eps;
    let x12 = 1.0 / (2.0 + t);
    let tt = eps * x12;
    let x22 = (1.0 - tt) * (1.0 + tt) / 4.0;
    example(
        format!("2.1 (eps = {eps:e})"),
        m(2, 2, &[1.0, 0.0, 0.0, -2.0]),
        m(2, 1, &[eps, 0.0]),
        m(1, 2, &[1.0, 1.0]),
        DMatrix::identity(1, 1),
        DMatrix::identity(1, 1),
        Some(m(2, 2, &[x11, x12, x12, x22])),
    )
}

/// Arnold/Laub 1984, Ex. 3: control weighting singular as eps → 0 (default eps = 1e-8).
pub fn ex2_2(eps: f64) -> Example {
    example(
        format!("2.2 (eps = {eps:e})"),
        m(2, 2, &[-0.1, 0.0, 0.0, -0.02]),
        m(2, 2, &[0.1, 0.0, 0.001, 0.01]),
        m(1, 2, &[10.0, 100.0]),
        DMatrix::identity(1, 1),
        m(2, 2, &[1.0 + eps, 1.0, 1.0, 1.0]),
        None,
    )
}

/// Kenney/Laub/Wette 1989, Ex. 2: ill-conditioned as eps → ∞ (default eps = 1e6).
pub fn ex2_3(eps: f64) -> Example {
    let t = (1.0 + 2.0 * eps).sqrt();
    example(
        format!("2.3 (eps = {eps:e})"),
        m(2, 2, &[0.0, eps, 0.0, 0.0]),
        m(2, 1, &[0.0, 1.0]),
        DMatrix::identity(2, 2),
        DMatrix::identity(2, 2),
        DMatrix::identity(1, 1),
        Some(m(2, 2, &[t / eps, 1.0, 1.0, t])),
    )
}

/// Bai/Qian 1994: ill-conditioned Hamiltonian as eps → 0 (default eps = 1e-7).
pub fn ex2_4(eps: f64) -> Example {
    let t = eps + 1.0;
    let x11 = (2.0 * t + 2f64.sqrt() * ((t * t + 1.0).sqrt() + eps)) / 2.0;
    let x21 = x11 / (x11 - t);
    example(
        format!("2.4 (eps = {eps:e})"),
        m(2, 2, &[t, 1.0, 1.0, t]),
        DMatrix::identity(2, 2),
        DMatrix::identity(2, 2),
        m(2, 2, &[eps * eps, 0.0, 0.0, eps * eps]),
        DMatrix::identity(2, 2),
        Some(m(2, 2, &[x11, x21, x21, x11])),
    )
}

/// Laub 1992: H∞ problem, Hamiltonian eigenvalues ±eps ± i (default eps = 0: on the axis).
/// `Q` is indefinite.
pub fn ex2_5(eps: f64) -> Example {
    example(
        format!("2.5 (eps = {eps:e})"),
        m(2, 2, &[3.0 - eps, 1.0, 4.0, 2.0 - eps]),
        m(2, 1, &[1.0, 1.0]),
        DMatrix::identity(2, 2),
        m(
            2,
            2,
            &[
                4.0 * eps - 11.0,
                2.0 * eps - 5.0,
                2.0 * eps - 5.0,
                2.0 * eps - 2.0,
            ],
        ),
        DMatrix::identity(1, 1),
        Some(m(2, 2, &[2.0, 1.0, 1.0, 1.0])),
    )
}

/// Petkov et al. 1987: increasingly badly scaled Hamiltonian as eps → ∞ (default eps = 1e6).
pub fn ex2_6(eps: f64) -> Example {
    let v = DMatrix::from_fn(3, 3, |i, j| if i == j { 1.0 / 3.0 } else { -2.0 / 3.0 });
    let a = &v * DMatrix::from_diagonal(&nalgebra::dvector![eps, 2.0 * eps, 3.0 * eps]) * &v;
    let e2 = eps * eps;
    let xd = nalgebra::dvector![
        e2 + (e2 * e2 + 1.0).sqrt(),
        2.0 * e2 + (4.0 * e2 * e2 + eps).sqrt(),
        3.0 * e2 + eps * (9.0 * e2 + 1.0).sqrt()
    ];
    let x = &v * DMatrix::from_diagonal(&xd) * &v;
    example(
        format!("2.6 (eps = {eps:e})"),
        a,
        DMatrix::identity(3, 3),
        v,
        DMatrix::from_diagonal(&nalgebra::dvector![1.0 / eps, 1.0, eps]),
        eps * DMatrix::identity(3, 3),
        Some(x),
    )
}

/// Chow/Kokotovic 1976: magnetic tape control system (default eps = 1e-6).
pub fn ex2_7(eps: f64) -> Example {
    let mut a = DMatrix::zeros(4, 4);
    a[(0, 1)] = 0.4;
    a[(1, 2)] = 0.345;
    a[(2, 1)] = -0.524 / eps;
    a[(2, 2)] = -0.465 / eps;
    a[(2, 3)] = 0.262 / eps;
    a[(3, 3)] = -1.0 / eps;
    let mut b = DMatrix::zeros(4, 1);
    b[(3, 0)] = 1.0 / eps;
    let mut c = DMatrix::zeros(2, 4);
    c[(0, 0)] = 1.0;
    c[(1, 2)] = 1.0;
    example(
        format!("2.7 (eps = {eps:e})"),
        a,
        b,
        c,
        DMatrix::identity(2, 2),
        DMatrix::identity(1, 1),
        None,
    )
}

/// Arnold/Laub 1984, Ex. 2: poor separation of the closed-loop spectrum as eps → 0 (default
/// eps = 1e-6).
pub fn ex2_8(eps: f64) -> Example {
    let a = m(
        4,
        4,
        &[
            -eps, 1.0, 0.0, 0.0, //
            -1.0, -eps, 0.0, 0.0, //
            0.0, 0.0, eps, 1.0, //
            0.0, 0.0, -1.0, eps,
        ],
    );
    example(
        format!("2.8 (eps = {eps:e})"),
        a,
        DMatrix::from_element(4, 1, 1.0),
        DMatrix::from_element(1, 4, 1.0),
        DMatrix::identity(1, 1),
        DMatrix::identity(1, 1),
        None,
    )
}

/// Laub 1979, Ex. 4: string of `l` high-speed vehicles, n = 2l − 1 (default l = 20).
pub fn ex3_1(l: usize) -> Example {
    let n = 2 * l - 1;
    let mut a = DMatrix::zeros(n, n);
    let mut b = DMatrix::zeros(n, l);
    let mut c = DMatrix::zeros(l - 1, n);
    for i in 1..=n {
        if i % 2 == 1 {
            a[(i - 1, i - 1)] = -1.0;
            b[(i - 1, i.div_ceil(2) - 1)] = 1.0;
        } else {
            a[(i - 1, i - 2)] = 1.0;
            a[(i - 1, i)] = -1.0;
            c[(i / 2 - 1, i - 1)] = 1.0;
        }
    }
    example(
        format!("3.1 (l = {l}, n = {n})"),
        a,
        b,
        c,
        10.0 * DMatrix::identity(l - 1, l - 1),
        DMatrix::identity(l, l),
        None,
    )
}

/// Laub 1979, Ex. 5: circulant matrices, exact circulant solution (default n = 64).
pub fn ex3_2(n: usize) -> Example {
    let a = DMatrix::from_fn(n, n, |i, j| {
        let d = (i + n - j) % n;
        if d == 0 {
            -2.0
        } else if d == 1 || d == n - 1 {
            1.0
        } else {
            0.0
        }
    });
    let theta = 2.0 * std::f64::consts::PI / n as f64;
    let d: Vec<f64> = (0..n)
        .map(|i| {
            let c = (theta * i as f64).cos();
            -2.0 + 2.0 * c + (5.0 + 4.0 * c * (c - 2.0)).sqrt()
        })
        .collect();
    let col: Vec<f64> = (0..n)
        .map(|j| {
            (0..n)
                .map(|i| d[i] * (theta * (i * j) as f64).cos())
                .sum::<f64>()
                / n as f64
        })
        .collect();
    let x = DMatrix::from_fn(n, n, |i, j| col[(i + n - j) % n]);
    example(
        format!("3.2 (n = {n})"),
        a,
        DMatrix::identity(n, n),
        DMatrix::identity(n, n),
        DMatrix::identity(n, n),
        DMatrix::identity(n, n),
        Some(x),
    )
}

/// Laub 1979, Ex. 6: ill-conditioned Riccati equation (defaults n = 21, q = r = 1).
pub fn ex4_1(n: usize, q: f64, r: f64) -> Example {
    let a = DMatrix::from_fn(n, n, |i, j| if j == i + 1 { 1.0 } else { 0.0 });
    let mut b = DMatrix::zeros(n, 1);
    b[(n - 1, 0)] = 1.0;
    let mut c = DMatrix::zeros(1, n);
    c[(0, 0)] = 1.0;
    example(
        format!("4.1 (n = {n}, q = {q:e}, r = {r:e})"),
        a,
        b,
        c,
        m(1, 1, &[q]),
        m(1, 1, &[r]),
        None,
    )
}

/// The integral of the hat function `i` (1-based, nodes `k / (n + 1)`) over `[lo, hi]`, as
/// `BB01AD` computes it.
fn hat_integral(i: usize, n: usize, lo: f64, hi: f64) -> f64 {
    let h1 = (n + 1) as f64;
    let fi = i as f64;
    let b1 = ((fi - 1.0) / h1).max(lo);
    let b2 = ((fi + 1.0) / h1).min(hi);
    if b1 >= b2 {
        return 0.0;
    }
    let mut v = b2 - b1;
    let t = b2.min(fi / h1);
    if b1 < t {
        v += h1 * (t * t - b1 * b1) / 2.0;
        v += fi * (b1 - t);
    }
    let t = b1.max(fi / h1);
    if t < b2 {
        v -= h1 * (b2 * b2 - t * t) / 2.0;
        v -= fi * (t - b2);
    }
    v
}

/// Solves `M X = Y` for the tridiagonal `M` (diagonal `d`, off-diagonal `e`) by elimination.
fn tridiagonal_solve(d: f64, e: f64, y: &DMatrix<f64>) -> DMatrix<f64> {
    let n = y.nrows();
    let mut x = y.clone();
    let mut diag = vec![d; n];
    for i in 1..n {
        let l = e / diag[i - 1];
        diag[i] = d - l * e;
        for j in 0..x.ncols() {
            let prev = x[(i - 1, j)];
            x[(i, j)] -= l * prev;
        }
    }
    for j in 0..x.ncols() {
        x[(n - 1, j)] /= diag[n - 1];
        for i in (0..n - 1).rev() {
            let next = x[(i + 1, j)];
            x[(i, j)] = (x[(i, j)] - e * next) / diag[i];
        }
    }
    x
}

/// Rosen/Wang 1992: LQ control of 1-D heat flow, finite elements of order `n` (defaults
/// n = 100, a = 0.01, b = c = 1, control on [0.2, 0.3], observation on [0.2, 0.3]).
pub fn ex4_2(n: usize, a_coef: f64, b_coef: f64, c_coef: f64) -> Example {
    let h1 = (n + 1) as f64;
    let t = -a_coef * h1;
    let stiffness = DMatrix::from_fn(n, n, |i, j| {
        if i == j {
            2.0 * t
        } else if i + 1 == j || j + 1 == i {
            -t
        } else {
            0.0
        }
    });
    let (gd, ge) = (4.0 / (6.0 * h1), 1.0 / (6.0 * h1));
    let a = tridiagonal_solve(gd, ge, &stiffness);
    let bv = DMatrix::from_fn(n, 1, |i, _| b_coef * hat_integral(i + 1, n, 0.2, 0.3));
    let b = tridiagonal_solve(gd, ge, &bv);
    let c = DMatrix::from_fn(1, n, |_, j| c_coef * hat_integral(j + 1, n, 0.2, 0.3));
    example(
        format!("4.2 (n = {n}, a = {a_coef:e})"),
        a,
        b,
        c,
        DMatrix::identity(1, 1),
        DMatrix::identity(1, 1),
        None,
    )
}

/// Hench et al. 1995: `l` coupled springs, dashpots and masses, n = 2l (defaults l = 30,
/// mu = 4, delta = 4, kappa = 1).
pub fn ex4_3(l: usize, mu: f64, delta: f64, kappa: f64) -> Example {
    let n = 2 * l;
    let mut a = DMatrix::zeros(n, n);
    for i in 0..l {
        a[(i, l + i)] = 1.0;
        a[(l + i, l + i)] = -delta / mu;
    }
    let t = kappa / mu;
    a[(l, 0)] = -t;
    a[(l, 1)] = t;
    a[(n - 1, l - 2)] = t;
    a[(n - 1, l - 1)] = -t;
    for i in 2..l {
        // 1-based rows L + I, columns I − 1, I, I + 1.
        a[(l + i - 1, i - 1)] = -2.0 * t;
        a[(l + i - 1, i)] = t;
        a[(l + i - 1, i - 2)] = t;
    }
    let mut b = DMatrix::zeros(n, 2);
    b[(l, 0)] = 1.0 / mu;
    b[(n - 1, 1)] = -1.0 / mu;
    example(
        format!("4.3 (l = {l}, n = {n})"),
        a,
        b,
        DMatrix::identity(n, n),
        DMatrix::identity(n, n),
        DMatrix::identity(2, 2),
        None,
    )
}
