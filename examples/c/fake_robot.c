/* The robot pp_minimal.c runs on in CI: the paper's manipulator integrated by RK4 over each
   1 ms period with the commanded torque held. `fake_robot SETTINGS` runs 100 s; exit status
   0 when the controller reported no failure (a funnel crossing would be one). */
#include <stdio.h>
#include "plant.h"

int pp_run(const char *path, long periods);

static double x[4] = {0.4, 1.1, 0.0, 0.0}, tau[2];

void read_state(double out[4]) { for (int i = 0; i < 4; i++) out[i] = x[i]; }
void write_command(const double u[2]) { tau[0] = u[0]; tau[1] = u[1]; }
void wait_period(void) { pp_plant_rk4(x, tau, 1e-3); }

int main(int argc, char **argv) {
    if (argc != 2) return 2;
    int s = pp_run(argv[1], 100000);
    printf("pp_minimal on the fake robot: %s, final state %g %g %g %g\n", s ? "FAILED" : "100 s, no failure", x[0], x[1], x[2], x[3]);
    return s;
}
