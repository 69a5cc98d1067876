//! The plant model, the reference, the running cost and the basis, in the arithmetic of the
//! host crates (`dynamics`, `ppf`, `control`, `critic`) so that results agree to round-off.

use crate::error::{Error, Quantity, Result};
use crate::settings::{Basis, Cost, Plant, MAX_EXPONENT};

/// `x_r(t) = [0.5 cos 2t, cos t, -sin 2t, -sin t]` (SPEC §3, the closed form of the oscillator
/// `y(x_r) = [x_r3, x_r4, -4 x_r1, -x_r2]` from `[0.5, 1, 0, 0]`).
#[must_use]
pub fn reference(t: f64) -> [f64; 4] {
    let (s1, c1) = libm::sincos(t);
    let (s2, c2) = libm::sincos(2.0 * t);
    [0.5 * c2, c1, -s2, -s1]
}

/// `y(x_r)`.
pub(crate) fn reference_rate(x_r: &[f64; 4]) -> [f64; 4] {
    [x_r[2], x_r[3], -4.0 * x_r[0], -x_r[1]]
}

impl Plant {
    /// `M(q2)` (row-major).
    #[must_use]
    pub fn mass_matrix(&self, q2: f64) -> [[f64; 2]; 2] {
        let c2 = libm::cos(q2);
        let m12 = self.p[1] + self.p[2] * c2;
        [[self.p[0] + 2.0 * self.p[2] * c2, m12], [m12, self.p[1]]]
    }

    /// `M(q2)^-1` (row-major), with the determinant formed as the host does.
    #[must_use]
    pub fn mass_matrix_inverse(&self, q2: f64) -> [[f64; 2]; 2] {
        let m = self.mass_matrix(q2);
        let c2 = libm::cos(q2);
        let det = self.p[0] * self.p[1] - self.p[1] * self.p[1] - self.p[2] * self.p[2] * c2 * c2;
        [
            [m[1][1] / det, -m[0][1] / det],
            [-m[1][0] / det, m[0][0] / det],
        ]
    }

    /// `f(x) = [qd; M^-1 (-(C + F_d) qd - F_s(qd))]` (SPEC §3 \[R3\]).
    #[must_use]
    pub fn f(&self, x: &[f64; 4]) -> [f64; 4] {
        let (q2, qd) = (x[1], [x[2], x[3]]);
        let h = self.p[2] * libm::sin(q2);
        // -(C + F_d), C = [[-h qd2, -h (qd1 + qd2)], [h qd1, 0]].
        let a = [
            [-(-h * qd[1] + self.fd[0]), -(-h * (qd[0] + qd[1]) + 0.0)],
            [-(h * qd[0] + 0.0), -(0.0 + self.fd[1])],
        ];
        let fs = [
            self.fs[0] * libm::tanh(qd[0]),
            self.fs[1] * libm::tanh(qd[1]),
        ];
        let rhs = [
            (a[0][0] * qd[0] + a[0][1] * qd[1]) - fs[0],
            (a[1][0] * qd[0] + a[1][1] * qd[1]) - fs[1],
        ];
        let mi = self.mass_matrix_inverse(q2);
        [
            qd[0],
            qd[1],
            mi[0][0] * rhs[0] + mi[0][1] * rhs[1],
            mi[1][0] * rhs[0] + mi[1][1] * rhs[1],
        ]
    }
}

/// One barrier term `-ln(1 - (s/b)^2)` for `|s| < b`, as `ppf`'s `barrier_parts`: the
/// `ln_1p` form near 0, the gap form `g = (b - |s|) / b` near the bound.
fn barrier(s: f64, b: f64) -> f64 {
    let a = libm::fabs(s);
    let r = s / b;
    if 2.0 * a < b {
        -libm::log1p(-(r * r))
    } else {
        let g = (b - a) / b;
        -(libm::log(g) + libm::log1p(1.0 - g))
    }
}

/// The state cost `r(eta, 0, t)`: `e^T Q e`, or `P(eta, t)` of SPEC §2 with the error funnel
/// checked first, then the reference barrier.
///
/// # Errors
/// [`Error::BarrierCrossed`] (index 1..=4 error, 5..=8 reference) on or outside a bound;
/// [`Error::NonFinite`] (`Cost`) for a non-finite result.
pub fn state_cost(cost: &Cost, e: &[f64; 4], x_r: &[f64; 4], t: f64) -> Result<f64> {
    let v = match cost {
        Cost::Quadratic { q } => {
            // (e^T Q) e, as nalgebra's `e.transpose() * q * e`.
            let mut v = 0.0;
            for j in 0..4 {
                let mut c = 0.0;
                for i in 0..4 {
                    c += e[i] * q[i][j];
                }
                v += c * e[j];
            }
            v
        }
        Cost::Prescribed {
            rho,
            alpha,
            k,
            reference,
        } => {
            let mut b = [0.0; 4];
            for i in 0..4 {
                b[i] = alpha[i] * rho[i].value(t);
                if libm::fabs(e[i]) >= b[i] {
                    return Err(Error::BarrierCrossed {
                        index: i + 1,
                        time: t,
                        value: e[i],
                        bound: b[i],
                    });
                }
            }
            let mut sum = 0.0;
            for i in 0..4 {
                sum += k[i] * barrier(e[i], b[i]);
            }
            let mut sum_r = 0.0;
            if let Some(rb) = reference {
                for i in 0..4 {
                    b[i] = rb.beta[i] * rb.rho[i].value(t);
                    if libm::fabs(x_r[i]) >= b[i] {
                        return Err(Error::BarrierCrossed {
                            index: i + 5,
                            time: t,
                            value: x_r[i],
                            bound: b[i],
                        });
                    }
                }
                for i in 0..4 {
                    sum_r += rb.h[i] * barrier(x_r[i], b[i]);
                }
            }
            sum + sum_r
        }
    };
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::NonFinite {
            what: Quantity::Cost,
            index: 0,
            time: t,
        })
    }
}

impl<const NF: usize> Basis<NF> {
    /// The Jacobian `dPhi/deta` (row `k` = feature `k`, `n` rows used) into `jac`.
    pub(crate) fn jacobian(&self, eta: &[f64; 8], jac: &mut [[f64; 8]; NF]) {
        const E: usize = MAX_EXPONENT as usize + 1;
        let mut pw = [[1.0; E]; 8];
        for d in 0..8 {
            for a in 1..E {
                pw[d][a] = pw[d][a - 1] * eta[d];
            }
        }
        for k in 0..self.n {
            let ex = &self.exponents[k];
            let row = &mut jac[k];
            for d in 0..8 {
                let a = ex[d] as usize;
                if a == 0 {
                    row[d] = 0.0;
                    continue;
                }
                let mut v = self.scales[k] * a as f64 * pw[d][a - 1];
                for j in 0..8 {
                    if j != d {
                        v *= pw[j][ex[j] as usize];
                    }
                }
                row[d] = v;
            }
        }
    }

    /// `Phi(eta)` (`n` entries used), for tests.
    #[must_use]
    pub fn features(&self, eta: &[f64; 8]) -> [f64; NF] {
        let mut out = [0.0; NF];
        for (k, o) in out.iter_mut().enumerate().take(self.n) {
            let mut v = self.scales[k];
            for d in 0..8 {
                for _ in 0..self.exponents[k][d] {
                    v *= eta[d];
                }
            }
            *o = v;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Jacobian against central differences of `Phi` (exact to ~1e-9 for these
    /// quartic features at |eta| <= 1.5).
    #[test]
    fn jacobian_is_the_derivative_of_the_features() {
        let b = Basis::<23>::paper().unwrap_or_else(|_| unreachable!());
        let mut jac = [[0.0; 8]; 23];
        for k in 0..20 {
            let eta: [f64; 8] =
                core::array::from_fn(|d| 1.5 * libm::sin(1.3 * (k * 8 + d) as f64 + 0.4));
            b.jacobian(&eta, &mut jac);
            for d in 0..8 {
                let h = 1e-6;
                let (mut p, mut m) = (eta, eta);
                p[d] += h;
                m[d] -= h;
                let (fp, fm) = (b.features(&p), b.features(&m));
                for i in 0..23 {
                    let fd = (fp[i] - fm[i]) / (2.0 * h);
                    assert!(
                        (fd - jac[i][d]).abs() <= 1e-7 * (1.0 + jac[i][d].abs()),
                        "feature {i}, eta_{d}"
                    );
                }
            }
        }
    }

    /// The barrier term is `-ln(1 - (s/b)^2)` on both of its branches, even, and finite up to
    /// the bound.
    #[test]
    fn barrier_is_the_log_barrier() {
        for k in 1..200 {
            let s = 0.999_999 * f64::from(k) / 200.0;
            let exact = -libm::log(1.0 - s * s);
            assert!((barrier(s, 1.0) - exact).abs() <= 1e-9 * exact.max(1e-300) + 1e-15);
            assert!(barrier(-s, 1.0).to_bits() == barrier(s, 1.0).to_bits());
        }
        assert!(barrier(1.0 - f64::EPSILON, 1.0).is_finite());
    }
}
