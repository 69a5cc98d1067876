/* The paper's pp controller on a robot, from the file `cargo xtask run --export-embedded`
   wrote: load it, build the controller in static storage, then at each 1 kHz period read
   the state, step, write the torque. The robot supplies the three functions below. */
#include <stdio.h>
#include "prescribed_embedded.h"

void read_state(double x[4]);          /* q1, q2, qd1, qd2 */
void write_command(const double u[2]); /* joint torques */
void wait_period(void);                /* until the next 1 ms tick */

static _Alignas(64) unsigned char storage[1 << 17];
static double list[4096];

int pp_run(const char *path, long periods) {
    size_t n = 0;
    FILE *f = fopen(path, "r");
    if (!f) return 1;
    while (n < 4096 && fscanf(f, "%lf", &list[n]) == 1) n++;
    fclose(f);
    PpController *c;
    PpErrorInfo e;
    if (pp_controller_size() > sizeof storage ||
        pp_controller_init(storage, sizeof storage, list, n, true, false, &c, &e) != PP_STATUS_OK)
        return 1;
    for (long i = 0; i < periods; i++) {
        double x[4], u[2];
        read_state(x);
        PpStatus s = pp_controller_step(c, i * 1e-3, x, 1e-3, u);
        if (s != PP_STATUS_OK) {
            fprintf(stderr, "pp: %s at t = %g s\n", pp_status_name(s), i * 1e-3);
            return 1;
        }
        write_command(u);
        wait_period();
    }
    return 0;
}
