/* Forward and inverse kinematics of the Classic dVRK PSM (controller._kinematics).
 *
 * The only implementation of the PSM's kinematics: controller.kinematics re-exports it
 * and documents the chain. The controller solves the inverse for every servo and the
 * forward for every hold, for both arms at 1 kHz, where Python's float arithmetic on a
 * few dozen numbers cost 10-20 us a call (about 1 us here).
 *
 * The DH table and the tool-tip offset live here; the joint limits and names are read
 * from firmware_io.psm_limits at import (the client, the firmware and this solver must
 * agree on one copy). Compiled with -ffp-contract=off: no fused multiply-adds, so every
 * machine rounds the same way.
 *
 * `rotation_vector_between` is the tool's rotation between two measured poses, which the
 * recogniser's features take at 20 Hz per PSM (controller.tool_motion): scipy's
 * Rotation.from_matrix(...).as_rotvec() spent about 0.2 ms a call on its checks.
 */
#include "_doubles.h"
#include <math.h>

#define PI 3.14159265358979323846
#define N_JOINTS 6

/* (alpha, a, d, theta offset) per joint (modified DH); joint 3 (index 2) is prismatic. */
static const double DH[N_JOINTS][4] = {
    {PI / 2, 0.0, 0.0, PI / 2},
    {-PI / 2, 0.0, 0.0, -PI / 2},
    {PI / 2, 0.0, -0.4318, 0.0},
    {0.0, 0.0, 0.4162, 0.0},
    {-PI / 2, 0.0, 0.0, -PI / 2},
    {-PI / 2, 0.0091, 0.0, -PI / 2},
};
/* Tool-tip frame in the wrist-yaw frame: a signed permutation, tip axes = (-z6, -x6, y6). */
static const double TOOL_TIP[4][4] = {
    {0.0, -1.0, 0.0, 0.0}, {0.0, 0.0, 1.0, 0.0}, {-1.0, 0.0, 0.0, 0.0}, {0.0, 0.0, 0.0, 1.0},
};
/* The dVRK allows Cartesian control only past this distance of the tip from the RCM (m). */
static const double SAFE_DISTANCE = 0.045;
static const double LIMIT_TOL = 1e-9;
#define WRIST_LINK (DH[5][1])              /* wrist pitch axis to wrist yaw axis (m) */
#define SHAFT_OFFSET (DH[2][2] + DH[3][2]) /* wrist centre along the shaft at q3 = 0 (m) */

typedef struct {
    PyObject *error;       /* KinematicsError */
    Numpy np;
    PyObject *shape_pose;  /* (4, 4) */
    PyObject *shape_q;     /* (6,) */
    PyObject *shape_vec3;  /* (3,) */
    PyObject *names;       /* JOINT_NAMES */
    double limits[N_JOINTS][2];
} State;

static State *state_of(PyObject *module) { return (State *)PyModule_GetState(module); }

/* -- the chain ----------------------------------------------------------------------- */

/* Rotation of the shaft frame (after yaw, pitch, insertion) in the base frame. */
static void shaft_rotation(double q1, double q2, double R[3][3]) {
    double s1 = sin(q1), c1 = cos(q1), s2 = sin(q2), c2 = cos(q2);
    R[0][0] = -s1 * s2, R[0][1] = -c1, R[0][2] = s1 * c2;
    R[1][0] = -c2, R[1][1] = 0.0, R[1][2] = -s2;
    R[2][0] = s2 * c1, R[2][1] = -s1, R[2][2] = -c1 * c2;
}

/* Rotation of the wrist-yaw frame in the shaft frame (roll, wrist pitch, wrist yaw). */
static void wrist_rotation(double q4, double q5, double q6, double R[3][3]) {
    double s4 = sin(q4), c4 = cos(q4), s5 = sin(q5), c5 = cos(q5), s6 = sin(q6), c6 = cos(q6);
    R[0][0] = -s4 * c6 + s5 * s6 * c4, R[0][1] = s4 * s6 + s5 * c4 * c6, R[0][2] = c4 * c5;
    R[1][0] = s4 * s5 * s6 + c4 * c6, R[1][1] = s4 * s5 * c6 - s6 * c4, R[1][2] = s4 * c5;
    R[2][0] = s6 * c5, R[2][1] = c5 * c6, R[2][2] = -s5;
}

static void forward_pose(const double q[N_JOINTS], double T[4][4]) {
    double R03[3][3], W[3][3], R6[3][3];
    shaft_rotation(q[0], q[1], R03);
    wrist_rotation(q[3], q[4], q[5], W);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) R6[i][j] = R03[i][0] * W[0][j] + R03[i][1] * W[1][j] + R03[i][2] * W[2][j];
    /* wrist centre on the shaft, then the wrist link along x5 = R03 (s5 c4, s5 s4, c5) */
    double s5 = sin(q[4]);
    double x5[3] = {s5 * cos(q[3]), s5 * sin(q[3]), cos(q[4])};
    double d = q[2] + SHAFT_OFFSET;
    for (int i = 0; i < 3; i++) {
        T[i][0] = -R6[i][2], T[i][1] = -R6[i][0], T[i][2] = R6[i][1];
        T[i][3] = R03[i][2] * d + WRIST_LINK * (R03[i][0] * x5[0] + R03[i][1] * x5[1] + R03[i][2] * x5[2]);
    }
    T[3][0] = T[3][1] = T[3][2] = 0.0, T[3][3] = 1.0;
}

static PyObject *fail(State *st, PyObject *message) {
    if (message != NULL) {
        PyErr_SetObject(st->error, message);
        Py_DECREF(message);
    }
    return NULL;
}

/* KinematicsError naming the first of the six joints outside its limits; 0 if none is. */
static int limits_error(State *st, const double *q) {
    for (int i = 0; i < N_JOINTS; i++) {
        double lo = st->limits[i][0], hi = st->limits[i][1];
        if (lo - LIMIT_TOL <= q[i] && q[i] <= hi + LIMIT_TOL) continue;
        PyObject *value = PyFloat_FromDouble(q[i]), *lo_f = PyFloat_FromDouble(lo), *hi_f = PyFloat_FromDouble(hi);
        PyObject *spec = PyUnicode_FromString(".6g");
        PyObject *shown = value != NULL && spec != NULL ? PyObject_Format(value, spec) : NULL;
        PyObject *message = shown != NULL && lo_f != NULL && hi_f != NULL
            ? PyUnicode_FromFormat("%U = %U outside its limits [%R, %R]", PyTuple_GET_ITEM(st->names, i), shown,
                                   lo_f, hi_f)
            : NULL;
        Py_XDECREF(value);
        Py_XDECREF(lo_f);
        Py_XDECREF(hi_f);
        Py_XDECREF(spec);
        Py_XDECREF(shown);
        fail(st, message);
        return -1;
    }
    return 0;
}

/* `angle` plus the multiple of 2 pi nearest `seed` that stays within [lo, hi]. */
static double nearest_turn(double angle, double seed, double lo, double hi) {
    double best = angle, best_gap = INFINITY;
    int any = 0;
    for (int k = -1; k <= 1; k++) {
        double c = angle + (double)(2 * k) * PI;
        if (!(lo - LIMIT_TOL <= c && c <= hi + LIMIT_TOL)) continue;
        if (!any || fabs(c - seed) < best_gap) best = c, best_gap = fabs(c - seed);
        any = 1;
    }
    return best;
}

static double clamp_unit(double x) { return x > 1.0 ? 1.0 : x < -1.0 ? -1.0 : x; }

/* Joint values for the tip pose T (finite), or -1 with KinematicsError set. */
static int inverse_joints(State *st, double T[4][4], double seed4, double q[N_JOINTS]) {
    double p[3] = {T[0][3], T[1][3], T[2][3]};
    double distance = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    if (distance < SAFE_DISTANCE) {
        char *mm = PyOS_double_to_string(distance * 1e3, 'f', 1, 0, NULL);
        char *safe = PyOS_double_to_string(SAFE_DISTANCE * 1e3, 'f', 0, 0, NULL);
        PyObject *message = mm != NULL && safe != NULL
            ? PyUnicode_FromFormat("tip %s mm from the RCM, closer than the safe %s mm", mm, safe) : NULL;
        PyMem_Free(mm);
        PyMem_Free(safe);
        fail(st, message);
        return -1;
    }
    /* wrist-yaw frame from the tip frame (inverse of the signed permutation in forward) */
    double R6[3][3];
    for (int i = 0; i < 3; i++) R6[i][0] = -T[i][1], R6[i][1] = T[i][2], R6[i][2] = -T[i][0];
    double z6[3] = {R6[0][2], R6[1][2], R6[2][2]};
    double along = p[0] * z6[0] + p[1] * z6[1] + p[2] * z6[2];
    double perp[3] = {p[0] - along * z6[0], p[1] - along * z6[1], p[2] - along * z6[2]};
    double n_perp = sqrt(perp[0] * perp[0] + perp[1] * perp[1] + perp[2] * perp[2]);
    if (n_perp <= WRIST_LINK) {
        fail(st, PyUnicode_FromString(
                     "orientation points the wrist-yaw axis at the RCM: no wrist configuration reaches it"));
        return -1;
    }
    double k = WRIST_LINK / n_perp;
    double wrist[3] = {p[0] - k * perp[0], p[1] - k * perp[1], p[2] - k * perp[2]};
    double shaft_length = sqrt(wrist[0] * wrist[0] + wrist[1] * wrist[1] + wrist[2] * wrist[2]);
    double s[3] = {wrist[0] / shaft_length, wrist[1] / shaft_length, wrist[2] / shaft_length};
    q[0] = atan2(s[0], -s[2]);
    q[1] = -asin(clamp_unit(s[1]));
    q[2] = shaft_length - SHAFT_OFFSET;
    double R03[3][3], M[3][3]; /* M = R03^T R6 */
    shaft_rotation(q[0], q[1], R03);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) M[i][j] = R03[0][i] * R6[0][j] + R03[1][i] * R6[1][j] + R03[2][i] * R6[2][j];
    q[4] = -asin(clamp_unit(M[2][2]));
    q[3] = nearest_turn(atan2(M[1][2], M[0][2]), seed4, st->limits[3][0], st->limits[3][1]);
    q[5] = atan2(M[2][0], M[2][1]);
    return limits_error(st, q);
}

/* -- the module's functions ---------------------------------------------------------- */

static PyObject *forward(PyObject *module, PyObject *q_obj) {
    State *st = state_of(module);
    double q[N_JOINTS], T[4][4];
    if (read_vector(&st->np, q_obj, N_JOINTS, q, "forward") < 0) return NULL;
    forward_pose(q, T);
    return new_array(&st->np, st->shape_pose, &T[0][0], 16);
}

static PyObject *inverse(PyObject *module, PyObject *const *args, Py_ssize_t nargs, PyObject *kwnames) {
    State *st = state_of(module);
    PyObject *pose = nargs > 0 ? args[0] : NULL, *seed = nargs > 1 ? args[1] : Py_None;
    Py_ssize_t nkw = kwnames != NULL ? PyTuple_GET_SIZE(kwnames) : 0;
    if (nargs < 1 || nargs + nkw > 2) {
        PyErr_SetString(PyExc_TypeError, "inverse(pose, q_seed=None)");
        return NULL;
    }
    for (Py_ssize_t i = 0; i < nkw; i++) {
        if (!PyUnicode_Check(PyTuple_GET_ITEM(kwnames, i))
            || PyUnicode_CompareWithASCIIString(PyTuple_GET_ITEM(kwnames, i), "q_seed") != 0 || nargs > 1) {
            PyErr_SetString(PyExc_TypeError, "inverse(pose, q_seed=None)");
            return NULL;
        }
        seed = args[nargs + i];
    }
    double T[4][4], q[N_JOINTS], seed4 = 0.0;
    int shaped = read_doubles(&st->np, pose, 4, 4, &T[0][0]);
    if (shaped < 0) return NULL;
    int finite = shaped == 0;
    for (int i = 0; finite && i < 16; i++) finite = isfinite((&T[0][0])[i]);
    if (!finite) return fail(st, PyUnicode_FromString("pose must be a finite 4x4 matrix"));
    if (seed != Py_None) {
        double seed_q[4];
        if (read_vector(&st->np, seed, 4, seed_q, "q_seed") < 0) return NULL;
        seed4 = seed_q[3];
    }
    if (inverse_joints(st, T, seed4, q) < 0) return NULL;
    return new_array(&st->np, st->shape_q, q, N_JOINTS);
}

static PyObject *check_limits(PyObject *module, PyObject *q_obj) {
    State *st = state_of(module);
    double q[N_JOINTS];
    if (read_vector(&st->np, q_obj, N_JOINTS, q, "check_limits") < 0 || limits_error(st, q) < 0) return NULL;
    Py_RETURN_NONE;
}

/* The rotation vector (unit axis times angle, rad) of M = R1 R0^T, R0 and R1 the rotations of two
 * poses: what turns pose 0 into pose 1, in the base frame. M to a unit quaternion by Markley's
 * method, then the canonical (w >= 0) rotation vector with a series for small angles: the steps
 * of scipy's from_matrix(M).as_rotvec() for an orthonormal M (they agree to about 1e-15 rad; the
 * products are summed in another order). NaN when M is not a rotation: its Gram matrix off the
 * identity by more than scipy's tolerance (1e-12 + 1e-5 |I|), a determinant <= 0, or a value not
 * finite; the recogniser refuses a non-finite sample. */
static void rotation_vector(const double R1[4][4], const double R0[4][4], double out[3]) {
    double M[3][3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) M[i][j] = R1[i][0] * R0[j][0] + R1[i][1] * R0[j][1] + R1[i][2] * R0[j][2];
    int valid = 1;
    for (int i = 0; i < 3 && valid; i++)
        for (int j = 0; j < 3 && valid; j++) {
            double g = M[i][0] * M[j][0] + M[i][1] * M[j][1] + M[i][2] * M[j][2], eye = i == j ? 1.0 : 0.0;
            valid = isfinite(g) && fabs(g - eye) <= 1e-12 + 1e-5 * fabs(eye);
        }
    double det = M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) - M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0])
                 + M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0]);
    if (!valid || !(det > 0.0)) {
        out[0] = out[1] = out[2] = NAN;
        return;
    }
    double trace = M[0][0] + M[1][1] + M[2][2], decision[4] = {M[0][0], M[1][1], M[2][2], trace}, q[4];
    int choice = 0;
    for (int c = 1; c < 4; c++)
        if (decision[c] > decision[choice]) choice = c;
    if (choice < 3) {
        int i = choice, j = (i + 1) % 3, k = (j + 1) % 3;
        q[i] = 1.0 - trace + 2.0 * M[i][i];
        q[j] = M[j][i] + M[i][j];
        q[k] = M[k][i] + M[i][k];
        q[3] = M[k][j] - M[j][k];
    } else {
        q[0] = M[2][1] - M[1][2];
        q[1] = M[0][2] - M[2][0];
        q[2] = M[1][0] - M[0][1];
        q[3] = 1.0 + trace;
    }
    double norm = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    double sign = q[3] / norm < 0.0 ? -1.0 : 1.0;
    for (int c = 0; c < 4; c++) q[c] = sign * (q[c] / norm);
    double angle = 2.0 * atan2(sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]), q[3]);
    double scale = angle <= 1e-3 ? 2.0 + angle * angle / 12.0 + 7.0 * angle * angle * angle * angle / 2880.0
                                 : angle / sin(angle / 2.0);
    for (int c = 0; c < 3; c++) out[c] = scale * q[c];
}

static PyObject *rotation_vector_between(PyObject *module, PyObject *const *args, Py_ssize_t nargs) {
    State *st = state_of(module);
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "rotation_vector_between(T1, T0)");
        return NULL;
    }
    double T1[4][4], T0[4][4], out[3];
    for (int a = 0; a < 2; a++) {
        int shaped = read_doubles(&st->np, args[a], 4, 4, a == 0 ? &T1[0][0] : &T0[0][0]);
        if (shaped < 0) return NULL;
        if (shaped == 1) {
            PyErr_SetString(PyExc_ValueError, "rotation_vector_between needs two 4x4 poses");
            return NULL;
        }
    }
    rotation_vector(T1, T0, out);
    return new_array(&st->np, st->shape_vec3, out, 3);
}

static PyMethodDef methods[] = {
    {"forward", (PyCFunction)forward, METH_O,
     "forward(q) -> 4x4 float64 array: the tool-tip pose in the PSM base (RCM) frame for six joint values."},
    {"inverse", (PyCFunction)(void (*)(void))inverse, METH_FASTCALL | METH_KEYWORDS,
     "inverse(pose, q_seed=None) -> (6,) float64 array: joint values that put the tool tip at `pose`.\n\n"
     "Closed form; the roll joint, whose range exceeds one turn, takes the turn nearest q_seed[3].\n"
     "Raises KinematicsError for a non-finite pose, a pose nearer the RCM than SAFE_DISTANCE, or one\n"
     "that needs a joint outside its limits."},
    {"check_limits", (PyCFunction)check_limits, METH_O,
     "check_limits(q): raise KinematicsError naming the first of the six joints outside its limits."},
    {"rotation_vector_between", (PyCFunction)(void (*)(void))rotation_vector_between, METH_FASTCALL,
     "rotation_vector_between(T1, T0) -> (3,) float64 array: the rotation vector (rad) of R1 R0^T for two\n"
     "4x4 poses, as scipy's Rotation.from_matrix(R1 @ R0.T).as_rotvec(); NaN if R1 R0^T is not a rotation."},
    {NULL, NULL, 0, NULL},
};

/* -- the module ---------------------------------------------------------------------- */

static PyObject *table(const double *values, int rows, int cols) {
    PyObject *outer = PyTuple_New(rows);
    for (int i = 0; outer != NULL && i < rows; i++) {
        PyObject *row = PyTuple_New(cols);
        for (int j = 0; row != NULL && j < cols; j++) PyTuple_SET_ITEM(row, j, PyFloat_FromDouble(values[i * cols + j]));
        if (row == NULL) Py_CLEAR(outer);
        else PyTuple_SET_ITEM(outer, i, row);
    }
    return outer;
}

static int read_limits(State *st) {
    PyObject *limits_mod = PyImport_ImportModule("firmware_io.psm_limits");
    if (limits_mod == NULL) return -1;
    PyObject *names = PyObject_GetAttrString(limits_mod, "JOINT_NAMES");
    PyObject *array = PyObject_GetAttrString(limits_mod, "JOINT_LIMITS");
    Py_DECREF(limits_mod);
    PyObject *rows = array != NULL ? PyObject_CallMethod(array, "tolist", NULL) : NULL;
    Py_XDECREF(array);
    int ok = names != NULL && rows != NULL && PyTuple_Check(names) && PyTuple_GET_SIZE(names) == N_JOINTS
             && PyList_Check(rows) && PyList_GET_SIZE(rows) == N_JOINTS;
    for (int i = 0; ok && i < N_JOINTS; i++) {
        PyObject *row = PyList_GET_ITEM(rows, i);
        ok = PyList_Check(row) && PyList_GET_SIZE(row) == 2;
        for (int j = 0; ok && j < 2; j++) ok = (st->limits[i][j] = PyFloat_AsDouble(PyList_GET_ITEM(row, j))) != -1.0
                                                || !PyErr_Occurred();
    }
    Py_XDECREF(rows);
    if (!ok) {
        Py_XDECREF(names);
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ImportError, "firmware_io.psm_limits: unexpected joint tables");
        return -1;
    }
    st->names = names;
    return 0;
}

static int exec_module(PyObject *module) {
    State *st = state_of(module);
    if (numpy_load(&st->np) < 0) return -1;
    if ((st->shape_pose = Py_BuildValue("(ii)", 4, 4)) == NULL || (st->shape_q = Py_BuildValue("(i)", N_JOINTS)) == NULL
        || (st->shape_vec3 = Py_BuildValue("(i)", 3)) == NULL)
        return -1;
    if (read_limits(st) < 0) return -1;
    st->error = PyErr_NewExceptionWithDoc(
        "controller.kinematics.KinematicsError",
        "A pose the PSM cannot or may not reach; the message says which constraint failed.", PyExc_ValueError, NULL);
    if (st->error == NULL || PyModule_AddObjectRef(module, "KinematicsError", st->error) < 0) return -1;
    PyObject *dh = table(&DH[0][0], N_JOINTS, 4), *tip = table(&TOOL_TIP[0][0], 4, 4);
    int added = dh != NULL && tip != NULL && PyModule_AddObjectRef(module, "DH_TABLE", dh) == 0
                && PyModule_AddObjectRef(module, "TOOL_TIP_OFFSET", tip) == 0
                && PyModule_AddObject(module, "SAFE_DISTANCE", PyFloat_FromDouble(SAFE_DISTANCE)) == 0;
    Py_XDECREF(dh);
    Py_XDECREF(tip);
    return added ? 0 : -1;
}

static int traverse(PyObject *module, visitproc visit, void *arg) {
    State *st = state_of(module);
    Py_VISIT(st->error);
    numpy_visit(&st->np, visit, arg);
    Py_VISIT(st->names);
    Py_VISIT(st->shape_pose);
    Py_VISIT(st->shape_q);
    Py_VISIT(st->shape_vec3);
    return 0;
}

static int clear(PyObject *module) {
    State *st = state_of(module);
    Py_CLEAR(st->error);
    numpy_clear(&st->np);
    Py_CLEAR(st->shape_pose);
    Py_CLEAR(st->shape_q);
    Py_CLEAR(st->shape_vec3);
    Py_CLEAR(st->names);
    return 0;
}

static void free_module(void *module) { clear((PyObject *)module); }

static PyModuleDef_Slot slots[] = {{Py_mod_exec, exec_module}, {0, NULL}};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "controller._kinematics",
    "Forward and inverse kinematics of the Classic dVRK PSM; see controller.kinematics.", sizeof(State), methods,
    slots, traverse, clear, free_module,
};

PyMODINIT_FUNC PyInit__kinematics(void) { return PyModuleDef_Init(&module_def); }
