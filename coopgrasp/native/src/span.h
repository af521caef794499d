/* A span of whole ticks in one call: every robot's compiled tick, the History rows the loop
 * writes, and the backend's step (MuJoCo's, or the ideal backend's spring model), for as long
 * as the Python loop's own work would be a no-op.
 *
 * The Python loop (pipeline/runner.py) hands a span the ticks from k0 while: every robot runs
 * native (no fault, no stop, nothing to clear), the declared events are quiet (their triggers'
 * times and force conditions, below), and the truth check would change nothing. The span stops
 * before the first tick where any of that is no longer so, or where a robot's tick hands back,
 * and the Python loop runs that tick as always. Plain C99; MuJoCo is called through the
 * function pointers Python found in the loaded libmujoco (its signature `void(const mjModel*,
 * mjData*)`), so no MuJoCo header is needed to build this.
 */
#ifndef CG_SPAN_H
#define CG_SPAN_H

#include <setjmp.h>

#include "kernel.h"

#define CG_MAXR 8   /* robots in one span */
#define CG_MAXEV 16 /* event conditions of each kind */

/* backends a span steps */
#define CG_BACKEND_MUJOCO 0
#define CG_BACKEND_IDEAL 1

typedef void (*cg_mj_fn)(const void *model, void *data);
typedef void (*cg_mj_error_fn)(const char *message);

/* why a span ended */
enum {
    CG_SPAN_END,      /* it reached k_end */
    CG_SPAN_EVENT,    /* a declared event may act at the next tick */
    CG_SPAN_TRUTH,    /* the truth check would change state or record at the next tick */
    CG_SPAN_HANDBACK, /* a robot's tick handed back (nothing of that tick was kept) */
    CG_SPAN_DIVERGED, /* MuJoCo reset the state after a divergence (the tick was done) */
    CG_SPAN_UNBOUND,  /* not every array was bound */
    CG_SPAN_MJERROR,    /* MuJoCo raised an error in its step (the tick was recorded): `error` */
    CG_SPAN_INTERRUPTED /* `interrupted` said so (a signal): between ticks, or in a tick's steps */
};

/* between ticks, and every CG_SIGNAL_STEPS physics steps of a tick: nonzero ends the span
 * (the binding's is PyErr_CheckSignals, so Ctrl-C is honoured whatever a tick costs) */
typedef int (*cg_interrupted_fn)(void);
#define CG_SIGNAL_STEPS 1024

/* arrays bound once (float64 unless named) */
enum {
    CG_SP_FORCES,  /* the loop's measured forces (n) */
    CG_SP_XD,      /* the loop's X_d buffer (n x 3) */
    CG_SP_XC,      /* the loop's X_c buffer (n x 3) */
    CG_SP_ARENA,   /* MjData's arrays, one view (backends/mujoco.py _arena) */
    CG_SP_GATHER,  /* the readings, gathered from the arena */
    CG_SP_TAU,     /* the readings' applied torques (all robots) */
    CG_SP_TORQUE,  /* the torques commanded (all robots, clipped) */
    CG_SP_EFFORT,  /* their limits (N*m) */
    CG_SP_EE,      /* the readings' fingertip positions (n x 3) */
    CG_SP_CTRL,    /* MjData.ctrl */
    CG_SP_SENSOR,  /* MjData.sensordata */
    CG_SP_HFORCE,  /* History: force (rows x n) */
    CG_SP_HXD,     /* x_d (rows x n x 3) */
    CG_SP_HXC,     /* x_c (rows x n x 3) */
    CG_SP_HOBJ,    /* object (rows x 3) */
    CG_SP_HQUAT,   /* object_quat (rows x 4) */
    CG_SP_HNORMAL, /* contact_normal (rows x n) */
    CG_SP_HTANG,   /* contact_tangential (rows x n) */
    CG_SP_NDOUBLE
};
enum {
    CG_SP_HWALL, /* History: wall_ns (int64) */
    CG_SP_HBUSY, /* busy_ns */
    CG_SP_HTNS,  /* t_ns */
    CG_SP_NINT64
};

typedef struct {
    double n, period_ns, start_ns, rows;
    double backend; /* CG_BACKEND_* */
    /* declared events: quiet while t - time_start < time_after, and while
       (every force > force_above) == force_flag, for each condition */
    double n_time, time_start[CG_MAXEV], time_after[CG_MAXEV];
    double n_force, force_above[CG_MAXEV], force_flag[CG_MAXEV];
    /* the truth check (pipeline/truth.py), its state as of the span's start */
    double truth, grasped, holding, stopped, contact_n, lost_n, lost_s;
    double max_force[CG_MAXR], over[CG_MAXR], touched[CG_MAXR];
    double low_since[CG_MAXR]; /* NaN: None */
    /* MuJoCo: steps per tick, the gather's layout, robot i's motors [motor_at[i], [i+1]) */
    double steps_per_tick, n_gather, n_motor, motor_at[CG_MAXR + 1];
    double g_ee, g_pos, g_quat, g_force, g_slots, n_slots, contacts_adr[CG_MAXR];
    double approach[CG_MAXR][3], tip_offset[CG_MAXR][3];
    /* in and out: each reading's force_true_n (N) */
    double force_true[CG_MAXR];
    /* out */
    double status; /* CG_SPAN_* */
} cg_span_params;

typedef struct {
    cg_span_params p;
    double *d[CG_SP_NDOUBLE];
    long long *i64[CG_SP_NINT64];
    long *gather_idx; /* intp */
    int *bad_qacc;    /* MjData.warning[mjWARN_BADQACC].number */
    cg_mj_fn step, step1, step2;
    const void *model;
    void *data;
    cg_ideal *ideal; /* the ideal backend's state (backends/ideal.py), its readings bound */
    cg_channel *channel[CG_MAXR];
    long bound_d, bound_i, bound_other;
    /* libmujoco's mju_user_error: while a span runs, an error returns to it (longjmp) and
       ends it, as the bindings turn one into an exception (MuJoCo's default would exit) */
    cg_mj_error_fn *user_error;
    cg_interrupted_fn interrupted; /* NULL: never */
    jmp_buf jump;
    char error[256];
} cg_span;

/* Ticks [k0, k1) of the loop, k1 <= k_end: returns k1 (p.status says why it stopped). */
long cg_run_span(cg_span *s, long k0, long k_end);

/* the float64 slots every backend needs (the loop's buffers and the History's columns) */
#define CG_SP_COMMON                                                                          \
    ((1L << CG_SP_FORCES) | (1L << CG_SP_XD) | (1L << CG_SP_XC) | (1L << CG_SP_HFORCE) |       \
     (1L << CG_SP_HXD) | (1L << CG_SP_HXC) | (1L << CG_SP_HOBJ) | (1L << CG_SP_HQUAT) |        \
     (1L << CG_SP_HNORMAL) | (1L << CG_SP_HTANG))

#endif
