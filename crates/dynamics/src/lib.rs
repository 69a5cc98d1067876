//! Control-affine systems `xdot = f(x) + g(x) u`, references `xdot_r = y(x_r)`, and the
//! Euler–Lagrange 2-DoF manipulator of the paper (SPEC §1, §3).
//!
//! # Systems and references (SPEC §1)
//!
//! A plant is [`ControlAffine<N, M>`]: `xdot = f(x) + g(x) u`, `x ∈ R^N`, `u ∈ R^M`. The
//! tracking controller needs the left inverse
//!
//! ```text
//! g⁺(x) = (g(x)ᵀ g(x))⁻¹ g(x)ᵀ        (M × N, [R1]: the paper prints it N × M)
//! ```
//!
//! provided generically by [`left_inverse`] (with a relative conditioning test,
//! [`LEFT_INVERSE_RCOND_TOL`]) and overridable by a closed form. A [`Reference<N>`] is a
//! trajectory `x_r(t)` with its rate [`Reference::rate`]`(t, x_r)`, which is the autonomous
//! generator `y(x_r)` unless the reference overrides it; the feedforward is
//! `nu = g⁺(x_r)(rate(t, x_r) − f(x_r))`.
//!
//! ```
//! use dynamics::{ControlAffine, Manipulator, PaperReference, Reference};
//!
//! let arm = Manipulator::paper();
//! let xr = PaperReference.x_r(1.0);
//! let y = PaperReference.y(&xr);
//! // Feedforward torque (N·m) that keeps the arm on the reference.
//! let nu = arm.g_plus(&xr)? * (y - arm.f(&xr));
//! assert!((arm.xdot(&xr, &nu) - y).amax() < 1e-12);
//! # Ok::<(), dynamics::Error>(())
//! ```
//!
//! # The manipulator (SPEC §3, paper §5)
//!
//! ```text
//! M(q) q̈ + C(q, q̇) q̇ + F_d q̇ + F_s(q̇) = tau,        x = [q1, q2, q̇1, q̇2]
//! m11 = p1 + 2 p3 cos q2,  m12 = m21 = p2 + p3 cos q2,  m22 = p2
//! c11 = −p3 sin q2 q̇2,  c12 = −p3 sin q2 (q̇1 + q̇2),  c21 = p3 sin q2 q̇1,  c22 = 0
//! F_d = diag(fd1, fd2),  F_s(q̇) = [fs1 tanh q̇1, fs2 tanh q̇2]
//! p = (3.4743, 0.196, 0.242) kg·m²,  fd = (5.3, 1.1) N·m·s/rad,  fs = (8.45, 2.35) N·m
//! ```
//!
//! **\[R3\]** The paper prints `f = [x3, x4, M⁻¹(−C − F_d)[x3, x4] − F_s]`, with the static
//! friction outside `M⁻¹`; that does not follow from the equation of motion. Solving it for
//! `q̈` gives what [`Manipulator`] implements:
//!
//! ```text
//! f(x) = [q̇; M(q)⁻¹(−(C(q, q̇) + F_d) q̇ − F_s(q̇))],   g(x) = [0₂ₓ₂; M(q)⁻¹],   f(0) = 0
//! g⁺(x) = [0₂ₓ₂, M(q)]                                (exact closed form)
//! ```
//!
//! `det M = p1 p2 − p2² − p3² cos² q2 ≥ p1 p2 − p2² − p3² > 0`, so `M` is symmetric positive
//! definite for every `q2` ([`ManipulatorParams::validate`] enforces it); `Ṁ − 2C` is
//! skew-symmetric, so without input the kinetic energy `½ q̇ᵀ M q̇` has rate
//! `−q̇ᵀ F_d q̇ − q̇ᵀ F_s(q̇) ≤ 0`. [`Manipulator::linearisation_at_rest`] gives the
//! linearisation of SPEC §10 \[R7\], checked against the generic central difference
//! [`linearise`].
//!
//! # The reference (SPEC §3)
//!
//! ```text
//! x_r(t) = [0.5 cos 2t, cos t, −sin 2t, −sin t],   y(x_r) = [x_r3, x_r4, −4 x_r1, −x_r2],
//! x_r(0) = [0.5, 1, 0, 0]
//! ```
//!
//! **\[R4\]** The paper writes `y` as a function of `t`; the method needs the autonomous
//! generator `y(x_r)` (the auxiliary state `eta = [e; x_r]` evolves without explicit time).
//! [`PaperReference`] returns the closed form from [`Reference::x_r`] (the default) and the
//! linear oscillator from [`PaperReference::y`] (its [`Reference::rate`] at any time);
//! integrating `y` with [`rk4_reference`] reproduces
//! the closed form.
//!
//! # Linear known-answer problems (SPEC §8)
//!
//! [`LinearSystem`] (`f = A x`, `g = B`) and [`LinearReference`] (`x_r(t) = expm(H t) x0`,
//! `y = H x_r`).
//!
//! # Plant kinds (SPEC §16)
//!
//! Besides the paper's arm, the pendulum, the planar arm and the rigid body each have a plain
//! parameter struct (serde, `Default`, [`NamedParameters`] in the scenario files' addressing
//! form) checked by `validate()` into the plant, which is [`LinearInParameters`];
//! [`LinearSystem`] takes its matrices and names their entries:
//!
//! - [`Pendulum`] (`m l² θ̈ = u − b θ̇ − m g l sin θ`, state `[θ, θ̇]`), parameters `mass`,
//!   `length`, `damping`, `g`;
//! - [`PlanarArm<N, M>`] (`M` revolute links in a vertical plane, horizontal when `g = 0`,
//!   `N = 2 M`), parameters `g`
//!   and `links.K.length`, `links.K.mass`, `links.K.com`, `links.K.inertia`,
//!   `links.K.viscous`, `links.K.coulomb`; with two links and `g = 0` it is [`Manipulator`];
//! - [`Attitude`] (a rigid body, 3-2-1 Euler angles and body rates, body torques), parameters
//!   `inertia.1 … inertia.3`, `products.1 … products.3`;
//! - [`LinearSystem`] (`A`, `B`), parameters `A.i.j`, `B.i.j` (row `i`, column `j`, from 1).
//!
//! # Sums of sinusoids
//!
//! [`SumOfSines`]: `q_rj(t) = Σ_k a_jk sin(ω_jk t + φ_jk)` per joint, `x_r = [q_r; q̇_r]`, in
//! closed form. With two or more frequencies on a joint, `xdot_r` is not a function of `x_r`
//! alone; the reference overrides [`Reference::rate`] (`rate(t, x_r)`, default `y(x_r)`) with
//! the time, and the tracking transform and the feedforward call `rate` with the time of the
//! point they evaluate. See [`Reference`] for what a non-autonomous reference means for the
//! learned value `V(eta)`.

#![deny(clippy::float_cmp)]

mod attitude;
mod error;
mod linear;
mod manipulator;
mod named;
mod parameters;
mod pendulum;
mod planar_arm;
mod reference;
mod sines;
mod system;

pub use attitude::{Attitude, AttitudeParams, ATTITUDE_PARAMETER_NAMES};
pub use error::{Error, Result};
pub use linear::LinearSystem;
pub use manipulator::{Manipulator, ManipulatorParams};
pub use named::NamedParameters;
pub use parameters::{LinearInParameters, MANIPULATOR_PARAMETER_NAMES};
pub use pendulum::{Pendulum, PendulumParams, PENDULUM_PARAMETER_NAMES, PENDULUM_REGRESSION_NAMES};
pub use planar_arm::{
    Link, PlanarArm, PlanarArmParams, MAX_LINKS, PLANAR_ARM_LINK_PARAMETER_NAMES,
    PLANAR_ARM_LINK_REGRESSION_NAMES,
};
pub use reference::{rk4_reference, LinearReference, PaperReference, RK4_MAX_STEPS};
pub use sines::{Sine, SumOfSines};
pub use system::{
    left_inverse, linearise, ControlAffine, ModelKey, Reference, LEFT_INVERSE_RCOND_TOL,
};
