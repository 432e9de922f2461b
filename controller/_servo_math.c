/* The arithmetic of one servo step (controller._servo_math): the teleoperation target,
 * the joint step bound and the tracking check; and C-IAC's per-tick 3-vector leaves (the
 * input check, the workspace clip and the slew, controller.ciac; the frame changes of its
 * inputs and output, controller.ciac_assist; the axis-angle pair of controller.paradigms'
 * orientation alignment).
 *
 * Each is the only implementation of its formula; the Python classes that own the state
 * and the decisions (controller.teleop.TeleopMapping, controller.rate_limit.RateLimiter,
 * controller.tracking.TrackingMonitor) call them once a tick per arm, where the same
 * loops over a few floats in Python cost microseconds. Compiled with -ffp-contract=off.
 */
#include "_doubles.h"
#include <math.h>

typedef struct {
    Numpy np;
    PyObject *shape_pose; /* (4, 4) */
} State;

static State *state_of(PyObject *module) { return (State *)PyModule_GetState(module); }

/* Up to `cap` floats of a sequence into out; their number, or -1 on an error. */
static Py_ssize_t read_floats(PyObject *obj, double *out, Py_ssize_t cap) {
    PyObject *seq = PySequence_Fast(obj, "expected a sequence of numbers");
    if (seq == NULL) return -1;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    if (n > cap) n = cap;
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (Py_ssize_t i = 0; i < n; i++) {
        out[i] = PyFloat_AsDouble(items[i]);
        if (out[i] == -1.0 && PyErr_Occurred()) {
            Py_DECREF(seq);
            return -1;
        }
    }
    Py_DECREF(seq);
    return n;
}

static int check_nargs(Py_ssize_t nargs, Py_ssize_t wanted, const char *signature) {
    if (nargs == wanted) return 0;
    PyErr_Format(PyExc_TypeError, "%s takes %zd arguments, got %zd", signature, wanted, nargs);
    return -1;
}

/* teleop_target(offset, gain, A, tail, p_m, R_m): [[A R_m tail, offset + gain p_m], [0 0 0 1]] */
static PyObject *teleop_target(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    State *st = state_of(module);
    double offset[3], gain[3][3], A[3][3], tail[3][3], p[3], R[3][3], AR[3][3], T[4][4];
    if (check_nargs(nargs, 6, "teleop_target(offset, gain, A, tail, position, rotation)") < 0) return NULL;
    double *vectors[2] = {offset, p};
    double *matrices[4] = {&gain[0][0], &A[0][0], &tail[0][0], &R[0][0]};
    PyObject *vector_args[2] = {args[0], args[4]}, *matrix_args[4] = {args[1], args[2], args[3], args[5]};
    for (int k = 0; k < 2; k++)
        if (read_vector(&st->np, vector_args[k], 3, vectors[k], "teleop_target") < 0) return NULL;
    for (int k = 0; k < 4; k++) {
        int shaped = read_doubles(&st->np, matrix_args[k], 3, 3, matrices[k]);
        if (shaped == 1) PyErr_SetString(PyExc_ValueError, "teleop_target needs 3x3 matrices");
        if (shaped != 0) return NULL;
    }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) AR[i][j] = A[i][0] * R[0][j] + A[i][1] * R[1][j] + A[i][2] * R[2][j];
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) T[i][j] = AR[i][0] * tail[0][j] + AR[i][1] * tail[1][j] + AR[i][2] * tail[2][j];
        T[i][3] = offset[i] + (gain[i][0] * p[0] + gain[i][1] * p[1] + gain[i][2] * p[2]);
    }
    T[3][0] = T[3][1] = T[3][2] = 0.0;
    T[3][3] = 1.0;
    return new_array(&st->np, st->shape_pose, &T[0][0], 16);
}

#define MAX_VALUES 16

/* clip_steps(previous, wanted, limits, dt) -> (command, joint | None); see RateLimiter.limit. */
static PyObject *clip_steps(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    (void)module;
    double previous[MAX_VALUES], wanted[MAX_VALUES], limits[MAX_VALUES];
    if (check_nargs(nargs, 4, "clip_steps(previous, wanted, limits, dt)") < 0) return NULL;
    Py_ssize_t n_prev = read_floats(args[0], previous, MAX_VALUES), n_want = read_floats(args[1], wanted, MAX_VALUES);
    Py_ssize_t n_lim = read_floats(args[2], limits, MAX_VALUES);
    double dt = PyFloat_AsDouble(args[3]);
    if (n_prev < 0 || n_want < 0 || n_lim < 0 || (dt == -1.0 && PyErr_Occurred())) return NULL;
    Py_ssize_t n = n_prev < n_want ? n_prev : n_want;
    if (n_lim < n) n = n_lim;
    PyObject *out = args[1];
    Py_INCREF(out);
    Py_ssize_t worst = -1;
    double worst_excess = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        double p = previous[i], step = limits[i] * dt, delta = wanted[i] - p;
        if (-step <= delta && delta <= step) continue; /* a NaN is clipped: it holds the joint */
        if (out == args[1]) {
            Py_DECREF(out);
            if ((out = PySequence_List(args[1])) == NULL) return NULL;
        }
        PyObject *value = PyFloat_FromDouble(delta > 0 ? p + step : delta < 0 ? p - step : p);
        if (value == NULL || PyList_SetItem(out, i, value) < 0) {
            Py_DECREF(out);
            return NULL;
        }
        double excess = step > 0 && !isnan(delta) ? fabs(delta) / step : INFINITY;
        if (i < 6 && excess > worst_excess) worst = i, worst_excess = excess; /* the jaw catches up silently */
    }
    if (worst < 0) return Py_BuildValue("(NO)", out, Py_None);
    return Py_BuildValue("(Nn)", out, worst);
}

/* first_excess(setpoint, measured, tolerance) -> (joint, |error|) of the first joint not within
 * its tolerance (a NaN is not), or None. */
static PyObject *first_excess(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    (void)module;
    double setpoint[MAX_VALUES], measured[MAX_VALUES], tolerance[MAX_VALUES];
    if (check_nargs(nargs, 3, "first_excess(setpoint, measured, tolerance)") < 0) return NULL;
    Py_ssize_t n_set = read_floats(args[0], setpoint, MAX_VALUES), n_meas = read_floats(args[1], measured, MAX_VALUES);
    Py_ssize_t n_tol = read_floats(args[2], tolerance, MAX_VALUES);
    if (n_set < 0 || n_meas < 0 || n_tol < 0) return NULL;
    Py_ssize_t n = n_set < n_meas ? n_set : n_meas;
    if (n_tol < n) n = n_tol;
    for (Py_ssize_t i = 0; i < n; i++) {
        double error = fabs(setpoint[i] - measured[i]);
        if (!(error <= tolerance[i])) return Py_BuildValue("(nd)", i, error);
    }
    Py_RETURN_NONE;
}

/* The three values of a float64 array of shape (3,), or of anything numpy.asarray(obj, float)
 * makes one; 1 if it has another shape, -1 on an error (asarray's own, e.g. a ragged list). */
static int read_exact3(Numpy *np, PyObject *obj, double *out) {
    if (PyList_CheckExact(obj) && PyList_GET_SIZE(obj) == 3 && PyFloat_CheckExact(PyList_GET_ITEM(obj, 0))
        && PyFloat_CheckExact(PyList_GET_ITEM(obj, 1)) && PyFloat_CheckExact(PyList_GET_ITEM(obj, 2))) {
        for (int i = 0; i < 3; i++) out[i] = PyFloat_AS_DOUBLE(PyList_GET_ITEM(obj, i));
        return 0;
    }
    return read_doubles(np, obj, -1, 3, out);
}

static PyObject *list3(const double *v) {
    PyObject *out = PyList_New(3);
    for (Py_ssize_t i = 0; out != NULL && i < 3; i++) {
        PyObject *item = PyFloat_FromDouble(v[i]);
        if (item == NULL) Py_CLEAR(out);
        else PyList_SET_ITEM(out, i, item);
    }
    return out;
}

/* Exactly three numbers of a sequence into out; 0, or -1 with ValueError `what` (or the
 * conversion's TypeError). */
static int read_three(PyObject *obj, double *out, const char *what) {
    PyObject *seq = PySequence_Fast(obj, what);
    if (seq == NULL) return -1;
    if (PySequence_Fast_GET_SIZE(seq) != 3) {
        Py_DECREF(seq);
        PyErr_SetString(PyExc_ValueError, what);
        return -1;
    }
    Py_ssize_t n = read_floats(seq, out, 3);
    Py_DECREF(seq);
    return n < 0 ? -1 : 0;
}

/* finite3(value) -> [x, y, z] or None (value None, not of shape (3,), or not finite). */
static PyObject *finite3(PyObject *module, PyObject *value) {
    double v[3];
    if (value == Py_None) Py_RETURN_NONE;
    int shaped = read_exact3(&state_of(module)->np, value, v);
    if (shaped < 0) return NULL;
    if (shaped == 1 || !isfinite(v[0]) || !isfinite(v[1]) || !isfinite(v[2])) Py_RETURN_NONE;
    return list3(v);
}

/* clip3(x, lo, hi) -> [min(max(x[i], lo[i]), hi[i]) for i in 0..2], as Python's min and max
 * choose (a NaN stays NaN). */
static PyObject *clip3(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    (void)module;
    double x[3], lo[3], hi[3], out[3];
    if (check_nargs(nargs, 3, "clip3(x, lo, hi)") < 0) return NULL;
    double *values[3] = {x, lo, hi};
    for (int k = 0; k < 3; k++)
        if (read_three(args[k], values[k], "clip3 needs three 3-vectors") < 0) return NULL;
    for (int i = 0; i < 3; i++) {
        double v = lo[i] > x[i] ? lo[i] : x[i];
        out[i] = hi[i] < v ? hi[i] : v;
    }
    return list3(out);
}

/* toward3(current, goal, step) -> [min(max(goal[i], current[i] - step), current[i] + step)]:
 * each goal value limited to within step of the current one, as Python's min and max choose. */
static PyObject *toward3(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    (void)module;
    double current[3], goal[3], out[3];
    if (check_nargs(nargs, 3, "toward3(current, goal, step)") < 0) return NULL;
    if (read_three(args[0], current, "toward3 needs two 3-vectors") < 0
        || read_three(args[1], goal, "toward3 needs two 3-vectors") < 0)
        return NULL;
    double step = PyFloat_AsDouble(args[2]);
    if (step == -1.0 && PyErr_Occurred()) return NULL;
    for (int i = 0; i < 3; i++) {
        double lo = current[i] - step, hi = current[i] + step;
        double v = lo > goal[i] ? lo : goal[i];
        out[i] = hi < v ? hi : v;
    }
    return list3(out);
}

/* Python's max(a, b): a unless b > a. */
static double py_max(double a, double b) { return b > a ? b : a; }

/* rotation_about(axis, angle) -> 3x3 float64 array: Rodrigues, the rotation by angle (rad) about
 * the unit vector axis. The products in the order controller.paradigms wrote them in Python. */
static PyObject *rotation_about(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    State *st = state_of(module);
    double axis[3], R[9];
    if (check_nargs(nargs, 2, "rotation_about(axis, angle)") < 0) return NULL;
    if (read_three(args[0], axis, "rotation_about needs a 3-vector axis") < 0) return NULL;
    double angle = PyFloat_AsDouble(args[1]);
    if (angle == -1.0 && PyErr_Occurred()) return NULL;
    if (isinf(angle)) return PyErr_Format(PyExc_ValueError, "math domain error");  /* as math.cos(inf) */
    double x = axis[0], y = axis[1], z = axis[2], c = cos(angle), s = sin(angle), v = 1.0 - c;
    R[0] = c + x * x * v, R[1] = x * y * v - z * s, R[2] = x * z * v + y * s;
    R[3] = y * x * v + z * s, R[4] = c + y * y * v, R[5] = y * z * v - x * s;
    R[6] = z * x * v - y * s, R[7] = z * y * v + x * s, R[8] = c + z * z * v;
    PyObject *shape = Py_BuildValue("(ii)", 3, 3);
    if (shape == NULL) return NULL;
    PyObject *out = new_array(&st->np, shape, R, 9);
    Py_DECREF(shape);
    return out;
}

/* q / d, or -1 with ZeroDivisionError as Python's float division raises it. */
static int divide(double q, double d, double *out) {
    if (d == 0.0) {
        PyErr_SetString(PyExc_ZeroDivisionError, "float division by zero");
        return -1;
    }
    *out = q / d;
    return 0;
}

/* axis_angle(R) -> ((x, y, z), angle): unit axis and angle in [0, pi] of a rotation matrix through
 * its quaternion (Shepperd's branches), operation for operation as the Python it replaced. */
static PyObject *axis_angle(PyObject *module, PyObject *arg) {
    State *st = state_of(module);
    double m[9], w = 0.0, x = 0.0, y = 0.0, z = 0.0, q1, q2, q3;
    int shaped = read_doubles(&st->np, arg, 3, 3, m);
    if (shaped == 1) PyErr_SetString(PyExc_ValueError, "axis_angle needs a 3x3 matrix");
    if (shaped != 0) return NULL;
    double a = m[0], b = m[1], c = m[2], d = m[3], e = m[4], f = m[5], g = m[6], h = m[7], i = m[8];
    double trace = a + e + i;
    if (trace >= py_max(py_max(a, e), i)) {
        w = sqrt(py_max(1.0 + trace, 0.0)) / 2.0;
        if (divide(h - f, 4 * w, &x) < 0 || divide(c - g, 4 * w, &y) < 0 || divide(d - b, 4 * w, &z) < 0) return NULL;
    } else if (a >= e && a >= i) {
        x = sqrt(py_max(1.0 + a - e - i, 0.0)) / 2.0;
        if (divide(h - f, 4 * x, &w) < 0 || divide(b + d, 4 * x, &y) < 0 || divide(c + g, 4 * x, &z) < 0) return NULL;
    } else if (e >= i) {
        y = sqrt(py_max(1.0 - a + e - i, 0.0)) / 2.0;
        if (divide(c - g, 4 * y, &w) < 0 || divide(b + d, 4 * y, &x) < 0 || divide(f + h, 4 * y, &z) < 0) return NULL;
    } else {
        z = sqrt(py_max(1.0 - a - e + i, 0.0)) / 2.0;
        if (divide(d - b, 4 * z, &w) < 0 || divide(c + g, 4 * z, &x) < 0 || divide(f + h, 4 * z, &y) < 0) return NULL;
    }
    if (w < 0.0) w = -w, x = -x, y = -y, z = -z;
    double s = sqrt(x * x + y * y + z * z);
    if (s < 1e-300) return Py_BuildValue("((ddd)d)", 1.0, 0.0, 0.0, 0.0);
    q1 = x / s, q2 = y / s, q3 = z / s;
    return Py_BuildValue("((ddd)d)", q1, q2, q3, 2.0 * atan2(s, w));
}

/* The 4x4 rigid transform `T` (row-major) and three values `p`; 0, or -1 with an exception. */
static int read_frame_and_vector(Numpy *np, PyObject *T, PyObject *p, double *frame, double *v, const char *what) {
    int shaped = read_doubles(np, T, 4, 4, frame);
    if (shaped == 1) PyErr_Format(PyExc_ValueError, "%s needs a 4x4 transform", what);
    if (shaped != 0) return -1;
    shaped = read_exact3(np, p, v);
    if (shaped == 1) PyErr_Format(PyExc_ValueError, "%s needs a 3-vector", what);
    return shaped == 0 ? 0 : -1;
}

/* frame_point(T, p) -> [x, y, z]: T[:3, :3] p + T[:3, 3], each row summed left to right. */
static PyObject *frame_point(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    double T[16], p[3], out[3];
    if (check_nargs(nargs, 2, "frame_point(T, p)") < 0) return NULL;
    if (read_frame_and_vector(&state_of(module)->np, args[0], args[1], T, p, "frame_point") < 0) return NULL;
    for (int i = 0; i < 3; i++) out[i] = T[4 * i] * p[0] + T[4 * i + 1] * p[1] + T[4 * i + 2] * p[2] + T[4 * i + 3];
    return list3(out);
}

/* frame_vector(T, v) -> [x, y, z]: T[:3, :3] v (a velocity changes frame without the translation). */
static PyObject *frame_vector(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    double T[16], v[3], out[3];
    if (check_nargs(nargs, 2, "frame_vector(T, v)") < 0) return NULL;
    if (read_frame_and_vector(&state_of(module)->np, args[0], args[1], T, v, "frame_vector") < 0) return NULL;
    for (int i = 0; i < 3; i++) out[i] = T[4 * i] * v[0] + T[4 * i + 1] * v[1] + T[4 * i + 2] * v[2];
    return list3(out);
}

/* frame_rotation(T, R) -> 3x3 float64 array T[:3, :3] R; R a 3x3, or the rotation block of a 4x4 pose. */
static PyObject *frame_rotation(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    State *st = state_of(module);
    double T[16], M[16], out[9];
    if (check_nargs(nargs, 2, "frame_rotation(T, R)") < 0) return NULL;
    int shaped = read_doubles(&st->np, args[0], 4, 4, T);
    if (shaped == 1) PyErr_SetString(PyExc_ValueError, "frame_rotation needs a 4x4 transform");
    if (shaped != 0) return NULL;
    int stride = 3;
    shaped = read_doubles(&st->np, args[1], 3, 3, M);
    if (shaped == 1) stride = 4, shaped = read_doubles(&st->np, args[1], 4, 4, M);
    if (shaped == 1) PyErr_SetString(PyExc_ValueError, "frame_rotation needs a 3x3 rotation or a 4x4 pose");
    if (shaped != 0) return NULL;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            out[3 * i + j] = T[4 * i] * M[j] + T[4 * i + 1] * M[stride + j] + T[4 * i + 2] * M[2 * stride + j];
    PyObject *shape = Py_BuildValue("(ii)", 3, 3);
    if (shape == NULL) return NULL;
    PyObject *array = new_array(&st->np, shape, out, 9);
    Py_DECREF(shape);
    return array;
}

/* frame_pose(T, pose, p, R) -> 4x4 float64 array: `pose` with its position T[:3, :3] p + T[:3, 3]
 * and, unless R is None, its rotation T[:3, :3] R (R a 3x3): frame_point and frame_rotation's
 * formulas, written into a copy of the pose in one call. */
static PyObject *frame_pose(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    State *st = state_of(module);
    double T[16], P[16], p[3], R[9];
    if (check_nargs(nargs, 4, "frame_pose(T, pose, p, R)") < 0) return NULL;
    if (read_frame_and_vector(&st->np, args[0], args[2], T, p, "frame_pose") < 0) return NULL;
    int shaped = read_doubles(&st->np, args[1], 4, 4, P);
    if (shaped == 1) PyErr_SetString(PyExc_ValueError, "frame_pose needs a 4x4 pose");
    if (shaped != 0) return NULL;
    int rotate = args[3] != Py_None;
    if (rotate) {
        shaped = read_doubles(&st->np, args[3], 3, 3, R);
        if (shaped == 1) PyErr_SetString(PyExc_ValueError, "frame_pose needs a 3x3 rotation or None");
        if (shaped != 0) return NULL;
    }
    for (int i = 0; i < 3; i++) {
        P[4 * i + 3] = T[4 * i] * p[0] + T[4 * i + 1] * p[1] + T[4 * i + 2] * p[2] + T[4 * i + 3];
        for (int j = 0; rotate && j < 3; j++)
            P[4 * i + j] = T[4 * i] * R[j] + T[4 * i + 1] * R[3 + j] + T[4 * i + 2] * R[6 + j];
    }
    return new_array(&st->np, st->shape_pose, P, 16);
}

static PyMethodDef methods[] = {
    {"teleop_target", (PyCFunction)(void (*)(void))teleop_target, METH_FASTCALL,
     "teleop_target(offset, gain, A, tail, position, rotation) -> 4x4 float64 array:\n"
     "[[A rotation tail, offset + gain position], [0, 0, 0, 1]] (see TeleopMapping.engage)."},
    {"clip_steps", (PyCFunction)(void (*)(void))clip_steps, METH_FASTCALL,
     "clip_steps(previous, wanted, limits, dt) -> (command, joint or None): each value of `wanted` moved\n"
     "at most limits[i] * dt from `previous` (a NaN holds the previous value); `wanted` itself when\n"
     "nothing is clipped. `joint`: the one of the first six with the largest clipped excess."},
    {"first_excess", (PyCFunction)(void (*)(void))first_excess, METH_FASTCALL,
     "first_excess(setpoint, measured, tolerance) -> (joint, error) or None: the first joint whose\n"
     "|setpoint - measured| is not within its tolerance (NaN included)."},
    {"finite3", (PyCFunction)finite3, METH_O,
     "finite3(value) -> [x, y, z] or None: a 3-vector's values as floats, None if value is None, not of\n"
     "shape (3,) once numpy.asarray(value, float) has it, or not finite (C-IAC's input check)."},
    {"clip3", (PyCFunction)(void (*)(void))clip3, METH_FASTCALL,
     "clip3(x, lo, hi) -> [min(max(x[i], lo[i]), hi[i]) for i in range(3)] as floats (a NaN stays NaN)."},
    {"toward3", (PyCFunction)(void (*)(void))toward3, METH_FASTCALL,
     "toward3(current, goal, step) -> [min(max(goal[i], current[i] - step), current[i] + step) for i in range(3)]:\n"
     "each goal value at most `step` from the current one (C-IAC's slew of its mask and tau_r)."},
    {"frame_point", (PyCFunction)(void (*)(void))frame_point, METH_FASTCALL,
     "frame_point(T, p) -> [x, y, z]: the point p (3 values) in the frame the 4x4 rigid transform T maps into,\n"
     "T[:3, :3] p + T[:3, 3]."},
    {"frame_vector", (PyCFunction)(void (*)(void))frame_vector, METH_FASTCALL,
     "frame_vector(T, v) -> [x, y, z]: the vector v (3 values) rotated by the 4x4 transform T, T[:3, :3] v."},
    {"frame_rotation", (PyCFunction)(void (*)(void))frame_rotation, METH_FASTCALL,
     "frame_rotation(T, R) -> 3x3 float64 array T[:3, :3] R, R a 3x3 rotation or a 4x4 pose (its rotation)."},
    {"frame_pose", (PyCFunction)(void (*)(void))frame_pose, METH_FASTCALL,
     "frame_pose(T, pose, p, R) -> 4x4 float64 array: a copy of `pose` with its position frame_point(T, p)\n"
     "and, unless R is None, its rotation frame_rotation(T, R)."},
    {"rotation_about", (PyCFunction)(void (*)(void))rotation_about, METH_FASTCALL,
     "rotation_about(axis, angle) -> 3x3 float64 array: the rotation by angle (rad) about the unit axis (Rodrigues)."},
    {"axis_angle", (PyCFunction)axis_angle, METH_O,
     "axis_angle(R) -> ((x, y, z), angle): the unit axis and the angle in [0, pi] of a rotation matrix,\n"
     "through its quaternion (Shepperd's branches); axis (1, 0, 0) for the identity."},
    {NULL, NULL, 0, NULL},
};

static int exec_module(PyObject *module) {
    State *st = state_of(module);
    if (numpy_load(&st->np) < 0) return -1;
    return (st->shape_pose = Py_BuildValue("(ii)", 4, 4)) != NULL ? 0 : -1;
}

static int traverse(PyObject *module, visitproc visit, void *arg) {
    State *st = state_of(module);
    Py_VISIT(st->shape_pose);
    return numpy_visit(&st->np, visit, arg);
}

static int clear(PyObject *module) {
    State *st = state_of(module);
    Py_CLEAR(st->shape_pose);
    numpy_clear(&st->np);
    return 0;
}

static void free_module(void *module) { clear((PyObject *)module); }

static PyModuleDef_Slot slots[] = {{Py_mod_exec, exec_module}, {0, NULL}};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "controller._servo_math",
    "The arithmetic of one servo step: teleoperation target, joint step bound, tracking check; C-IAC's 3-vector leaves.", sizeof(State),
    methods, slots, traverse, clear, free_module,
};

PyMODINIT_FUNC PyInit__servo_math(void) { return PyModuleDef_Init(&module_def); }
