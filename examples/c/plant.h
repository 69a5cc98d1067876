/* The paper's 2-DoF manipulator (SPEC §3), the plant the CI closed loops run on:
   M(q) qdd + C(q, qd) qd + F_d qd + F_s(qd) = tau, x = [q1, q2, qd1, qd2],
   xdot = f(x) + g(x) u with f = [qd; M^-1 (-(C + F_d) qd - F_s(qd))], g = [0; M^-1]. */
#ifndef PP_PLANT_H
#define PP_PLANT_H
#include <math.h>

static void pp_plant_xdot(const double x[4], const double u[2], double xd[4]) {
    const double p1 = 3.4743, p2 = 0.196, p3 = 0.242, fd1 = 5.3, fd2 = 1.1, fs1 = 8.45, fs2 = 2.35;
    double c2 = cos(x[1]), h = p3 * sin(x[1]);
    double m11 = p1 + 2.0 * p3 * c2, m12 = p2 + p3 * c2, m22 = p2;
    double det = p1 * p2 - p2 * p2 - p3 * p3 * c2 * c2;
    double i11 = m22 / det, i12 = -m12 / det, i22 = m11 / det;
    /* -(C + F_d) qd - F_s(qd), C = [[-h qd2, -h (qd1 + qd2)], [h qd1, 0]] */
    double r1 = -(-h * x[3] + fd1) * x[2] - (-h * (x[2] + x[3])) * x[3] - fs1 * tanh(x[2]);
    double r2 = -(h * x[2]) * x[2] - fd2 * x[3] - fs2 * tanh(x[3]);
    xd[0] = x[2];
    xd[1] = x[3];
    xd[2] = (i11 * r1 + i12 * r2) + (i11 * u[0] + i12 * u[1]);
    xd[3] = (i12 * r1 + i22 * r2) + (i12 * u[0] + i22 * u[1]);
}

/* One classical RK4 step of the plant over dt with the input held. */
static void pp_plant_rk4(double x[4], const double u[2], double dt) {
    double k1[4], k2[4], k3[4], k4[4], s[4];
    int i;
    pp_plant_xdot(x, u, k1);
    for (i = 0; i < 4; i++) s[i] = x[i] + k1[i] * (0.5 * dt);
    pp_plant_xdot(s, u, k2);
    for (i = 0; i < 4; i++) s[i] = x[i] + k2[i] * (0.5 * dt);
    pp_plant_xdot(s, u, k3);
    for (i = 0; i < 4; i++) s[i] = x[i] + k3[i] * dt;
    pp_plant_xdot(s, u, k4);
    for (i = 0; i < 4; i++) x[i] += (k1[i] + (k2[i] + k3[i]) * 2.0 + k4[i]) * (dt / 6.0);
}
#endif
