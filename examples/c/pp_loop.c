/* The pp controller through its C ABI in closed loop with the paper's manipulator, 1 kHz for
   100 s, compared with the Rust simulator's runs (examples/c/run.sh writes both inputs):

     pp_loop SETTINGS REFERENCE

   SETTINGS: the list `cargo xtask run --export-embedded` wrote; REFERENCE: the file the
   `reference` example wrote from it with sim::simulate. Three loops:
   1. frozen at the exported final weights, the input evaluated at each RK4 stage as the
      simulator does: final state and samples within 1e-12 (relative) of the simulator's;
   2. learning from W0 with RK4 on [x; W] as the simulator does (before_step, rates, the
      step check): final state and weights within 1e-12;
   3. learning as on a robot (the shape of a ros2_control update(): read the state, one
      pp_controller_step, write the torque, held over the 1 ms period): no failure over
      100 s (a funnel crossing would be PP_STATUS_BARRIER_CROSSED) and final weights within
      ROBOT_TOLERANCE of the simulator's (explicit Euler and a held input instead of RK4).
   Exit status 0 when all hold, 1 otherwise. */
#include <math.h>
#include <stdalign.h>
#include <stdio.h>
#include <stdlib.h>

#include "plant.h"
#include "prescribed_embedded.h"

#define DT 1e-3
#define STEPS 100000
#define EXACT_TOLERANCE 1e-12
#define ROBOT_TOLERANCE 2e-2
#define LIST_MAX 4096

static alignas(64) unsigned char storage[1 << 17];
static double list[LIST_MAX], ref[LIST_MAX];

static size_t load(const char *path, double *buf, size_t cap) {
    FILE *f = fopen(path, "r");
    size_t n = 0;
    if (!f) return 0;
    while (n < cap && fscanf(f, "%lf", &buf[n]) == 1) n++;
    fclose(f);
    return n;
}

static double rel(const double *a, const double *b, size_t n) {
    double d = 0.0, nb = 0.0;
    for (size_t i = 0; i < n; i++) {
        d += (a[i] - b[i]) * (a[i] - b[i]);
        nb += b[i] * b[i];
    }
    return nb > 0.0 ? sqrt(d / nb) : sqrt(d);
}

static int report(const char *what, PpController *c, PpStatus s, double t) {
    PpErrorInfo e = {0};
    pp_controller_last_error(c, &e);
    fprintf(stderr, "%s at t = %g s: %s (index %lld, time %g, value %g, bound %g)\n", what, t,
            pp_status_name(s), (long long)e.index, e.time, e.value, e.bound);
    return 1;
}

static PpController *make(bool learning, bool final_weights, size_t len) {
    PpController *c = NULL;
    PpErrorInfo e = {0};
    if (pp_controller_size() > sizeof storage || pp_controller_align() > 64) {
        fprintf(stderr, "storage: need %zu bytes aligned to %zu\n", pp_controller_size(), pp_controller_align());
        return NULL;
    }
    PpStatus s = pp_controller_init(storage, sizeof storage, list, len, learning, final_weights, &c, &e);
    if (s != PP_STATUS_OK)
        fprintf(stderr, "init: %s (entry/index %lld, value %g)\n", pp_status_name(s), (long long)e.index, e.value);
    return c;
}

/* 1. Frozen weights, the input at each RK4 stage. */
static int frozen(size_t len, const double *expect, const double *samples) {
    PpController *c = make(false, true, len);
    double x[4] = {0.4, 1.1, 0.0, 0.0}, got[12];
    int k = 0;
    if (!c) return 1;
    for (long i = 0; i < STEPS; i++) {
        double t = i * DT, k1[4], k2[4], k3[4], k4[4], s[4], u[2];
        PpStatus st = pp_controller_control(c, t, x, u);
        pp_plant_xdot(x, u, k1);
        for (int j = 0; j < 4; j++) s[j] = x[j] + k1[j] * (0.5 * DT);
        if (st == PP_STATUS_OK) st = pp_controller_control(c, t + 0.5 * DT, s, u);
        pp_plant_xdot(s, u, k2);
        for (int j = 0; j < 4; j++) s[j] = x[j] + k2[j] * (0.5 * DT);
        if (st == PP_STATUS_OK) st = pp_controller_control(c, t + 0.5 * DT, s, u);
        pp_plant_xdot(s, u, k3);
        for (int j = 0; j < 4; j++) s[j] = x[j] + k3[j] * DT;
        if (st == PP_STATUS_OK) st = pp_controller_control(c, (i + 1) * DT, s, u);
        pp_plant_xdot(s, u, k4);
        if (st != PP_STATUS_OK) return report("frozen loop", c, st, t);
        for (int j = 0; j < 4; j++) x[j] += (k1[j] + (k2[j] + k3[j]) * 2.0 + k4[j]) * (DT / 6.0);
        if (i + 1 == 1000 || i + 1 == 10000 || i + 1 == 50000)
            for (int j = 0; j < 4; j++) got[4 * k + j] = x[j], k += (j == 3);
    }
    double d = rel(x, expect, 4), ds = rel(got, samples, 12);
    printf("frozen  (RK4, input at each stage): final state %.3e, samples %.3e relative to the simulator\n", d, ds);
    return !(d <= EXACT_TOLERANCE && ds <= EXACT_TOLERANCE);
}

/* 2. Learning, RK4 on [x; W] as the simulator. */
static int learning_rk4(size_t len, size_t n, const double *expect_x, const double *expect_w) {
    PpController *c = make(true, false, len);
    double x[4] = {0.4, 1.1, 0.0, 0.0}, w[64], ws[64], k1w[64], k2w[64], k3w[64], k4w[64];
    if (!c || n > 64 || pp_controller_weights(c, w, 64) != n) return 1;
    for (long i = 0; i < STEPS; i++) {
        double t = i * DT, h = DT, k1[4], k2[4], k3[4], k4[4], s[4], u[2], y2 = 0.0;
        PpStatus st = pp_controller_before_step(c, t, x, w, n);
        if (st == PP_STATUS_OK) st = pp_controller_rates(c, t, x, w, n, k1w, u, &y2);
        if (st == PP_STATUS_OK) st = pp_controller_check_step(c, h, y2);
        if (st != PP_STATUS_OK) return report("learning loop", c, st, t);
        pp_plant_xdot(x, u, k1);
        for (size_t j = 0; j < n; j++) ws[j] = w[j] + 0.5 * h * k1w[j];
        for (int j = 0; j < 4; j++) s[j] = x[j] + k1[j] * (0.5 * h);
        st = pp_controller_rates(c, t + 0.5 * h, s, ws, n, k2w, u, NULL);
        pp_plant_xdot(s, u, k2);
        for (size_t j = 0; j < n; j++) ws[j] = w[j] + 0.5 * h * k2w[j];
        for (int j = 0; j < 4; j++) s[j] = x[j] + k2[j] * (0.5 * h);
        if (st == PP_STATUS_OK) st = pp_controller_rates(c, t + 0.5 * h, s, ws, n, k3w, u, NULL);
        pp_plant_xdot(s, u, k3);
        for (size_t j = 0; j < n; j++) ws[j] = w[j] + h * k3w[j];
        for (int j = 0; j < 4; j++) s[j] = x[j] + k3[j] * h;
        if (st == PP_STATUS_OK) st = pp_controller_rates(c, (i + 1) * h, s, ws, n, k4w, u, NULL);
        pp_plant_xdot(s, u, k4);
        if (st != PP_STATUS_OK) return report("learning loop", c, st, t);
        for (int j = 0; j < 4; j++) x[j] += (k1[j] + (k2[j] + k3[j]) * 2.0 + k4[j]) * (h / 6.0);
        for (size_t j = 0; j < n; j++) {
            double v = w[j];
            v += h / 6.0 * k1w[j];
            v += h / 3.0 * k2w[j];
            v += h / 3.0 * k3w[j];
            v += h / 6.0 * k4w[j];
            w[j] = v;
        }
    }
    double dx = rel(x, expect_x, 4), dw = rel(w, expect_w, n);
    printf("learning (RK4 on [x; W]): final state %.3e, final weights %.3e relative to the simulator; %zu points stored\n",
           dx, dw, pp_controller_stored(c));
    return !(dx <= EXACT_TOLERANCE && dw <= EXACT_TOLERANCE);
}

/* 3. The robot: a fake actuator (the plant) and the controller's update() at 1 kHz. */
struct hardware { double x[4], tau[2]; };
static void read_state(const struct hardware *hw, double x[4]) { for (int j = 0; j < 4; j++) x[j] = hw->x[j]; }
static void write_command(struct hardware *hw, const double u[2]) { hw->tau[0] = u[0], hw->tau[1] = u[1]; }
static PpStatus update(PpController *c, struct hardware *hw, double time, double period) {
    double x[4], u[2];
    read_state(hw, x);
    PpStatus s = pp_controller_step(c, time, x, period, u);
    if (s == PP_STATUS_OK) write_command(hw, u);
    return s;
}

static int robot(size_t len, size_t n, const double *expect_w) {
    PpController *c = make(true, false, len);
    struct hardware hw = {{0.4, 1.1, 0.0, 0.0}, {0.0, 0.0}};
    double w[64];
    if (!c || n > 64) return 1;
    for (long i = 0; i < STEPS; i++) {
        PpStatus s = update(c, &hw, i * DT, DT);
        if (s != PP_STATUS_OK) return report("robot loop", c, s, i * DT);
        pp_plant_rk4(hw.x, hw.tau, DT); /* the actuator holds tau over the period */
    }
    pp_controller_weights(c, w, 64);
    double dw = rel(w, expect_w, n);
    printf("robot   (step: Euler, input held): 100 s without a failure, final weights %.3e relative to the simulator's\n", dw);
    return !(dw <= ROBOT_TOLERANCE);
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s SETTINGS REFERENCE\n", argv[0]);
        return 2;
    }
    size_t len = load(argv[1], list, LIST_MAX), nref = load(argv[2], ref, LIST_MAX);
    size_t n = nref > 0 ? (size_t)ref[0] : 0;
    if (len == 0 || n == 0 || nref != 1 + 4 + 12 + 4 + n) {
        fprintf(stderr, "could not read %s (%zu numbers) or %s (%zu numbers)\n", argv[1], len, argv[2], nref);
        return 2;
    }
    int bad = frozen(len, ref + 1, ref + 5);
    bad |= learning_rk4(len, n, ref + 17, ref + 21);
    bad |= robot(len, n, ref + 21);
    printf(bad ? "pp_loop (C): MISMATCH\n" : "pp_loop (C): all loops agree with the simulator\n");
    return bad;
}
