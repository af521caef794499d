/* The native per-tick control path (see kernel.h). Each function names the Python reference
 * it follows; the comments say where the order of operations matters. */
#include "kernel.h"

#include <float.h>
#include <math.h>
#include <string.h>

/* Python's min(a, b) and max(a, b): the first argument unless the second compares less
 * (greater); numpy's minimum/maximum agree with them on finite values */
static inline double py_min(double a, double b) { return b < a ? b : a; }
static inline double py_max(double a, double b) { return b > a ? b : a; }

/* ---- kinematic tree (Pinocchio's forwardKinematics / computeJointJacobians) ------------- */

static void mat_mul(const double A[9], const double B[9], double C[9]) {
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            C[3 * r + c] = A[3 * r] * B[c] + A[3 * r + 1] * B[3 + c] + A[3 * r + 2] * B[6 + c];
}

static void mat_vec(const double A[9], const double v[3], double out[3]) {
    for (int r = 0; r < 3; r++) out[r] = A[3 * r] * v[0] + A[3 * r + 1] * v[1] + A[3 * r + 2] * v[2];
}

/* rotation by angle (c = cos, s = sin) about a unit axis; exact for the coordinate axes */
static void axis_rotation(const double a[3], double c, double s, double R[9]) {
    if (a[0] == 1.0 && a[1] == 0.0 && a[2] == 0.0) {
        double M[9] = {1, 0, 0, 0, c, -s, 0, s, c};
        memcpy(R, M, sizeof M);
    } else if (a[0] == 0.0 && a[1] == 1.0 && a[2] == 0.0) {
        double M[9] = {c, 0, s, 0, 1, 0, -s, 0, c};
        memcpy(R, M, sizeof M);
    } else if (a[0] == 0.0 && a[1] == 0.0 && a[2] == 1.0) {
        double M[9] = {c, -s, 0, s, c, 0, 0, 0, 1};
        memcpy(R, M, sizeof M);
    } else { /* Rodrigues: c I + s [a]x + (1 - c) a a^T */
        double k = 1.0 - c;
        R[0] = c + k * a[0] * a[0];
        R[1] = k * a[0] * a[1] - s * a[2];
        R[2] = k * a[0] * a[2] + s * a[1];
        R[3] = k * a[1] * a[0] + s * a[2];
        R[4] = c + k * a[1] * a[1];
        R[5] = k * a[1] * a[2] - s * a[0];
        R[6] = k * a[2] * a[0] - s * a[1];
        R[7] = k * a[2] * a[1] + s * a[0];
        R[8] = c + k * a[2] * a[2];
    }
}

void cg_tree_placements(const cg_tree *t, const double *q, cg_pose *out) {
    static const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    static const double Z[3] = {0, 0, 0};
    int nj = (int)t->njoints;
    for (int j = 0; j < nj; j++) {
        int par = (int)t->parent[j];
        const double *PR = par < 0 ? I : out->R[par];
        const double *Pp = par < 0 ? Z : out->p[par];
        double A[9], b[3];
        mat_mul(PR, t->R[j], A);
        mat_vec(PR, t->p[j], b);
        for (int i = 0; i < 3; i++) b[i] += Pp[i];
        const double *ax = t->axis[j];
        int iq = (int)t->idx_q[j];
        int kind = (int)t->kind[j];
        mat_vec(A, ax, out->w[j]);
        if (kind == CG_PRISMATIC) {
            memcpy(out->R[j], A, sizeof A);
            double d = q[iq];
            for (int i = 0; i < 3; i++) out->p[j][i] = b[i] + out->w[j][i] * d;
        } else {
            double c, s, Rq[9];
            if (kind == CG_CONTINUOUS) {
                c = q[iq];
                s = q[iq + 1];
            } else {
                c = cos(q[iq]);
                s = sin(q[iq]);
            }
            axis_rotation(ax, c, s, Rq);
            mat_mul(A, Rq, out->R[j]);
            memcpy(out->p[j], b, sizeof b);
        }
    }
}

void cg_frame_placement(const cg_tree *t, const cg_pose *ps, int f, double R[9], double p[3]) {
    int j = (int)t->fparent[f];
    if (j < 0) {
        memcpy(R, t->fR[f], 9 * sizeof(double));
        memcpy(p, t->fp[f], 3 * sizeof(double));
        return;
    }
    mat_mul(ps->R[j], t->fR[f], R);
    mat_vec(ps->R[j], t->fp[f], p);
    for (int i = 0; i < 3; i++) p[i] += ps->p[j][i];
}

static void frame_position(const cg_tree *t, const cg_pose *ps, int f, double p[3]) {
    int j = (int)t->fparent[f];
    if (j < 0) {
        memcpy(p, t->fp[f], 3 * sizeof(double));
        return;
    }
    mat_vec(ps->R[j], t->fp[f], p);
    for (int i = 0; i < 3; i++) p[i] += ps->p[j][i];
}

void cg_frame_jacobian(const cg_tree *t, const cg_pose *ps, int f, double *J) {
    int nv = (int)t->nv;
    memset(J, 0, 6 * nv * sizeof(double));
    double pf[3];
    frame_position(t, ps, f, pf);
    for (int j = (int)t->fparent[f]; j >= 0; j = (int)t->parent[j]) {
        int col = (int)t->idx_v[j];
        const double *w = ps->w[j];
        if ((int)t->kind[j] == CG_PRISMATIC) {
            for (int i = 0; i < 3; i++) J[i * nv + col] = w[i];
        } else {
            double d[3] = {pf[0] - ps->p[j][0], pf[1] - ps->p[j][1], pf[2] - ps->p[j][2]};
            J[0 * nv + col] = w[1] * d[2] - w[2] * d[1];
            J[1 * nv + col] = w[2] * d[0] - w[0] * d[2];
            J[2 * nv + col] = w[0] * d[1] - w[1] * d[0];
            for (int i = 0; i < 3; i++) J[(3 + i) * nv + col] = w[i];
        }
    }
}

/* Pinocchio's log3 (spatial/log.hxx), the same branches */
static void theta_axis(int i0, double val, const double R[9], double *angle, double axis[3]) {
    const double eps = DBL_EPSILON;
    int i1 = (i0 + 1) % 3, i2 = (i0 + 2) % 3;
    double s = sqrt(val + eps + eps * eps) * (R[3 * i2 + i1] >= R[3 * i1 + i2] ? 1.0 : -1.0);
    axis[i0] = s / 2.0;
    axis[i1] = 1.0 / (2.0 * s) * (R[3 * i1 + i0] + R[3 * i0 + i1]);
    axis[i2] = 1.0 / (2.0 * s) * (R[3 * i2 + i0] + R[3 * i0 + i2]);
    double w = 1.0 / (2.0 * s) * (R[3 * i2 + i1] - R[3 * i1 + i2]);
    double n = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    *angle = 2.0 * atan2(n, w);
    for (int i = 0; i < 3; i++) axis[i] /= n;
}

void cg_log3(const double Rin[9], double out[3]) {
    const double eps = DBL_EPSILON;
    const double prec = cbrt(DBL_EPSILON); /* TaylorSeriesExpansion::precision<2>() */
    double R[9];
    { /* renormalize_rotation_matrix: columns 0 and 1 normalised, then re-crossed */
        double c0[3] = {Rin[0], Rin[3], Rin[6]}, c1[3] = {Rin[1], Rin[4], Rin[7]}, c2[3];
        double n0 = sqrt(c0[0] * c0[0] + c0[1] * c0[1] + c0[2] * c0[2]);
        double n1 = sqrt(c1[0] * c1[0] + c1[1] * c1[1] + c1[2] * c1[2]);
        for (int i = 0; i < 3; i++) {
            c0[i] /= n0;
            c1[i] /= n1;
        }
        c2[0] = c0[1] * c1[2] - c0[2] * c1[1];
        c2[1] = c0[2] * c1[0] - c0[0] * c1[2];
        c2[2] = c0[0] * c1[1] - c0[1] * c1[0];
        c0[0] = c1[1] * c2[2] - c1[2] * c2[1];
        c0[1] = c1[2] * c2[0] - c1[0] * c2[2];
        c0[2] = c1[0] * c2[1] - c1[1] * c2[0];
        for (int i = 0; i < 3; i++) {
            R[3 * i] = c0[i];
            R[3 * i + 1] = c1[i];
            R[3 * i + 2] = c2[i];
        }
    }
    double tr = R[0] + R[4] + R[8];
    double cos_value = (tr - 1.0) / 2.0;
    if (cos_value >= -1.0 + prec) {
        double acos_expansion = sqrt(2.0 * (1.0 - cos_value) + eps * eps);
        double theta = tr <= 3.0 - prec ? (tr >= -1.0 + prec ? acos(cos_value) : M_PI - acos_expansion)
                                        : acos_expansion;
        double a[3] = {(R[7] - R[5]) / 2.0, (R[2] - R[6]) / 2.0, (R[3] - R[1]) / 2.0};
        double n2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
        double k = theta >= prec ? theta / sin(theta) : 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0;
        for (int i = 0; i < 3; i++) out[i] = k * a[i];
        return;
    }
    double val[3], th[3], ax[3][3];
    for (int i = 0; i < 3; i++) val[i] = 2.0 * R[4 * i] - tr + 1.0;
    for (int i = 0; i < 3; i++) theta_axis(i, val[i], R, &th[i], ax[i]);
    int pick = val[0] >= val[1] ? (val[0] >= val[2] ? 0 : 2) : (val[1] >= val[2] ? 1 : 2);
    for (int i = 0; i < 3; i++) out[i] = th[pick] * ax[pick][i];
}

/* ---- sensors (sensors/flexiforce.py: flexiforce_step; sensors/ideal.py) ---------------- */

double cg_flexiforce(const cg_params *p, cg_state *s, double f_true, double noise) {
    double range = p->range;
    double f = py_min(py_max(f_true, 0.0), range);
    double x = f / range;
    f = f + p->linearity * range * 4.0 * x * (1.0 - x);
    double band = 0.1 * py_max(f, 0.01 * range);
    double play = py_min(1.0, py_max(-1.0, s->play + (f - s->last_n) / band));
    double element = f;
    f = f * (1.0 - 0.5 * p->hysteresis * play); /* rising (play > 0) reads low: a lagging loop */
    /* the drift's memory decays while unloaded instead of resetting */
    double loaded = element > 1e-3 * range ? s->loaded + p->dt : s->loaded * p->drift_recover;
    f = f * (1.0 + p->drift * log10(1.0 + loaded));
    f = f * p->sens_gain + p->noise_n * noise;
    double filtered = s->filtered + p->blend * (f - s->filtered);
    double volts = py_min(py_max(filtered / p->full_scale * p->vref, 0.0), p->vref);
    double counts = nearbyint(volts / p->vref * p->levels); /* Python's round: half to even */
    double reading = counts / p->levels * p->full_scale;
    s->filtered = filtered;
    s->play = play;
    s->last_n = element;
    s->loaded = loaded;
    s->counts = counts;
    if (p->cal_n > 0) { /* calibrated(): Horner from the highest degree, then the offset */
        double y = 0.0;
        for (int i = (int)p->cal_n - 1; i >= 0; i--) y = y * reading + p->cal_c[i];
        reading = y - p->cal_offset;
    }
    return reading;
}

/* ---- admittance (control/admittance.py: admittance_step) ------------------------------ */

/* returns 0 when the offset limit would clamp (the supervisor's case) */
int cg_admittance(const cg_params *p, cg_state *s, double force, double *offset) {
    double error = p->force_ref - force;
    double error0 = isnan(s->error0) ? error : s->error0;
    double integral = s->integral + error * p->dt;
    double off = p->gain * (integral + p->alpha * (error - error0));
    if (!(fabs(off) <= p->offset_limit)) return 0;
    s->integral = integral;
    s->error0 = error0;
    s->last_error = error;
    *offset = off;
    return 1;
}

/* ---- trajectories (control/trajectory.py) --------------------------------------------- */

static double min_jerk(double s) { return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s); }

static void term_position(const cg_params *p, int m, double t, double out[3]) {
    if ((int)p->term_kind[m] == 0) { /* Waypoints.position */
        int n = (int)p->wp_n[m];
        const double *times = p->wp_t[m];
        int k = 0; /* bisect_right */
        while (k < n && times[k] <= t) k++;
        if (k == 0) {
            memcpy(out, p->wp_p[m][0], 3 * sizeof(double));
        } else if (k == n) {
            memcpy(out, p->wp_p[m][n - 1], 3 * sizeof(double));
        } else {
            double t0 = times[k - 1], t1 = times[k];
            double s = (t - t0) / (t1 - t0);
            double b = p->wp_linear[m] != 0.0 ? s : min_jerk(s);
            for (int i = 0; i < 3; i++)
                out[i] = p->wp_p[m][k - 1][i] * (1.0 - b) + p->wp_p[m][k][i] * b;
        }
        return;
    }
    /* Sinusoid.position */
    double tau = t - p->sin_start[m];
    if (tau <= 0.0) {
        memcpy(out, p->sin_center[m], 3 * sizeof(double));
        return;
    }
    double ramp = p->sin_ramp[m] <= 0.0 ? 1.0 : py_min(1.0, tau / p->sin_ramp[m]);
    double amp = ramp * p->sin_amp[m] * sin(2.0 * M_PI * p->sin_freq[m] * tau + p->sin_phase[m]);
    for (int i = 0; i < 3; i++) out[i] = p->sin_center[m][i] + p->sin_axis[m][i] * amp;
}

void cg_trajectory(const cg_params *p, double t, double out[3]) {
    int n = (int)p->n_terms;
    if (n == 1) { /* a single trajectory writes its position directly */
        term_position(p, 0, t, out);
        return;
    }
    double tmp[3];
    out[0] = out[1] = out[2] = 0.0; /* SumTrajectory: out = 0, out += each term */
    for (int m = 0; m < n; m++) {
        term_position(p, m, t, tmp);
        for (int i = 0; i < 3; i++) out[i] += tmp[i];
    }
}

/* ---- tracking IK with closures (robots/kinematics.py: Kinematics.ik) ----------------- */

typedef struct {
    int n_task, n_rows, nv;
    double J[CG_MAXE][CG_MAXQ];
} ik_work;

/* err = [task error; -closure error] at the placements; returns its norm (_residual) */
static double ik_residual(const cg_params *p, const cg_tree *tree, const cg_pose *ps,
                          const double target[3], double *err) {
    double R[9], x[3];
    int n_pos = (int)p->n_pos, n_rot = (int)p->n_rot;
    cg_frame_placement(tree, ps, (int)p->ee_frame, R, x);
    for (int i = 0; i < n_pos; i++) {
        int a = (int)p->pos_idx[i];
        err[i] = target[a] - x[a];
    }
    int row = n_pos;
    if (n_rot) { /* log3(target_R @ R^T) */
        double M[9], l[3];
        const double *T = p->target_R;
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++)
                M[3 * r + c] = T[3 * r] * R[3 * c] + T[3 * r + 1] * R[3 * c + 1] + T[3 * r + 2] * R[3 * c + 2];
        cg_log3(M, l);
        for (int i = 0; i < n_rot; i++) err[row++] = l[(int)p->rot_idx[i]];
    }
    for (int c = 0; c < (int)p->n_closure; c++) {
        double pa[3], pb[3];
        frame_position(tree, ps, (int)p->cl_a[c], pa);
        frame_position(tree, ps, (int)p->cl_b[c], pb);
        for (int i = 0; i < (int)p->cl_n[c]; i++) {
            int a = (int)p->cl_axes[c][i];
            err[row++] = -(pa[a] - pb[a]);
        }
    }
    double ss = 0.0;
    for (int i = 0; i < row; i++) ss += err[i] * err[i];
    return sqrt(ss);
}

/* [task Jacobian; closure Jacobian] at the placements (_fill_jacobian) */
static void ik_jacobian(const cg_params *p, const cg_tree *tree, const cg_pose *ps, ik_work *w) {
    int nv = w->nv, row = 0;
    double J[6 * CG_MAXQ], Jb[6 * CG_MAXQ];
    cg_frame_jacobian(tree, ps, (int)p->ee_frame, J);
    for (int i = 0; i < (int)p->n_pos; i++, row++)
        memcpy(w->J[row], J + (int)p->pos_idx[i] * nv, nv * sizeof(double));
    for (int i = 0; i < (int)p->n_rot; i++, row++)
        memcpy(w->J[row], J + (3 + (int)p->rot_idx[i]) * nv, nv * sizeof(double));
    for (int c = 0; c < (int)p->n_closure; c++) {
        cg_frame_jacobian(tree, ps, (int)p->cl_a[c], J);
        cg_frame_jacobian(tree, ps, (int)p->cl_b[c], Jb);
        for (int i = 0; i < (int)p->cl_n[c]; i++, row++) {
            int a = (int)p->cl_axes[c][i];
            for (int v = 0; v < nv; v++) w->J[row][v] = J[a * nv + v] - Jb[a * nv + v];
        }
    }
}

/* dq = J^T (J J^T + lambda^2 I)^-1 err, lambda^2 = 1e-12 + 1e-6 residual^2 (_dls), by Cholesky */
static void ik_dls(const ik_work *w, const double *err, double residual, double *dq) {
    int n = w->n_rows, nv = w->nv;
    double A[CG_MAXE][CG_MAXE], x[CG_MAXE];
    double damp = 1e-12 + 1e-6 * residual * residual;
    for (int r = 0; r < n; r++)
        for (int c = 0; c <= r; c++) {
            double sum = 0.0;
            for (int v = 0; v < nv; v++) sum += w->J[r][v] * w->J[c][v];
            A[r][c] = A[c][r] = sum;
        }
    for (int r = 0; r < n; r++) A[r][r] += damp;
    for (int j = 0; j < n; j++) { /* A = L L^T, L in the lower triangle */
        double d = A[j][j];
        for (int k = 0; k < j; k++) d -= A[j][k] * A[j][k];
        d = sqrt(d);
        A[j][j] = d;
        for (int i = j + 1; i < n; i++) {
            double sum = A[i][j];
            for (int k = 0; k < j; k++) sum -= A[i][k] * A[j][k];
            A[i][j] = sum / d;
        }
    }
    for (int i = 0; i < n; i++) { /* L y = err */
        double sum = err[i];
        for (int k = 0; k < i; k++) sum -= A[i][k] * x[k];
        x[i] = sum / A[i][i];
    }
    for (int i = n - 1; i >= 0; i--) { /* L^T x = y */
        double sum = x[i];
        for (int k = i + 1; k < n; k++) sum -= A[k][i] * x[k];
        x[i] = sum / A[i][i];
    }
    for (int v = 0; v < nv; v++) {
        double sum = 0.0;
        for (int r = 0; r < n; r++) sum += w->J[r][v] * x[r];
        dq[v] = sum;
    }
}

/* One solve, warm-started like Kinematics.ik; s->kin_q moves only when it converged.
 * target_w: world target of the tip's centre (m). Returns ok. */
int cg_ik(const cg_params *p, const cg_tree *tree, cg_state *s, const double target_w[3],
          const double *seed_act, double *q_act) {
    int nq = (int)tree->nq, n_act = (int)p->n_act, n_pos = (int)p->n_pos;
    double q[CG_MAXQ], target[3], d[3];
    ik_work w;
    cg_pose ps;
    w.nv = (int)tree->nv;
    w.n_task = n_pos + (int)p->n_rot;
    w.n_rows = w.n_task;
    for (int c = 0; c < (int)p->n_closure; c++) w.n_rows += (int)p->cl_n[c];
    for (int i = 0; i < 3; i++) d[i] = target_w[i] - p->base_p[i];
    mat_vec(p->base_RT, d, target);
    memcpy(q, s->kin_q, nq * sizeof(double));
    for (int i = 0; i < n_act; i++) q[(int)p->act[i]] = seed_act[i];
    double *err = s->err;
    double residual;
    int placed = 0;
    if (s->err_valid != 0.0 && memcmp(q, s->err_q, nq * sizeof(double)) == 0) {
        /* where the last solve ended: its error shifted by the target's move */
        double ss = 0.0;
        for (int i = 0; i < n_pos; i++) {
            int a = (int)p->pos_idx[i];
            err[i] += target[a] - s->err_target[a];
        }
        for (int i = 0; i < w.n_rows; i++) ss += err[i] * err[i];
        residual = sqrt(ss);
    } else {
        cg_tree_placements(tree, q, &ps);
        placed = 1;
        residual = ik_residual(p, tree, &ps, target, err);
    }
    int it = 0, max_iter = (int)p->max_iter;
    double dq[CG_MAXQ];
    while (residual >= p->tol && it < max_iter) {
        it++;
        if (!placed) {
            cg_tree_placements(tree, q, &ps);
            placed = 1;
        }
        ik_jacobian(p, tree, &ps, &w);
        ik_dls(&w, err, residual, dq);
        /* a continuous joint's (cos, sin) never moves here: model.py admits 1-coordinate joints */
        for (int i = 0; i < nq; i++) q[i] = py_min(py_max(q[i] + dq[i], p->lower[i]), p->upper[i]);
        cg_tree_placements(tree, q, &ps);
        residual = ik_residual(p, tree, &ps, target, err);
    }
    memcpy(s->err_q, q, nq * sizeof(double));
    memcpy(s->err_target, target, sizeof target);
    s->err_valid = 1.0;
    double cs = 0.0;
    for (int i = w.n_task; i < w.n_rows; i++) cs += err[i] * err[i];
    int ok = residual < p->tol;
    if (ok) memcpy(s->kin_q, q, nq * sizeof(double));
    for (int i = 0; i < n_act; i++) q_act[i] = q[(int)p->act[i]];
    s->ik_ok = ok;
    s->ik_residual = residual;
    s->ik_closure = sqrt(cs);
    s->ik_iterations = it;
    return ok;
}

/* ---- closure solve and /tf batches (robots/kinematics.py: _close; recording/recorder.py) -- */

static double closure_error(const cg_params *p, const cg_tree *tree, const cg_pose *ps,
                            double *err) {
    int row = 0;
    for (int c = 0; c < (int)p->n_closure; c++) {
        double pa[3], pb[3];
        frame_position(tree, ps, (int)p->cl_a[c], pa);
        frame_position(tree, ps, (int)p->cl_b[c], pb);
        for (int i = 0; i < (int)p->cl_n[c]; i++) {
            int a = (int)p->cl_axes[c][i];
            err[row++] = pa[a] - pb[a];
        }
    }
    double ss = 0.0;
    for (int i = 0; i < row; i++) ss += err[i] * err[i];
    return sqrt(ss);
}

double cg_close(const cg_params *p, const cg_tree *tree, double *q) {
    int n_pas = (int)p->n_pas, nv = (int)tree->nv, max_iter = (int)p->max_iter;
    double err[CG_MAXE], rhs[CG_MAXE], step[CG_MAXQ], J[6 * CG_MAXQ], Jb[6 * CG_MAXQ], norm;
    ik_work w;
    cg_pose ps;
    w.nv = n_pas;
    w.n_rows = 0;
    for (int c = 0; c < (int)p->n_closure; c++) w.n_rows += (int)p->cl_n[c];
    w.n_task = 0;
    for (int it = 0; it < max_iter; it++) {
        cg_tree_placements(tree, q, &ps);
        norm = closure_error(p, tree, &ps, err);
        if (norm < p->tol) return norm;
        int row = 0; /* closure Jacobian, passive columns */
        for (int c = 0; c < (int)p->n_closure; c++) {
            cg_frame_jacobian(tree, &ps, (int)p->cl_a[c], J);
            cg_frame_jacobian(tree, &ps, (int)p->cl_b[c], Jb);
            for (int i = 0; i < (int)p->cl_n[c]; i++, row++) {
                int a = (int)p->cl_axes[c][i];
                for (int v = 0; v < n_pas; v++) {
                    int col = (int)p->pas[v];
                    w.J[row][v] = J[a * nv + col] - Jb[a * nv + col];
                }
            }
        }
        for (int i = 0; i < w.n_rows; i++) rhs[i] = -err[i];
        ik_dls(&w, rhs, norm, step);
        for (int v = 0; v < n_pas; v++) {
            int i = (int)p->pas[v];
            q[i] = py_min(py_max(q[i] + step[v], p->lower[i]), p->upper[i]);
        }
    }
    cg_tree_placements(tree, q, &ps);
    return closure_error(p, tree, &ps, err);
}

/* Eigen's Quaternion(const Matrix3&): x y z w */
static void quaternion(const double R[9], double out[4]) {
    double t = R[0] + R[4] + R[8];
    if (t > 0.0) {
        t = sqrt(t + 1.0);
        out[3] = 0.5 * t;
        t = 0.5 / t;
        out[0] = (R[7] - R[5]) * t;
        out[1] = (R[2] - R[6]) * t;
        out[2] = (R[3] - R[1]) * t;
    } else {
        int i = 0;
        if (R[4] > R[0]) i = 1;
        if (R[8] > R[4 * i]) i = 2;
        int j = (i + 1) % 3, k = (j + 1) % 3;
        t = sqrt(R[4 * i] - R[4 * j] - R[4 * k] + 1.0);
        out[i] = 0.5 * t;
        t = 0.5 / t;
        out[3] = (R[3 * k + j] - R[3 * j + k]) * t;
        out[j] = (R[3 * j + i] + R[3 * i + j]) * t;
        out[k] = (R[3 * k + i] + R[3 * i + k]) * t;
    }
}

void cg_tf_batch(const cg_params *p, const cg_tree *tree, const double *q0, const double *q_act,
                 int m, const double *pairs, int npairs, double *out) {
    int nq = (int)tree->nq, n_act = (int)p->n_act;
    double q[CG_MAXQ];
    cg_pose ps;
    for (int r = 0; r < m; r++) {
        memcpy(q, q0, nq * sizeof(double));
        for (int i = 0; i < n_act; i++) q[(int)p->act[i]] = q_act[r * n_act + i];
        if ((int)p->n_closure) cg_close(p, tree, q);
        cg_tree_placements(tree, q, &ps);
        for (int e = 0; e < npairs; e++) {
            double Rp[9], pp[3], Rc[9], pc[3], R[9], d[3];
            double *o = out + (r * npairs + e) * 7;
            cg_frame_placement(tree, &ps, (int)pairs[2 * e], Rp, pp);
            cg_frame_placement(tree, &ps, (int)pairs[2 * e + 1], Rc, pc);
            for (int a = 0; a < 3; a++) d[a] = pc[a] - pp[a];
            for (int a = 0; a < 3; a++) { /* Rp^T (pc - pp), Rp^T Rc */
                o[a] = Rp[a] * d[0] + Rp[3 + a] * d[1] + Rp[6 + a] * d[2];
                for (int b = 0; b < 3; b++)
                    R[3 * a + b] = Rp[a] * Rc[b] + Rp[3 + a] * Rc[3 + b] + Rp[6 + a] * Rc[6 + b];
            }
            quaternion(R, o + 3);
        }
    }
}

/* ---- the tick (pipeline/runner.py's per-robot body, the supervisor's normal path) ---- */

#define SLOT(c, k) ((c)->slot[k])

int cg_tick(cg_channel *c, long k, double t, double force_in) {
    const cg_params *p = &c->p;
    double force_true = force_in;
    cg_state s = c->s; /* worked on a copy: nothing changes unless the tick completes */
    int n_act = (int)p->n_act, n_meas = (int)p->n_meas;
    if (c->bound != (1L << CG_NSLOTS) - 1) {
        c->s.why = CG_WHY_UNBOUND;
        return 0;
    }
    /* sensor */
    double f;
    if ((int)p->sensor_kind == 1) {
        int pos = (int)s.noise_pos;
        if (pos >= CG_NOISE) {
            c->s.why = CG_WHY_NOISE;
            c->s.need_noise = 1.0;
            return 0;
        }
        f = cg_flexiforce(p, &s, force_true, SLOT(c, CG_IN_NOISE)[pos]);
        s.noise_pos = pos + 1;
        int delay = (int)p->delay;
        if (delay) { /* the deque: append the new reading, pop the oldest */
            int lp = (int)s.line_pos;
            double old = s.line[lp];
            s.line[lp] = f;
            s.line_pos = (lp + 1) % delay;
            f = old;
        }
    } else if ((int)p->sensor_kind == 2) { /* sensors/measured.py: the board's calibrated force */
        f = force_in;
        force_true = NAN; /* nobody knows the true force of a real contact */
    } else {
        f = force_true;
    }
    /* X_d */
    double xd[3], xc[3];
    const double *toff = SLOT(c, CG_IN_TOFF);
    cg_trajectory(p, t, xd);
    for (int i = 0; i < 3; i++) xd[i] += toff[i];
    /* supervisor.sense: check_force, fresh sample (the age is 0 on this path) */
    if (!isfinite(f) || f >= p->sat_limit || f > p->max_force || f < p->neg_limit) {
        c->s.why = CG_WHY_FORCE;
        return 0;
    }
    /* the reading's memory, then check_stuck where it could fire (Python decides and logs) */
    if (f != s.mem_force) { /* NaN never gets here: a fresh sample is finite */
        s.mem_changed = (s.mem_changed != 0.0 || s.mem_force == s.mem_force) ? 1.0 : 0.0;
        s.mem_force = f;
        s.mem_t = t;
        s.mem_offset = s.offset;
    } else if (s.mem_changed != 0.0 && t - s.mem_t >= p->stuck_time &&
               fabs(s.offset - s.mem_offset) > p->stuck_moved && f > p->stuck_floor) {
        c->s.why = CG_WHY_STUCK;
        return 0;
    }
    double offset; /* the admittance law; supervisor.command's offset limit */
    if (!cg_admittance(p, &s, f, &offset) || !isfinite(offset) ||
        !(fabs(offset) <= p->max_offset)) {
        c->s.why = CG_WHY_OFFSET;
        return 0;
    }
    for (int i = 0; i < 3; i++) xc[i] = p->approach[i] * offset + xd[i];
    /* supervisor.command: limit_command */
    double *prev = SLOT(c, CG_IO_PREV);
    if (!(isfinite(xc[0]) && isfinite(xc[1]) && isfinite(xc[2]))) {
        c->s.why = CG_WHY_COMMAND;
        return 0;
    }
    double dx = xc[0] - prev[0], dy = xc[1] - prev[1], dz = xc[2] - prev[2];
    if (sqrt(dx * dx + dy * dy + dz * dz) > p->max_step) {
        c->s.why = CG_WHY_COMMAND;
        return 0;
    }
    if (p->has_box != 0.0)
        for (int i = 0; i < 3; i++)
            if (py_min(py_max(xc[i], p->box_lo[i]), p->box_hi[i]) != xc[i]) {
                c->s.why = CG_WHY_COMMAND;
                return 0;
            }
    /* motion */
    const double *q = SLOT(c, CG_IN_Q), *dq = SLOT(c, CG_IN_DQ);
    double cmd[CG_MAXA > 3 ? CG_MAXA : 3];
    if ((int)p->motion_kind == 1) { /* JointPidMotion.command */
        double tw[3], qd[CG_MAXA];
        for (int i = 0; i < 3; i++) tw[i] = xc[i] - p->tip_offset[i];
        if (!cg_ik(p, &c->tree, &s, tw, s.q_d, qd)) {
            c->s.why = CG_WHY_IK;
            return 0;
        }
        double dt = p->dt, lim = p->int_limit;
        for (int i = 0; i < n_act; i++) {
            double dqd = (qd[i] - s.q_d[i]) / dt;
            double e = qd[i] - q[i];
            double integ = py_min(py_max(s.pid_int[i] + e * dt, -lim), lim);
            cmd[i] = p->kp[i] * e + p->kd[i] * (dqd - dq[i]) + p->ki[i] * integ;
            s.q_d[i] = qd[i];
            s.dq_d[i] = dqd;
            s.pid_int[i] = integ;
        }
    } else { /* EePositionMotion: X_c itself */
        memcpy(cmd, xc, sizeof xc);
    }
    /* supervisor.after_motion: check_joints */
    double margin = p->joint_margin, scale = p->vel_scale;
    for (int i = 0; i < n_meas; i++) {
        double lo = p->sup_lower[i], hi = p->sup_upper[i], vmax = p->sup_vel[i];
        if (!(lo + margin <= q[i] && q[i] <= hi - margin && -scale * vmax <= dq[i] &&
              dq[i] <= scale * vmax)) {
            c->s.why = CG_WHY_JOINTS;
            return 0;
        }
    }
    /* commit: state, the loop's arrays, the History row */
    s.force = f;
    s.offset = offset;
    memcpy(s.xd, xd, sizeof xd);
    memcpy(s.xc, xc, sizeof xc);
    memcpy(s.cmd, cmd, sizeof cmd);
    s.why = CG_WHY_NONE;
    c->s = s;
    memcpy(prev, xc, sizeof xc);
    *SLOT(c, CG_OUT_FORCE) = f;
    *SLOT(c, CG_OUT_OFFSET) = offset;
    memcpy(SLOT(c, CG_OUT_XD), xd, sizeof xd);
    memcpy(SLOT(c, CG_OUT_XC), xc, sizeof xc);
    memcpy(SLOT(c, CG_H_Q) + k * c->stride[CG_H_Q], q, n_meas * sizeof(double));
    memcpy(SLOT(c, CG_H_DQ) + k * c->stride[CG_H_DQ], dq, n_meas * sizeof(double));
    memcpy(SLOT(c, CG_H_TAU) + k * c->stride[CG_H_TAU], SLOT(c, CG_IN_TAU), n_meas * sizeof(double));
    if ((int)p->motion_kind == 1)
        memcpy(SLOT(c, CG_H_QD) + k * c->stride[CG_H_QD], s.q_d, n_act * sizeof(double));
    memcpy(SLOT(c, CG_H_X) + k * c->stride[CG_H_X], SLOT(c, CG_IN_EE), 3 * sizeof(double));
    SLOT(c, CG_H_FTRUE)[k * c->stride[CG_H_FTRUE]] = force_true;
    SLOT(c, CG_H_XR)[k * c->stride[CG_H_XR]] = offset;
    SLOT(c, CG_H_FREF)[k * c->stride[CG_H_FREF]] = p->force_ref;
    SLOT(c, CG_H_ERR)[k * c->stride[CG_H_ERR]] = s.last_error;
    return 1;
}

/* ---- ideal backend (backends/ideal.py: IdealBackend.step) ------------------------------ */

static double contact_force(double depth, double rate, double k, double damping) {
    if (depth <= 0.0) return 0.0;
    return py_max(0.0, k * depth + damping * rate);
}

void cg_ideal_step(cg_ideal *b) {
    int n = (int)b->n, nb = (int)b->nb;
    double dt = b->dt, centre[3];
    for (int i = 0; i < n; i++)
        for (int j = 0; j < 3; j++) b->ee[i][j] += b->blend * (b->cmd[i][j] - b->ee[i][j]);
    for (int j = 0; j < 3; j++) { /* initial_object + basis^T obj_s */
        double d = 0.0;
        for (int k = 0; k < nb; k++) d += b->basis[k][j] * b->obj_s[k];
        centre[j] = b->initial_object[j] + d;
    }
    for (int i = 0; i < n; i++) {
        double prev = b->depth[i], depth;
        if (b->present != 0.0) {
            double d = 0.0;
            for (int j = 0; j < 3; j++) d += (centre[j] - b->ee[i][j]) * b->approach[i][j];
            depth = b->half_width[i] - d;
        } else {
            depth = -1.0;
        }
        b->depth[i] = depth;
        b->force[i] = contact_force(depth, (depth - prev) / dt, b->stiffness, b->damping);
        if (b->ee_out[i]) memcpy(b->ee_out[i], b->ee[i], 3 * sizeof(double));
    }
    if (b->object_fixed == 0.0) {
        for (int k = 0; k < nb; k++) {
            double push = 0.0, ext = 0.0;
            for (int i = 0; i < n; i++) push += b->force[i] * b->proj[i][k];
            for (int j = 0; j < 3; j++) ext += b->external[j] * b->basis[k][j];
            double accel = (push + ext) / b->mass;
            b->obj_v[k] += accel * dt;
            b->obj_s[k] += b->obj_v[k] * dt;
        }
    }
    if (b->present != 0.0)
        for (int j = 0; j < 3; j++) {
            double d = 0.0;
            for (int k = 0; k < nb; k++) d += b->basis[k][j] * b->obj_s[k];
            b->obj[j] = b->initial_object[j] + d;
        }
}
