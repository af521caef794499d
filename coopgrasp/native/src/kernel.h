/* The native per-tick control path of coopgrasp: plain C99, no Python in this file.
 *
 * Every quantity is a double (counts and indices too), so that Python can read and write the
 * whole channel through numpy views by field name (the table in module.c gives the offsets).
 * The arithmetic follows the Python reference classes operation by operation (same order,
 * no fused multiply-add, the same libm), so that results agree to rounding.
 */
#ifndef CG_KERNEL_H
#define CG_KERNEL_H

#define CG_MAXJ 24    /* joints of one kinematic tree (universe excluded) */
#define CG_MAXQ 48    /* configuration size (a continuous joint takes two) */
#define CG_MAXF 96    /* frames of one tree */
#define CG_MAXA 8     /* actuated joints */
#define CG_MAXE 12    /* IK rows: task (<= 6) + closure equations */
#define CG_MAXC 4     /* loop closures */
#define CG_MAXT 4     /* trajectory terms (a sum) */
#define CG_MAXW 16    /* waypoints of one term */
#define CG_MAXD 64    /* sensor latency line, samples */
#define CG_NOISE 1024 /* one block of standard-normal noise (as the Python model draws it) */

/* joint kinds, Pinocchio's 1-DOF joints */
#define CG_REVOLUTE 0   /* angle q about axis */
#define CG_PRISMATIC 1  /* displacement q along axis */
#define CG_CONTINUOUS 2 /* (cos, sin) about axis: two configuration entries, one velocity */

typedef struct {
    double njoints, nq, nv, nframes;
    double parent[CG_MAXJ]; /* parent joint index, -1 = universe */
    double kind[CG_MAXJ];
    double idx_q[CG_MAXJ], idx_v[CG_MAXJ];
    double axis[CG_MAXJ][3];
    double R[CG_MAXJ][9]; /* placement in the parent joint's frame, row-major rotation */
    double p[CG_MAXJ][3];
    double fparent[CG_MAXF]; /* joint a frame hangs on, -1 = universe */
    double fR[CG_MAXF][9];
    double fp[CG_MAXF][3];
} cg_tree;

/* joint placements (world = the tree's root frame) at one configuration */
typedef struct {
    double R[CG_MAXJ][9];
    double p[CG_MAXJ][3];
    double w[CG_MAXJ][3]; /* joint axis in the world */
} cg_pose;

void cg_tree_placements(const cg_tree *t, const double *q, cg_pose *out);
void cg_frame_placement(const cg_tree *t, const cg_pose *ps, int f, double R[9], double p[3]);
/* LOCAL_WORLD_ALIGNED frame Jacobian: 6 x nv, row-major, linear rows then angular */
void cg_frame_jacobian(const cg_tree *t, const cg_pose *ps, int f, double *J);
void cg_log3(const double R[9], double out[3]);

/* ---------------------------------------------------------------------------------------- */

typedef struct {
    /* sensor (FlexiForce state, latency line, noise cursor) */
    double filtered, play, last_n, loaded, counts;
    double noise_pos;  /* next unread sample of the noise block */
    double need_noise; /* set when the block ran out: Python draws the next one */
    double line[CG_MAXD], line_pos;
    /* admittance */
    double integral, error0, last_error;
    /* kinematics: warm start, and the IK error left by the last solve */
    double kin_q[CG_MAXQ];
    double err_valid, err_q[CG_MAXQ], err_target[3], err[CG_MAXE];
    /* joint PID */
    double q_d[CG_MAXA], dq_d[CG_MAXA], pid_int[CG_MAXA];
    /* outputs of the last tick */
    double force, offset, xd[3], xc[3], cmd[CG_MAXA > 3 ? CG_MAXA : 3];
    double ik_ok, ik_residual, ik_closure, ik_iterations;
    /* the supervisor's memory of the reading (Supervisor.sense, for check_stuck): the last
       fresh reading (NaN: none yet), whether it has ever changed, since when (s) it has this
       value and X_r then (m); copied to and from the supervisor at every hand-over */
    double mem_force, mem_changed, mem_t, mem_offset;
    double why; /* why the last tick was handed back (a CG_WHY_ code) */
} cg_state;

typedef struct {
    double dt, robot;
    /* sensor: 0 ideal, 1 flexiforce_a201, 2 the robot's own calibrated reading (hardware) */
    double sensor_kind, range, full_scale, linearity, hysteresis, drift, noise_n, blend, levels,
        vref, delay;
    /* the unit's sensitivity x the session's repeatability; the drift memory's decay per tick
       while unloaded (exp(-dt / drift_recovery_s)) */
    double sens_gain, drift_recover;
    /* the lab's calibration (sensors/flexiforce.py calibrated): cal_n coefficients of the
       load(reading) polynomial, lowest degree first (0: uncalibrated), minus cal_offset */
    double cal_n, cal_c[4], cal_offset;
    /* admittance */
    double force_ref, gain, alpha, offset_limit;
    /* trajectory: a sum of terms; kind 0 waypoints, 1 sinusoid */
    double n_terms, term_kind[CG_MAXT];
    double wp_n[CG_MAXT], wp_linear[CG_MAXT], wp_t[CG_MAXT][CG_MAXW], wp_p[CG_MAXT][CG_MAXW][3];
    double sin_axis[CG_MAXT][3], sin_center[CG_MAXT][3], sin_amp[CG_MAXT], sin_freq[CG_MAXT],
        sin_phase[CG_MAXT], sin_start[CG_MAXT], sin_ramp[CG_MAXT];
    double approach[3];
    /* supervisor limits */
    double sat_limit, max_force, neg_limit, max_step, has_box, box_lo[3], box_hi[3], joint_margin,
        vel_scale;
    double max_offset;                          /* the supervisor's |X_r| limit (m) */
    double stuck_time, stuck_moved, stuck_floor; /* check_stuck's s, m and N */
    double n_meas, sup_lower[CG_MAXA], sup_upper[CG_MAXA], sup_vel[CG_MAXA];
    /* motion: 0 ee_position (X_c to the backend), 1 joint_pid */
    double motion_kind, tip_offset[3];
    /* tracking IK */
    double n_act, act[CG_MAXA], base_p[3], base_RT[9], has_R, target_R[9], tol, max_iter;
    double lower[CG_MAXQ], upper[CG_MAXQ];
    double n_pas, pas[CG_MAXQ]; /* passive joints (q indices), solved by the closure */
    double n_pos, pos_idx[3], n_rot, rot_idx[3], ee_frame;
    double n_closure, cl_a[CG_MAXC], cl_b[CG_MAXC], cl_n[CG_MAXC], cl_axes[CG_MAXC][3];
    /* PID */
    double kp[CG_MAXA], kd[CG_MAXA], ki[CG_MAXA], int_limit;
} cg_params;

/* arrays outside the channel (numpy buffers), bound once before the loop */
enum {
    CG_IN_Q,      /* reading: measured q (rad) */
    CG_IN_DQ,     /* reading: measured dq (rad/s) */
    CG_IN_TAU,    /* reading: applied torques (N*m) */
    CG_IN_EE,     /* reading: fingertip position (world, m) */
    CG_IN_TOFF,   /* the robot's X_d offset (fault events) */
    CG_IN_NOISE,  /* the noise block */
    CG_IO_PREV,   /* supervisor: last X_c sent */
    CG_OUT_FORCE, /* the loop's forces[i] */
    CG_OUT_OFFSET,
    CG_OUT_XD,
    CG_OUT_XC,
    CG_H_Q, /* History rows: base pointer + row stride */
    CG_H_DQ,
    CG_H_TAU,
    CG_H_QD,
    CG_H_X,
    CG_H_FTRUE,
    CG_H_XR,
    CG_H_FREF,
    CG_H_ERR,
    CG_NSLOTS
};

/* why a tick was handed back to Python (state untouched) */
enum {
    CG_WHY_NONE,
    CG_WHY_UNBOUND,
    CG_WHY_NOISE,
    CG_WHY_FORCE,
    CG_WHY_OFFSET,
    CG_WHY_COMMAND,
    CG_WHY_IK,
    CG_WHY_JOINTS,
    CG_WHY_STUCK
};

typedef struct {
    cg_state s;
    cg_params p;
    cg_tree tree;
    double *slot[CG_NSLOTS];
    long stride[CG_NSLOTS]; /* row stride in doubles (History slots) */
    long bound;             /* bit mask of the slots set */
} cg_channel;

/* One tick of one robot: returns 1 (done, state and outputs written) or 0 (handed back; nothing
 * changed, s.why says why). k: the History row; t: time (s); force_in: the true force (N), or
 * for sensor kind 2 the robot's own reading (N; the true force is then unknown: NaN). */
int cg_tick(cg_channel *c, long k, double t, double force_in);

/* the pieces, exposed for the per-component equivalence tests */
double cg_flexiforce(const cg_params *p, cg_state *s, double f_true, double noise);
int cg_admittance(const cg_params *p, cg_state *s, double force, double *offset);
void cg_trajectory(const cg_params *p, double t, double out[3]);
int cg_ik(const cg_params *p, const cg_tree *tree, cg_state *s, const double target_w[3],
          const double *seed_act, double *q_act);

/* Closure solve for the passive joints, actuated fixed (Kinematics._close): q in place;
 * returns the closure residual (m). */
double cg_close(const cg_params *p, const cg_tree *tree, double *q);

/* /tf of m ticks: for each row of actuated q (m x n_act), the full q from the warm start q0
 * (closure solved), then parent^-1 * child of each frame pair: out is m x npairs x 7
 * (translation, then quaternion x y z w as Eigen converts the rotation). */
void cg_tf_batch(const cg_params *p, const cg_tree *tree, const double *q0, const double *q_act,
                 int m, const double *pairs, int npairs, double *out);

/* ideal backend (the paper's spring model): the object translates in the span of the
 * approaches, `basis` its orthonormal rows (nb <= 3), proj[i][k] = approach_i . basis_k */
typedef struct {
    double n, dt, blend, mass, damping, object_fixed, stiffness, present, nb;
    double basis[3][3], obj_s[3], obj_v[3];
    double initial_object[3], external[3], obj[3];
    double approach[CG_MAXA][3], proj[CG_MAXA][3], half_width[CG_MAXA];
    double ee[CG_MAXA][3], cmd[CG_MAXA][3], depth[CG_MAXA], force[CG_MAXA];
    double *ee_out[CG_MAXA]; /* each reading's ee_position_m (numpy), bound once */
} cg_ideal;

void cg_ideal_step(cg_ideal *b);

#endif
