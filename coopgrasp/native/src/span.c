/* Whole ticks in one call (span.h): the Python loop's tick, operation by operation, for the
 * ticks where its Python-only parts (events, truth check, supervisor) would do nothing. */
#include "span.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static long long now_ns(void) { /* time.perf_counter_ns() on Linux */
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

/* EventDrain.declared would do nothing at time t (forces: the last tick's, as it sees them) */
static int events_quiet(const cg_span_params *p, double t, const double *forces) {
    int n = (int)p->n;
    for (int e = 0; e < (int)p->n_time; e++)
        if (t - p->time_start[e] >= p->time_after[e]) return 0;
    for (int e = 0; e < (int)p->n_force; e++) {
        int above = 1;
        for (int i = 0; i < n; i++)
            if (!(forces[i] > p->force_above[e])) above = 0;
        if (above != (p->force_flag[e] != 0.0)) return 0;
    }
    return 1;
}

/* TruthCheck.check would change nothing and record nothing at time t */
static int truth_quiet(const cg_span_params *p, double t) {
    int n = (int)p->n;
    if (p->grasped == 0.0) {
        int all = 1;
        for (int i = 0; i < n; i++)
            if (!(p->force_true[i] > p->contact_n)) all = 0;
        if (all) return 0;
    }
    for (int i = 0; i < n; i++) {
        double f = p->force_true[i];
        if (f > p->max_force[i]) {
            if (p->over[i] == 0.0) return 0;
        } else if (p->over[i] != 0.0) {
            return 0;
        }
        if (f > p->contact_n) {
            if (p->touched[i] == 0.0 || !isnan(p->low_since[i])) return 0;
        } else if (f < p->lost_n && p->touched[i] != 0.0 && p->grasped != 0.0 &&
                   p->holding != 0.0 && p->stopped == 0.0) {
            if (isnan(p->low_since[i])) return 0;
            if (t - p->low_since[i] >= p->lost_s - 1e-12) return 0;
        }
    }
    return 1;
}

/* the true contacts of robot i (backends/mujoco.py tip_contacts): normal and friction (N) */
static void span_contact(const cg_span *s, int i, double *normal, double *tangential) {
    const cg_span_params *p = &s->p;
    int slots = (int)p->n_slots, width = 3 * slots;
    const double *f = s->d[CG_SP_GATHER] + (long)p->g_slots + (long)i * width;
    int several = 0;
    for (int k = 1; k < slots; k++)
        if (f[3 * k] != 0.0) several = 1;
    if (!several) {
        *normal = fabs(f[0]);
        *tangential = sqrt(f[1] * f[1] + f[2] * f[2]);
        return;
    }
    const double *sd = s->d[CG_SP_SENSOR] + (long)p->contacts_adr[i];
    double fn_sum = 0.0, sx = 0.0, sy = 0.0, sz = 0.0;
    for (int k = 0; k < slots; k++) {
        if (!(f[3 * k] != 0.0)) continue;
        const double *c = sd + 9 * k;
        double fn = c[0], f1 = c[1], f2 = c[2], nx = c[3], ny = c[4], nz = c[5];
        double ax = c[6], ay = c[7], az = c[8];
        double bx = ny * az - nz * ay, by = nz * ax - nx * az, bz = nx * ay - ny * ax;
        fn_sum += fabs(fn);
        sx += f1 * ax + f2 * bx;
        sy += f1 * ay + f2 * by;
        sz += f1 * az + f2 * bz;
    }
    *normal = fn_sum;
    *tangential = sqrt(sx * sx + sy * sy + sz * sz);
}

/* the readings after a step (MujocoBackend._refresh): gather, torques, fingertips, forces */
static void span_refresh(cg_span *s) {
    cg_span_params *p = &s->p;
    int n = (int)p->n, nm = (int)p->n_motor, ng = (int)p->n_gather;
    const double *arena = s->d[CG_SP_ARENA];
    double *g = s->d[CG_SP_GATHER], *ee = s->d[CG_SP_EE];
    for (int m = 0; m < ng; m++) g[m] = arena[s->gather_idx[m]];
    memcpy(s->d[CG_SP_TAU], s->d[CG_SP_TORQUE], nm * sizeof(double));
    const double *raw = g + (long)p->g_ee, *force = g + (long)p->g_force;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < 3; j++) ee[3 * i + j] = raw[3 * i + j] + p->tip_offset[i][j];
        const double *f = force + 3 * i, *a = p->approach[i];
        double v = f[0] * a[0] + f[1] * a[1] + f[2] * a[2];
        p->force_true[i] = v > 0.0 ? v : 0.0; /* an FSR reads compression only */
    }
}

static _Thread_local cg_span *cg_running; /* the span whose MuJoCo call is under way */

static void on_mujoco_error(const char *message) {
    cg_span *s = cg_running;
    if (!s) { /* not in a span (the hook is restored after each): MuJoCo's own default */
        fprintf(stderr, "MuJoCo error: %s\n", message);
        exit(EXIT_FAILURE);
    }
    snprintf(s->error, sizeof s->error, "%s", message);
    longjmp(s->jump, 1);
}

/* MujocoBackend.step: the torques held over the control period, then the readings;
 * 1 done, 0 diverged, -1 MuJoCo raised an error (s->error), -2 interrupted */
static int mujoco_step(cg_span *s) {
    const cg_span_params *p = &s->p;
    memcpy(s->d[CG_SP_CTRL], s->d[CG_SP_TORQUE], (size_t)p->n_motor * sizeof(double));
    if (setjmp(s->jump)) return -1;
    s->step2(s->model, s->data);
    long steps = (long)p->steps_per_tick;
    for (long m = 1; m < steps; m++) {
        if (m % CG_SIGNAL_STEPS == 0 && s->interrupted && s->interrupted()) return -2;
        s->step(s->model, s->data);
    }
    s->step1(s->model, s->data);
    if (*s->bad_qacc) return 0;
    span_refresh(s);
    return 1;
}

/* backend.command(i, cmd) of robot i's compiled tick */
static void command(cg_span *s, int i, const cg_channel *c) {
    const cg_span_params *p = &s->p;
    if ((int)p->backend == CG_BACKEND_IDEAL) { /* IdealBackend.command: the X_c target */
        memcpy(s->ideal->cmd[i], c->s.cmd, 3 * sizeof(double));
        return;
    }
    double *torque = s->d[CG_SP_TORQUE];
    const double *effort = s->d[CG_SP_EFFORT];
    int first = (int)p->motor_at[i];
    for (int m = first; m < (int)p->motor_at[i + 1]; m++) { /* MujocoBackend.command */
        double v = c->s.cmd[m - first], e = effort[m];
        if (v < -e) v = -e; /* np.maximum then np.minimum: NaN passes through */
        if (v > e) v = e;
        torque[m] = v;
    }
}

/* the loop's measure(r): the object's pose and each true contact, into History row r */
static void measure(cg_span *s, long r) {
    const cg_span_params *p = &s->p;
    int n = (int)p->n;
    double *ho = s->d[CG_SP_HOBJ] + 3 * r, *hq = s->d[CG_SP_HQUAT] + 4 * r;
    double *normal = s->d[CG_SP_HNORMAL] + r * n, *tangential = s->d[CG_SP_HTANG] + r * n;
    if ((int)p->backend == CG_BACKEND_IDEAL) { /* no rotation, a frictionless spring */
        memcpy(ho, s->ideal->obj, 3 * sizeof(double));
        hq[0] = hq[1] = hq[2] = 0.0;
        hq[3] = 1.0;
        for (int i = 0; i < n; i++) {
            normal[i] = p->force_true[i];
            tangential[i] = 0.0;
        }
        return;
    }
    const double *g = s->d[CG_SP_GATHER];
    memcpy(ho, g + (long)p->g_pos, 3 * sizeof(double));
    memcpy(hq, g + (long)p->g_quat, 4 * sizeof(double));
    for (int i = 0; i < n; i++) span_contact(s, i, normal + i, tangential + i);
}

/* backend.step(): 1 done, 0 diverged, -1 an error (s->error) */
static int backend_step(cg_span *s) {
    cg_span_params *p = &s->p;
    if ((int)p->backend == CG_BACKEND_IDEAL) {
        cg_ideal_step(s->ideal);
        for (int i = 0; i < (int)p->n; i++) p->force_true[i] = s->ideal->force[i];
        return 1;
    }
    return mujoco_step(s);
}

static int bound(const cg_span *s) {
    const cg_span_params *p = &s->p;
    int n = (int)p->n;
    if (n < 1 || n > CG_MAXR || !s->bound_other || s->bound_i != (1L << CG_SP_NINT64) - 1)
        return 0;
    long need = (int)p->backend == CG_BACKEND_IDEAL ? CG_SP_COMMON : (1L << CG_SP_NDOUBLE) - 1;
    if ((s->bound_d & need) != need) return 0;
    if ((int)p->backend == CG_BACKEND_IDEAL ? !s->ideal : !s->user_error) return 0;
    for (int i = 0; i < n; i++)
        if (!s->channel[i]) return 0;
    return 1;
}

long cg_run_span(cg_span *s, long k0, long k_end) {
    cg_span_params *p = &s->p;
    int n = (int)p->n;
    if (!bound(s)) {
        p->status = CG_SPAN_UNBOUND;
        return k0;
    }
    long rows = (long)p->rows;
    long long period = (long long)p->period_ns, start = (long long)p->start_ns;
    double *forces = s->d[CG_SP_FORCES], *xd = s->d[CG_SP_XD], *xc = s->d[CG_SP_XC];
    cg_state saved[CG_MAXR]; /* each robot's state before this tick (a hand-back undoes) */
    double prev[CG_MAXR][3];
    int mujoco = (int)p->backend == CG_BACKEND_MUJOCO;
    p->status = CG_SPAN_END;
    s->error[0] = 0;
    cg_mj_error_fn previous = NULL;
    if (mujoco) {
        previous = *s->user_error;
        *s->user_error = on_mujoco_error;
        cg_running = s;
    }
    long k;
    for (k = k0; k < k_end; k++) {
        if (k > k0 && s->interrupted && s->interrupted()) { /* tick k0: the loop's own check */
            p->status = CG_SPAN_INTERRUPTED;
            break;
        }
        long long tick_ns = now_ns();
        long r = k % rows;
        long long t_ns = k * period;
        double t = (double)t_ns * 1e-9;
        if (!events_quiet(p, t, forces)) {
            p->status = CG_SPAN_EVENT;
            break;
        }
        if (p->truth != 0.0 && !truth_quiet(p, t)) {
            p->status = CG_SPAN_TRUTH;
            break;
        }
        s->i64[CG_SP_HWALL][r] = tick_ns - start;
        int i;
        for (i = 0; i < n; i++) { /* each robot's compiled tick, then backend.command */
            cg_channel *c = s->channel[i];
            saved[i] = c->s;
            memcpy(prev[i], c->slot[CG_IO_PREV], sizeof prev[i]);
            if (!cg_tick(c, r, t, p->force_true[i])) break;
            forces[i] = c->s.force;
            command(s, i, c);
        }
        if (i < n) { /* undo the robots before it: the Python loop runs this tick whole */
            for (int j = 0; j < i; j++) {
                s->channel[j]->s = saved[j];
                memcpy(s->channel[j]->slot[CG_IO_PREV], prev[j], sizeof prev[j]);
            }
            p->status = CG_SPAN_HANDBACK;
            break;
        }
        measure(s, r); /* then History.record */
        s->i64[CG_SP_HTNS][r] = t_ns;
        memcpy(s->d[CG_SP_HFORCE] + r * n, forces, n * sizeof(double));
        memcpy(s->d[CG_SP_HXD] + r * 3 * n, xd, 3 * n * sizeof(double));
        memcpy(s->d[CG_SP_HXC] + r * 3 * n, xc, 3 * n * sizeof(double));
        int stepped = backend_step(s);
        if (stepped <= 0) {
            p->status = stepped == -2 ? CG_SPAN_INTERRUPTED
                        : stepped     ? CG_SPAN_MJERROR
                                      : CG_SPAN_DIVERGED;
            k++;
            break;
        }
        s->i64[CG_SP_HBUSY][r] = now_ns() - tick_ns;
    }
    if (mujoco) {
        *s->user_error = previous;
        cg_running = NULL;
    }
    return k;
}
