/* Latency and stack of one controller step (docs/PERFORMANCE.md):

     pp_timing SETTINGS [STEPS]

   Runs the robot loop (pp_controller_step, the paper's manipulator integrated by RK4 with
   the torque held) for STEPS periods of 1 ms (default 10^6) as repeated 100 s runs from
   x0 = [0.4, 1.1, 0, 0] (the horizon the loop is checked over; each run starts a fresh
   controller), learning off (final weights) and on (from W0), and times each
   pp_controller_step call with CLOCK_MONOTONIC: median, p99, p99.9, max. The stack high-water mark of the step (and of
   pp_controller_init) is measured by running them on a thread whose stack this program
   painted with a pattern, then finding the deepest word that changed. */
#define _GNU_SOURCE
#include <pthread.h>
#include <stdalign.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "plant.h"
#include "prescribed_embedded.h"

#define LIST_MAX 4096
#define STACK_BYTES (1 << 20)
#define PAINT 0xA5u

static alignas(64) unsigned char storage[1 << 17];
static double list[LIST_MAX];
static size_t len;

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e9 + ts.tv_nsec;
}

/* CPU time of this thread: a step preempted by another process does not count. */
static double cpu_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e9 + ts.tv_nsec;
}

static int cpu_clock;

static PpController *make(bool learning) {
    PpController *c = NULL;
    PpErrorInfo e;
    if (pp_controller_init(storage, sizeof storage, list, len, learning, !learning, &c, &e) != PP_STATUS_OK) {
        fprintf(stderr, "init: %s (entry %lld)\n", pp_status_name(e.status), (long long)e.index);
        return NULL;
    }
    return c;
}

/* The robot loop; `lat` (may be NULL) receives each step's latency in ns. */
static int run(PpController *c, long steps, double *lat) {
    double x[4] = {0.4, 1.1, 0.0, 0.0}, u[2];
    for (long i = 0; i < steps; i++) {
        double t0 = lat ? (cpu_clock ? cpu_ns() : now_ns()) : 0.0;
        PpStatus s = pp_controller_step(c, i * 1e-3, x, 1e-3, u);
        if (lat) lat[i] = (cpu_clock ? cpu_ns() : now_ns()) - t0;
        if (s != PP_STATUS_OK) {
            PpErrorInfo e;
            pp_controller_last_error(c, &e);
            fprintf(stderr, "step at t = %g s: %s (index %lld)\n", i * 1e-3, pp_status_name(s), (long long)e.index);
            return 1;
        }
        pp_plant_rk4(x, u, 1e-3);
    }
    return 0;
}

struct job { unsigned char *stack; bool learning; long steps; int status; uintptr_t sp; };

static long lowest_touched(const unsigned char *stack) {
    for (long i = 0; i < STACK_BYTES; i++)
        if (stack[i] != PAINT) return i;
    return STACK_BYTES;
}

/* Builds the controller, then repaints the stack below this frame and runs the steps: the
   deepest changed byte below `sp` is the steps' stack use. */
static void *stack_job(void *arg) {
    struct job *j = arg;
    PpController *c = make(j->learning);
    volatile unsigned char probe = 0;
    j->sp = (uintptr_t)&probe;
    size_t below = (size_t)(j->sp - (uintptr_t)j->stack) - 256;
    memset(j->stack, PAINT, below);
    j->status = c ? run(c, j->steps, NULL) : 1;
    return NULL;
}

/* `init` bytes: from the thread's start to the deepest byte init touched; `step` bytes:
   below the frame that calls the steps. */
static int stack_use(bool learning, long steps, long *init, long *step) {
    struct job j = {aligned_alloc(4096, STACK_BYTES), learning, steps, 1, 0};
    pthread_attr_t attr;
    pthread_t th;
    if (!j.stack) return 1;
    memset(j.stack, PAINT, STACK_BYTES);
    pthread_attr_init(&attr);
    pthread_attr_setstack(&attr, j.stack, STACK_BYTES);
    if (pthread_create(&th, &attr, stack_job, &j) != 0) return 1;
    pthread_join(th, NULL);
    long low = lowest_touched(j.stack);
    *step = (long)(j.sp - ((uintptr_t)j.stack + low));
    free(j.stack);
    *init = -1; /* init alone: init_use() */
    return j.status;
}

static void *init_job(void *arg) {
    struct job *j = arg;
    j->status = make(j->learning) ? 0 : 1;
    return NULL;
}

static long init_use(bool learning) {
    struct job j = {aligned_alloc(4096, STACK_BYTES), learning, 0, 1, 0};
    pthread_attr_t attr;
    pthread_t th;
    if (!j.stack) return -1;
    memset(j.stack, PAINT, STACK_BYTES);
    pthread_attr_init(&attr);
    pthread_attr_setstack(&attr, j.stack, STACK_BYTES);
    if (pthread_create(&th, &attr, init_job, &j) != 0) return -1;
    pthread_join(th, NULL);
    long use = STACK_BYTES - lowest_touched(j.stack);
    free(j.stack);
    return j.status ? -1 : use;
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s SETTINGS [STEPS]\n", argv[0]);
        return 2;
    }
    long steps = argc > 2 ? atol(argv[2]) : 1000000;
    FILE *f = fopen(argv[1], "r");
    if (!f) return 2;
    while (len < LIST_MAX && fscanf(f, "%lf", &list[len]) == 1) len++;
    fclose(f);
    if (pp_controller_size() > sizeof storage) return 2;
    double *lat = malloc(sizeof(double) * steps);
    if (!lat || steps < 1000) return 2;
    printf("controller storage: %zu bytes (align %zu)\n", pp_controller_size(), pp_controller_align());
    printf("| clock | learning | steps | median (ns) | p99 (ns) | p99.9 (ns) | max (ns) |\n|---|---|---|---|---|---|---|\n");
    for (int k = 0; k < 4; k++) {
        int learning = k % 2;
        cpu_clock = k / 2;
        for (long done = 0; done < steps; done += 100000) {
            long m = steps - done < 100000 ? steps - done : 100000;
            PpController *c = make(learning);
            if (!c || run(c, m, lat + done)) return 1;
        }
        qsort(lat, steps, sizeof(double), cmp);
        printf("| %s | %s | %ld | %.0f | %.0f | %.0f | %.0f |\n", cpu_clock ? "thread CPU" : "monotonic",
               learning ? "on" : "off", steps, lat[steps / 2],
               lat[(long)(0.99 * steps)], lat[(long)(0.999 * steps)], lat[steps - 1]);
    }
    /* 3000 steps: the buffer fills (25 points by t = 2.4 s) with its power iterations. */
    long init, off, on;
    if (stack_use(false, 3000, &init, &off) || stack_use(true, 3000, &init, &on)) return 1;
    printf("stack high-water mark of pp_controller_step over 3000 steps: learning off %ld bytes, on %ld bytes; "
           "pp_controller_init (whole thread): %ld bytes\n", off, on, init_use(true));
    free(lat);
    return 0;
}
