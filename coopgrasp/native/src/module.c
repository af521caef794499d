/* coopgrasp.native._core: the CPython binding of kernel.c.
 *
 * A channel (cg_channel) or an ideal backend (cg_ideal) lives in a bytearray that Python owns;
 * Python reads and writes its fields through numpy views at the offsets `layout()` gives, and
 * binds the numpy arrays the tick reads and writes once (`bind`). The per-tick entry points take
 * the bytearray and plain floats, so a call costs what CPython's fast call costs. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stddef.h>

#include "kernel.h"
#include "span.h"

#ifndef CG_BUILD_HASH
#define CG_BUILD_HASH "unknown"
#endif

#define FIELD(T, f) {#f, offsetof(T, f), sizeof(((T *)0)->f)}

typedef struct {
    const char *name;
    size_t offset, size;
} field_t;

static const field_t channel_fields[] = {
    FIELD(cg_channel, s.filtered), FIELD(cg_channel, s.play), FIELD(cg_channel, s.last_n),
    FIELD(cg_channel, s.loaded), FIELD(cg_channel, s.counts), FIELD(cg_channel, s.noise_pos),
    FIELD(cg_channel, s.need_noise), FIELD(cg_channel, s.line), FIELD(cg_channel, s.line_pos),
    FIELD(cg_channel, s.integral), FIELD(cg_channel, s.error0), FIELD(cg_channel, s.last_error),
    FIELD(cg_channel, s.kin_q), FIELD(cg_channel, s.err_valid), FIELD(cg_channel, s.err_q),
    FIELD(cg_channel, s.err_target), FIELD(cg_channel, s.err), FIELD(cg_channel, s.q_d),
    FIELD(cg_channel, s.dq_d), FIELD(cg_channel, s.pid_int), FIELD(cg_channel, s.force),
    FIELD(cg_channel, s.offset), FIELD(cg_channel, s.xd), FIELD(cg_channel, s.xc),
    FIELD(cg_channel, s.cmd), FIELD(cg_channel, s.ik_ok), FIELD(cg_channel, s.ik_residual),
    FIELD(cg_channel, s.ik_closure), FIELD(cg_channel, s.ik_iterations), FIELD(cg_channel, s.why),
    FIELD(cg_channel, s.mem_force), FIELD(cg_channel, s.mem_changed), FIELD(cg_channel, s.mem_t),
    FIELD(cg_channel, s.mem_offset),
    FIELD(cg_channel, p.dt), FIELD(cg_channel, p.robot), FIELD(cg_channel, p.sensor_kind),
    FIELD(cg_channel, p.range), FIELD(cg_channel, p.full_scale), FIELD(cg_channel, p.linearity),
    FIELD(cg_channel, p.hysteresis), FIELD(cg_channel, p.drift), FIELD(cg_channel, p.noise_n),
    FIELD(cg_channel, p.blend), FIELD(cg_channel, p.levels), FIELD(cg_channel, p.vref),
    FIELD(cg_channel, p.delay), FIELD(cg_channel, p.sens_gain), FIELD(cg_channel, p.drift_recover),
    FIELD(cg_channel, p.cal_n), FIELD(cg_channel, p.cal_c),
    FIELD(cg_channel, p.cal_offset), FIELD(cg_channel, p.force_ref), FIELD(cg_channel, p.gain),
    FIELD(cg_channel, p.alpha), FIELD(cg_channel, p.offset_limit), FIELD(cg_channel, p.n_terms),
    FIELD(cg_channel, p.term_kind), FIELD(cg_channel, p.wp_n), FIELD(cg_channel, p.wp_linear),
    FIELD(cg_channel, p.wp_t), FIELD(cg_channel, p.wp_p), FIELD(cg_channel, p.sin_axis),
    FIELD(cg_channel, p.sin_center), FIELD(cg_channel, p.sin_amp), FIELD(cg_channel, p.sin_freq),
    FIELD(cg_channel, p.sin_phase), FIELD(cg_channel, p.sin_start), FIELD(cg_channel, p.sin_ramp),
    FIELD(cg_channel, p.approach), FIELD(cg_channel, p.sat_limit), FIELD(cg_channel, p.max_force),
    FIELD(cg_channel, p.neg_limit), FIELD(cg_channel, p.max_offset),
    FIELD(cg_channel, p.stuck_time), FIELD(cg_channel, p.stuck_moved),
    FIELD(cg_channel, p.stuck_floor),
    FIELD(cg_channel, p.max_step), FIELD(cg_channel, p.has_box), FIELD(cg_channel, p.box_lo),
    FIELD(cg_channel, p.box_hi), FIELD(cg_channel, p.joint_margin), FIELD(cg_channel, p.vel_scale),
    FIELD(cg_channel, p.n_meas), FIELD(cg_channel, p.sup_lower), FIELD(cg_channel, p.sup_upper),
    FIELD(cg_channel, p.sup_vel), FIELD(cg_channel, p.motion_kind), FIELD(cg_channel, p.tip_offset),
    FIELD(cg_channel, p.n_act), FIELD(cg_channel, p.act), FIELD(cg_channel, p.base_p),
    FIELD(cg_channel, p.base_RT), FIELD(cg_channel, p.has_R), FIELD(cg_channel, p.target_R),
    FIELD(cg_channel, p.tol), FIELD(cg_channel, p.max_iter), FIELD(cg_channel, p.lower),
    FIELD(cg_channel, p.upper), FIELD(cg_channel, p.n_pas), FIELD(cg_channel, p.pas),
    FIELD(cg_channel, p.n_pos), FIELD(cg_channel, p.pos_idx),
    FIELD(cg_channel, p.n_rot), FIELD(cg_channel, p.rot_idx), FIELD(cg_channel, p.ee_frame),
    FIELD(cg_channel, p.n_closure), FIELD(cg_channel, p.cl_a), FIELD(cg_channel, p.cl_b),
    FIELD(cg_channel, p.cl_n), FIELD(cg_channel, p.cl_axes), FIELD(cg_channel, p.kp),
    FIELD(cg_channel, p.kd), FIELD(cg_channel, p.ki), FIELD(cg_channel, p.int_limit),
    FIELD(cg_channel, tree.njoints), FIELD(cg_channel, tree.nq), FIELD(cg_channel, tree.nv),
    FIELD(cg_channel, tree.nframes), FIELD(cg_channel, tree.parent), FIELD(cg_channel, tree.kind),
    FIELD(cg_channel, tree.idx_q), FIELD(cg_channel, tree.idx_v), FIELD(cg_channel, tree.axis),
    FIELD(cg_channel, tree.R), FIELD(cg_channel, tree.p), FIELD(cg_channel, tree.fparent),
    FIELD(cg_channel, tree.fR), FIELD(cg_channel, tree.fp),
    {NULL, 0, 0}};

static const field_t ideal_fields[] = {
    FIELD(cg_ideal, n), FIELD(cg_ideal, dt), FIELD(cg_ideal, blend), FIELD(cg_ideal, mass),
    FIELD(cg_ideal, damping), FIELD(cg_ideal, object_fixed), FIELD(cg_ideal, stiffness),
    FIELD(cg_ideal, present), FIELD(cg_ideal, nb), FIELD(cg_ideal, basis),
    FIELD(cg_ideal, obj_s), FIELD(cg_ideal, obj_v), FIELD(cg_ideal, initial_object),
    FIELD(cg_ideal, external), FIELD(cg_ideal, obj), FIELD(cg_ideal, approach),
    FIELD(cg_ideal, proj), FIELD(cg_ideal, half_width), FIELD(cg_ideal, ee), FIELD(cg_ideal, cmd),
    FIELD(cg_ideal, depth), FIELD(cg_ideal, force), {NULL, 0, 0}};

static const field_t span_fields[] = {
    FIELD(cg_span, p.n), FIELD(cg_span, p.period_ns), FIELD(cg_span, p.start_ns),
    FIELD(cg_span, p.rows), FIELD(cg_span, p.backend), FIELD(cg_span, p.n_time), FIELD(cg_span, p.time_start),
    FIELD(cg_span, p.time_after), FIELD(cg_span, p.n_force), FIELD(cg_span, p.force_above),
    FIELD(cg_span, p.force_flag), FIELD(cg_span, p.truth), FIELD(cg_span, p.grasped),
    FIELD(cg_span, p.holding), FIELD(cg_span, p.stopped), FIELD(cg_span, p.contact_n),
    FIELD(cg_span, p.lost_n), FIELD(cg_span, p.lost_s), FIELD(cg_span, p.max_force),
    FIELD(cg_span, p.over), FIELD(cg_span, p.touched), FIELD(cg_span, p.low_since),
    FIELD(cg_span, p.steps_per_tick), FIELD(cg_span, p.n_gather), FIELD(cg_span, p.n_motor),
    FIELD(cg_span, p.motor_at), FIELD(cg_span, p.g_ee), FIELD(cg_span, p.g_pos),
    FIELD(cg_span, p.g_quat), FIELD(cg_span, p.g_force), FIELD(cg_span, p.g_slots),
    FIELD(cg_span, p.n_slots), FIELD(cg_span, p.contacts_adr), FIELD(cg_span, p.approach),
    FIELD(cg_span, p.tip_offset), FIELD(cg_span, p.force_true), FIELD(cg_span, p.status),
    {NULL, 0, 0}};

static const char *span_double_names[CG_SP_NDOUBLE] = {
    "forces", "xd", "xc", "arena", "gather", "tau", "torque", "effort", "ee", "ctrl",
    "sensordata", "h_force", "h_xd", "h_xc", "h_object", "h_quat", "h_normal", "h_tangential"};
static const char *span_int64_names[CG_SP_NINT64] = {"h_wall", "h_busy", "h_tns"};

static const char *slot_names[CG_NSLOTS] = {
    "in_q", "in_dq", "in_tau", "in_ee", "in_toff", "in_noise", "io_prev", "out_force",
    "out_offset", "out_xd", "out_xc", "h_q", "h_dq", "h_tau", "h_qd", "h_x", "h_ftrue",
    "h_xr", "h_fref", "h_err"};

static PyObject *field_dict(const field_t *fields) {
    PyObject *d = PyDict_New();
    if (!d) return NULL;
    for (const field_t *f = fields; f->name; f++) {
        /* 's.kin_q' -> 'kin_q', 'p.dt' -> 'dt', 'tree.nq' -> 'tree_nq' */
        char name[64];
        const char *src = f->name[1] == '.' ? f->name + 2 : f->name;
        snprintf(name, sizeof name, "%s", src);
        char *dot = strchr(name, '.');
        if (dot) *dot = '_';
        PyObject *v = Py_BuildValue("(nn)", (Py_ssize_t)(f->offset / sizeof(double)),
                                    (Py_ssize_t)(f->size / sizeof(double)));
        if (!v || PyDict_SetItemString(d, name, v) < 0) {
            Py_XDECREF(v);
            Py_DECREF(d);
            return NULL;
        }
        Py_DECREF(v);
    }
    return d;
}

static PyObject *name_dict(const char *const *names, int n) {
    PyObject *d = PyDict_New();
    if (!d) return NULL;
    for (int i = 0; i < n; i++) {
        PyObject *v = PyLong_FromLong(i);
        if (!v || PyDict_SetItemString(d, names[i], v) < 0) {
            Py_XDECREF(v);
            Py_DECREF(d);
            return NULL;
        }
        Py_DECREF(v);
    }
    return d;
}

static PyObject *py_layout(PyObject *Py_UNUSED(self), PyObject *Py_UNUSED(unused)) {
    return Py_BuildValue(
        "{s:N,s:N,s:N,s:N,s:N,s:N,s:n,s:n,s:n,s:i,s:i,s:i,s:i,s:i,s:i,s:i,s:i,s:i,s:i,s:i,s:i}",
        "channel", field_dict(channel_fields), "ideal", field_dict(ideal_fields), "span",
        field_dict(span_fields), "slots", name_dict(slot_names, CG_NSLOTS), "span_doubles",
        name_dict(span_double_names, CG_SP_NDOUBLE), "span_int64",
        name_dict(span_int64_names, CG_SP_NINT64), "channel_bytes", (Py_ssize_t)sizeof(cg_channel),
        "ideal_bytes", (Py_ssize_t)sizeof(cg_ideal), "span_bytes", (Py_ssize_t)sizeof(cg_span),
        "MAXJ", CG_MAXJ, "MAXQ", CG_MAXQ, "MAXF", CG_MAXF, "MAXA", CG_MAXA, "MAXE", CG_MAXE,
        "MAXC", CG_MAXC, "MAXT", CG_MAXT, "MAXW", CG_MAXW, "MAXD", CG_MAXD, "NOISE", CG_NOISE,
        "MAXR", CG_MAXR, "MAXEV", CG_MAXEV);
}

static void *struct_of(PyObject *buf, size_t size) {
    if (!PyByteArray_CheckExact(buf) || (size_t)PyByteArray_GET_SIZE(buf) != size) {
        PyErr_SetString(PyExc_TypeError, "expected the bytearray made for this structure");
        return NULL;
    }
    return PyByteArray_AS_STRING(buf);
}

/* a writable C-contiguous float64 buffer's data pointer (the caller keeps the array alive) */
static double *float_buffer(PyObject *obj, Py_ssize_t *n) {
    Py_buffer view;
    if (PyObject_GetBuffer(obj, &view, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return NULL;
    if (view.itemsize != sizeof(double) || !view.format || strcmp(view.format, "d") != 0) {
        PyBuffer_Release(&view);
        PyErr_SetString(PyExc_TypeError, "expected a contiguous float64 array");
        return NULL;
    }
    double *ptr = view.buf;
    *n = view.len / (Py_ssize_t)sizeof(double);
    PyBuffer_Release(&view);
    return ptr;
}

/* bind(channel, slot, array, offset, stride): the tick reads/writes array[offset + k*stride] */
static PyObject *py_bind(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 5) {
        PyErr_SetString(PyExc_TypeError, "bind(channel, slot, array, offset, stride)");
        return NULL;
    }
    cg_channel *c = struct_of(args[0], sizeof(cg_channel));
    if (!c) return NULL;
    long slot = PyLong_AsLong(args[1]);
    Py_ssize_t offset = PyLong_AsSsize_t(args[3]), stride = PyLong_AsSsize_t(args[4]), n;
    if (PyErr_Occurred()) return NULL;
    if (slot < 0 || slot >= CG_NSLOTS) {
        PyErr_SetString(PyExc_ValueError, "no such slot");
        return NULL;
    }
    double *ptr = float_buffer(args[2], &n);
    if (!ptr) return NULL;
    if (offset < 0 || (n > 0 && offset > n) || (n == 0 && offset != 0)) {
        PyErr_SetString(PyExc_ValueError, "offset outside the array");
        return NULL;
    }
    if (stride < 0 || (stride > 0 && offset + stride > n)) { /* a row inside the array */
        PyErr_SetString(PyExc_ValueError, "row stride outside the array");
        return NULL;
    }
    c->slot[slot] = ptr + offset;
    c->stride[slot] = (long)stride;
    c->bound |= 1L << slot;
    Py_RETURN_NONE;
}

static PyObject *py_unbind(PyObject *Py_UNUSED(self), PyObject *buf) {
    cg_channel *c = struct_of(buf, sizeof(cg_channel));
    if (!c) return NULL;
    c->bound = 0;
    for (int i = 0; i < CG_NSLOTS; i++) c->slot[i] = NULL;
    Py_RETURN_NONE;
}

/* tick(channel, k, t, force_in) -> the measured force (N), or NaN: handed back to Python
 * (force_in: the true force, or the robot's own reading for a measured sensor) */
static PyObject *py_tick(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 4 || !PyByteArray_CheckExact(args[0]) ||
        PyByteArray_GET_SIZE(args[0]) != (Py_ssize_t)sizeof(cg_channel)) {
        PyErr_SetString(PyExc_TypeError, "tick(channel, k, t, force_in)");
        return NULL;
    }
    cg_channel *c = (cg_channel *)PyByteArray_AS_STRING(args[0]);
    long k = PyLong_AsLong(args[1]);
    double t = PyFloat_AsDouble(args[2]);
    double f = PyFloat_AsDouble(args[3]);
    if (PyErr_Occurred()) return NULL;
    if (cg_tick(c, k, t, f)) return PyFloat_FromDouble(c->s.force);
    return PyFloat_FromDouble(Py_NAN);
}

/* --- pieces for the equivalence tests ----------------------------------------------------- */

static PyObject *py_flexiforce(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 3) return PyErr_Format(PyExc_TypeError, "flexiforce(channel, force, noise)");
    cg_channel *c = struct_of(args[0], sizeof(cg_channel));
    if (!c) return NULL;
    double f = PyFloat_AsDouble(args[1]), noise = PyFloat_AsDouble(args[2]);
    if (PyErr_Occurred()) return NULL;
    return PyFloat_FromDouble(cg_flexiforce(&c->p, &c->s, f, noise));
}

static PyObject *py_admittance(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 2) return PyErr_Format(PyExc_TypeError, "admittance(channel, force)");
    cg_channel *c = struct_of(args[0], sizeof(cg_channel));
    if (!c) return NULL;
    double f = PyFloat_AsDouble(args[1]), off;
    if (PyErr_Occurred()) return NULL;
    if (!cg_admittance(&c->p, &c->s, f, &off)) Py_RETURN_NONE;
    return PyFloat_FromDouble(off);
}

static PyObject *py_trajectory(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 3) return PyErr_Format(PyExc_TypeError, "trajectory(channel, t, out)");
    cg_channel *c = struct_of(args[0], sizeof(cg_channel));
    if (!c) return NULL;
    double t = PyFloat_AsDouble(args[1]);
    Py_ssize_t n;
    double *out = float_buffer(args[2], &n);
    if (!out) return NULL;
    if (n < 3) return PyErr_Format(PyExc_ValueError, "out needs 3 entries");
    cg_trajectory(&c->p, t, out);
    Py_RETURN_NONE;
}

/* ik(channel, target_world, seed_act, out_act) -> ok */
static PyObject *py_ik(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 4) return PyErr_Format(PyExc_TypeError, "ik(channel, target, seed, out)");
    cg_channel *c = struct_of(args[0], sizeof(cg_channel));
    if (!c) return NULL;
    Py_ssize_t n1, n2, n3;
    double *target = float_buffer(args[1], &n1), *seed = NULL, *out = NULL;
    if (target) seed = float_buffer(args[2], &n2);
    if (seed) out = float_buffer(args[3], &n3);
    if (!out) return NULL;
    if (n1 < 3 || n2 < c->p.n_act || n3 < c->p.n_act)
        return PyErr_Format(PyExc_ValueError, "array sizes");
    return PyBool_FromLong(cg_ik(&c->p, &c->tree, &c->s, target, seed, out));
}

/* tree_fk(channel, q, frames_out[nframes*12], jacobians_out[nframes*6*nv] or None):
 * every frame's rotation (row-major) and position, and its LOCAL_WORLD_ALIGNED Jacobian */
static PyObject *py_tree_fk(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 4) return PyErr_Format(PyExc_TypeError, "tree_fk(channel, q, frames, jac)");
    cg_channel *c = struct_of(args[0], sizeof(cg_channel));
    if (!c) return NULL;
    const cg_tree *t = &c->tree;
    int nf = (int)t->nframes, nv = (int)t->nv;
    Py_ssize_t n1, n2, n3 = 0;
    double *q = float_buffer(args[1], &n1), *frames = NULL, *jac = NULL;
    if (q) frames = float_buffer(args[2], &n2);
    if (!frames) return NULL;
    if (args[3] != Py_None && !(jac = float_buffer(args[3], &n3))) return NULL;
    if (n1 < t->nq || n2 < 12 * nf || (jac && n3 < 6 * nv * nf))
        return PyErr_Format(PyExc_ValueError, "array sizes");
    cg_pose ps;
    cg_tree_placements(t, q, &ps);
    for (int f = 0; f < nf; f++) {
        cg_frame_placement(t, &ps, f, frames + 12 * f, frames + 12 * f + 9);
        if (jac) cg_frame_jacobian(t, &ps, f, jac + 6 * nv * f);
    }
    Py_RETURN_NONE;
}

/* tf_batch(channel, q0, q_act[m*n_act], pairs[2*npairs], out[m*npairs*7]) */
static PyObject *py_tf_batch(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 5) return PyErr_Format(PyExc_TypeError, "tf_batch(channel, q0, q, pairs, out)");
    cg_channel *c = struct_of(args[0], sizeof(cg_channel));
    if (!c) return NULL;
    Py_ssize_t n0, n1, n2, n3;
    double *q0 = float_buffer(args[1], &n0), *q = NULL, *pairs = NULL, *out = NULL;
    if (q0) q = float_buffer(args[2], &n1);
    if (q) pairs = float_buffer(args[3], &n2);
    if (pairs) out = float_buffer(args[4], &n3);
    if (!out) return NULL;
    int n_act = (int)c->p.n_act, npairs = (int)(n2 / 2);
    if (n_act <= 0 || n0 < c->tree.nq || n1 % n_act)
        return PyErr_Format(PyExc_ValueError, "array sizes");
    int m = (int)(n1 / n_act);
    if (n3 < (Py_ssize_t)m * npairs * 7) return PyErr_Format(PyExc_ValueError, "out too small");
    Py_BEGIN_ALLOW_THREADS /* the writer may be a thread beside the loop */
    cg_tf_batch(&c->p, &c->tree, q0, q, m, pairs, npairs, out);
    Py_END_ALLOW_THREADS
    Py_RETURN_NONE;
}

/* --- ideal backend ------------------------------------------------------------------------- */

static PyObject *py_ideal_bind(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 3) return PyErr_Format(PyExc_TypeError, "ideal_bind(backend, i, ee_array)");
    cg_ideal *b = struct_of(args[0], sizeof(cg_ideal));
    if (!b) return NULL;
    long i = PyLong_AsLong(args[1]);
    if (PyErr_Occurred()) return NULL;
    if (i < 0 || i >= CG_MAXA) return PyErr_Format(PyExc_ValueError, "robot index");
    Py_ssize_t n;
    double *ee = float_buffer(args[2], &n);
    if (!ee) return NULL;
    if (n < 3) return PyErr_Format(PyExc_ValueError, "ee needs 3 entries");
    b->ee_out[i] = ee;
    Py_RETURN_NONE;
}

static PyObject *str_force_true;

/* ideal_step(backend, readings): one step; each reading's force_true_n and ee set */
static PyObject *py_ideal_step(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 2 || !PyByteArray_CheckExact(args[0]) ||
        PyByteArray_GET_SIZE(args[0]) != (Py_ssize_t)sizeof(cg_ideal) || !PyTuple_Check(args[1]))
        return PyErr_Format(PyExc_TypeError, "ideal_step(backend, readings tuple)");
    cg_ideal *b = (cg_ideal *)PyByteArray_AS_STRING(args[0]);
    Py_ssize_t n = PyTuple_GET_SIZE(args[1]);
    if (n != (Py_ssize_t)b->n) return PyErr_Format(PyExc_ValueError, "one reading per robot");
    cg_ideal_step(b);
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *v = PyFloat_FromDouble(b->force[i]);
        if (!v) return NULL;
        int rc = PyObject_SetAttr(PyTuple_GET_ITEM(args[1], i), str_force_true, v);
        Py_DECREF(v);
        if (rc < 0) return NULL;
    }
    Py_RETURN_NONE;
}

/* --- spans of whole ticks (span.h) --------------------------------------------------------- */

/* a writable C-contiguous int64 buffer's data pointer (the caller keeps the array alive) */
static long long *int64_buffer(PyObject *obj, Py_ssize_t *n) {
    Py_buffer view;
    if (PyObject_GetBuffer(obj, &view, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return NULL;
    int ok = view.itemsize == 8 && view.format &&
             (strcmp(view.format, "l") == 0 || strcmp(view.format, "q") == 0);
    long long *ptr = view.buf;
    *n = view.len / 8;
    PyBuffer_Release(&view);
    if (!ok) {
        PyErr_SetString(PyExc_TypeError, "expected a contiguous int64 array");
        return NULL;
    }
    return ptr;
}

/* span_bind(span, kind, slot, array): kind 0 a float64 slot, 1 an int64 slot */
static PyObject *py_span_bind(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 4) return PyErr_Format(PyExc_TypeError, "span_bind(span, kind, slot, array)");
    cg_span *s = struct_of(args[0], sizeof(cg_span));
    if (!s) return NULL;
    long kind = PyLong_AsLong(args[1]), slot = PyLong_AsLong(args[2]);
    if (PyErr_Occurred()) return NULL;
    Py_ssize_t n;
    if (kind == 0 && slot >= 0 && slot < CG_SP_NDOUBLE) {
        double *ptr = float_buffer(args[3], &n);
        if (!ptr) return NULL;
        s->d[slot] = ptr;
        s->bound_d |= 1L << slot;
    } else if (kind == 1 && slot >= 0 && slot < CG_SP_NINT64) {
        long long *ptr = int64_buffer(args[3], &n);
        if (!ptr) return NULL;
        s->i64[slot] = ptr;
        s->bound_i |= 1L << slot;
    } else {
        return PyErr_Format(PyExc_ValueError, "no such slot");
    }
    Py_RETURN_NONE;
}

/* span_mujoco(span, gather_idx, bad_qacc_address, mj_step, mj_step1, mj_step2, model, data,
 * mju_user_error): addresses as ints (the caller keeps the MjModel, MjData and index alive) */
static PyObject *py_span_mujoco(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 9) return PyErr_Format(PyExc_TypeError, "span_mujoco(span, idx, bad, 6 addr)");
    cg_span *s = struct_of(args[0], sizeof(cg_span));
    if (!s) return NULL;
    Py_ssize_t n;
    long long *idx = int64_buffer(args[1], &n);
    if (!idx) return NULL;
    void *ptr[7];
    for (int i = 0; i < 7; i++) {
        ptr[i] = PyLong_AsVoidPtr(args[2 + i]);
        if (PyErr_Occurred()) return NULL;
        if (!ptr[i]) return PyErr_Format(PyExc_ValueError, "a null address");
    }
    s->gather_idx = (long *)idx;
    s->bad_qacc = ptr[0];
    s->step = (cg_mj_fn)ptr[1];
    s->step1 = (cg_mj_fn)ptr[2];
    s->step2 = (cg_mj_fn)ptr[3];
    s->model = ptr[4];
    s->data = ptr[5];
    s->user_error = ptr[6];
    s->bound_other = 1;
    Py_RETURN_NONE;
}

/* span_ideal(span, backend): the ideal backend's structure (the caller keeps it alive) */
static PyObject *py_span_ideal(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 2) return PyErr_Format(PyExc_TypeError, "span_ideal(span, backend)");
    cg_span *s = struct_of(args[0], sizeof(cg_span));
    cg_ideal *b = s ? struct_of(args[1], sizeof(cg_ideal)) : NULL;
    if (!b) return NULL;
    s->ideal = b;
    s->bound_other = 1;
    Py_RETURN_NONE;
}

/* span_channel(span, i, channel): robot i's compiled tick (the caller keeps it alive) */
static PyObject *py_span_channel(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 3) return PyErr_Format(PyExc_TypeError, "span_channel(span, i, channel)");
    cg_span *s = struct_of(args[0], sizeof(cg_span));
    cg_channel *c = s ? struct_of(args[2], sizeof(cg_channel)) : NULL;
    if (!c) return NULL;
    long i = PyLong_AsLong(args[1]);
    if (PyErr_Occurred()) return NULL;
    if (i < 0 || i >= CG_MAXR) return PyErr_Format(PyExc_ValueError, "robot index");
    s->channel[i] = c;
    Py_RETURN_NONE;
}

/* span_unbind(span): forget every pointer */
static PyObject *py_span_unbind(PyObject *Py_UNUSED(self), PyObject *buf) {
    cg_span *s = struct_of(buf, sizeof(cg_span));
    if (!s) return NULL;
    memset(s->d, 0, sizeof s->d);
    memset(s->i64, 0, sizeof s->i64);
    memset(s->channel, 0, sizeof s->channel);
    s->gather_idx = NULL;
    s->bad_qacc = NULL;
    s->user_error = NULL;
    s->ideal = NULL;
    s->bound_d = s->bound_i = s->bound_other = 0;
    Py_RETURN_NONE;
}

/* a signal arrived (its Python handler ran, and raised: the exception is set) */
static int signalled(void) { return PyErr_CheckSignals() < 0; }

/* span(span, k0, k_end) -> k1: ticks [k0, k1) done; the span's status says why it stopped.
 * A signal whose handler raises ends the span between ticks (or within a tick's physics
 * steps) and the exception propagates (KeyboardInterrupt, the CLI's Signalled). */
static PyObject *py_span(PyObject *Py_UNUSED(self), PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 3 || !PyByteArray_CheckExact(args[0]) ||
        PyByteArray_GET_SIZE(args[0]) != (Py_ssize_t)sizeof(cg_span))
        return PyErr_Format(PyExc_TypeError, "span(span, k0, k_end)");
    cg_span *s = (cg_span *)PyByteArray_AS_STRING(args[0]);
    long k0 = PyLong_AsLong(args[1]), k_end = PyLong_AsLong(args[2]);
    if (PyErr_Occurred()) return NULL;
    s->interrupted = signalled;
    long k1 = cg_run_span(s, k0, k_end);
    s->interrupted = NULL;
    if (s->p.status == CG_SPAN_INTERRUPTED && PyErr_Occurred()) return NULL;
    return PyLong_FromLong(k1);
}

/* span_error(span) -> MuJoCo's message when the last span ended on its error, else '' */
static PyObject *py_span_error(PyObject *Py_UNUSED(self), PyObject *buf) {
    cg_span *s = struct_of(buf, sizeof(cg_span));
    if (!s) return NULL;
    return PyUnicode_DecodeUTF8(s->error, (Py_ssize_t)strnlen(s->error, sizeof s->error),
                                "replace");
}

static PyObject *py_build_hash(PyObject *Py_UNUSED(self), PyObject *Py_UNUSED(unused)) {
    return PyUnicode_FromString(CG_BUILD_HASH);
}

static PyMethodDef methods[] = {
    {"layout", py_layout, METH_NOARGS, "Field offsets (in doubles) and sizes of the structures."},
    {"bind", (PyCFunction)(void (*)(void))py_bind, METH_FASTCALL, "Bind an array to a slot."},
    {"unbind", py_unbind, METH_O, "Forget every bound array."},
    {"tick", (PyCFunction)(void (*)(void))py_tick, METH_FASTCALL, "One tick of one robot."},
    {"flexiforce", (PyCFunction)(void (*)(void))py_flexiforce, METH_FASTCALL, "Sensor step."},
    {"admittance", (PyCFunction)(void (*)(void))py_admittance, METH_FASTCALL, "Admittance."},
    {"trajectory", (PyCFunction)(void (*)(void))py_trajectory, METH_FASTCALL, "X_d(t)."},
    {"ik", (PyCFunction)(void (*)(void))py_ik, METH_FASTCALL, "One tracking IK solve."},
    {"tree_fk", (PyCFunction)(void (*)(void))py_tree_fk, METH_FASTCALL, "FK and Jacobians."},
    {"tf_batch", (PyCFunction)(void (*)(void))py_tf_batch, METH_FASTCALL, "/tf of m ticks."},
    {"ideal_bind", (PyCFunction)(void (*)(void))py_ideal_bind, METH_FASTCALL, "Bind a reading."},
    {"ideal_step", (PyCFunction)(void (*)(void))py_ideal_step, METH_FASTCALL, "Ideal step."},
    {"span_bind", (PyCFunction)(void (*)(void))py_span_bind, METH_FASTCALL, "Bind a span array."},
    {"span_mujoco", (PyCFunction)(void (*)(void))py_span_mujoco, METH_FASTCALL, "Bind MuJoCo."},
    {"span_ideal", (PyCFunction)(void (*)(void))py_span_ideal, METH_FASTCALL, "Bind ideal."},
    {"span_channel", (PyCFunction)(void (*)(void))py_span_channel, METH_FASTCALL, "A robot."},
    {"span_unbind", py_span_unbind, METH_O, "Forget every pointer of a span."},
    {"span", (PyCFunction)(void (*)(void))py_span, METH_FASTCALL, "Whole ticks in one call."},
    {"span_error", py_span_error, METH_O, "MuJoCo's error that ended the last span."},
    {"build_hash", py_build_hash, METH_NOARGS, "Hash of the sources this was built from."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef moduledef = {PyModuleDef_HEAD_INIT, "_core",
                                       "The compiled per-tick control path of coopgrasp.", -1,
                                       methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__core(void) {
    str_force_true = PyUnicode_InternFromString("force_true_n");
    if (!str_force_true) return NULL;
    return PyModule_Create(&moduledef);
}
