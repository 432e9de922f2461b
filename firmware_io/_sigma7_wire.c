/* The sigma.7 link's frame codec (issue 18): CRC-32, the STATE/FORCE encoders with their
 * finiteness and range checks, the stream decoder, and the constructors of the two message
 * types. It is the only implementation of these; firmware_io.sigma7_frames and
 * firmware_io.sigma7_limits wrap it. The byte layout is docs/protocols.md ("sigma.7 link").
 *
 * The range numbers live in firmware_io/sigma7_limits.py, which hands them over once at
 * import (set_limits); sigma7_frames hands over the message classes (bind). HMAC-SHA256
 * stays Python's hmac.digest (C already), called only on an authenticated link.
 * Floating point: plain IEEE double arithmetic in the order the expressions are written,
 * built with -O2 -ffp-contract=off, so every machine computes the same bits.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#define HEADER_SIZE 18
#define CRC_SIZE 4
#define TAG_SIZE 32
#define STATE_PAYLOAD_SIZE 164
#define FORCE_PAYLOAD_SIZE 56
#define STATE_VALUES 20
#define FORCE_VALUES 7
#define VERSION 1
#define TYPE_STATE 1
#define TYPE_FORCE 2
#define AUTH_FLAG 0x80
#define ALL_BUTTONS 15u

/* ---- what Python hands over at import ---------------------------------------------- */

static struct {
    int set;
    double max_force, max_torque, max_gripper_force, position_limit;
    double max_linear_velocity, max_angular_velocity, max_gripper_velocity, gripper_angle_limit;
} lim;

static PyObject *state_cls, *force_cls, *button_values; /* bound by sigma7_frames */
static double orthonormal_tol = -1.0;

/* numpy, hmac and collections callables, cached at module init */
static PyObject *np_array, *f8_dtype, *counter_cls, *hmac_digest, *str_sha256;
static PyObject *rotation_rows, *shape33, *shape3, *shape63, *shape23, *np_ndarray;
/* interned names */
static PyObject *s_position, *s_rotation, *s_linear_velocity, *s_angular_velocity, *s_gripper_angle,
    *s_gripper_velocity, *s_buttons, *s_sequence, *s_timestamp, *s_force, *s_torque, *s_gripper_force,
    *s_shape, *s_hash_x;

/* reject reasons, the strings firmware_io.sigma7_frames.REJECT_REASONS lists */
enum {
    R_BAD_MAGIC, R_BAD_VERSION, R_BAD_TYPE, R_BAD_LENGTH, R_BAD_CRC, R_BAD_TAG, R_NON_FINITE,
    R_POSITION, R_VELOCITY, R_GRIPPER_ANGLE, R_FORCE, R_TORQUE, R_GRIPPER_FORCE, R_BAD_BUTTONS,
    R_BAD_ROTATION, R_DUPLICATE, R_OLD, R_STALE, N_REASONS
};
static const char *reason_names[N_REASONS] = {
    "bad_magic", "bad_version", "bad_type", "bad_length", "bad_crc", "bad_tag", "non_finite",
    "position_out_of_range", "velocity_out_of_range", "gripper_angle_out_of_range",
    "force_out_of_range", "torque_out_of_range", "gripper_force_out_of_range", "bad_buttons",
    "bad_rotation", "duplicate_sequence", "old_sequence", "stale_timestamp",
};
static PyObject *reasons[N_REASONS];

/* ---- little-endian bytes, whatever the host ----------------------------------------- */

static uint32_t load_u32(const unsigned char *p) {
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static double load_f64(const unsigned char *p) {
    uint64_t u = (uint64_t)load_u32(p) | (uint64_t)load_u32(p + 4) << 32;
    double d;
    memcpy(&d, &u, 8);
    return d;
}

static void store_u32(unsigned char *p, uint32_t v) {
    p[0] = (unsigned char)v; p[1] = (unsigned char)(v >> 8);
    p[2] = (unsigned char)(v >> 16); p[3] = (unsigned char)(v >> 24);
}

static void store_f64(unsigned char *p, double d) {
    uint64_t u;
    memcpy(&u, &d, 8);
    store_u32(p, (uint32_t)u);
    store_u32(p + 4, (uint32_t)(u >> 32));
}

/* ---- CRC-32 (IEEE 802.3, reflected 0xEDB88320: zlib.crc32's) ------------------------ */

static uint32_t crc_table[256];

static void crc_init(void) {
    for (uint32_t n = 0; n < 256; n++) {
        uint32_t c = n;
        for (int k = 0; k < 8; k++)
            c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
        crc_table[n] = c;
    }
}

static uint32_t crc32_of(const unsigned char *p, Py_ssize_t n) {
    uint32_t c = 0xFFFFFFFFu;
    for (Py_ssize_t i = 0; i < n; i++)
        c = crc_table[(c ^ p[i]) & 0xFF] ^ (c >> 8);
    return c ^ 0xFFFFFFFFu;
}

/* ---- the checks --------------------------------------------------------------------- */

static int all_finite(const double *v, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i]))
            return 0;
    return 1;
}

/* Euclidean norm of 3 finite numbers; rescaled only when the squares overflow. */
static double norm3(const double *v) {
    double s = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    if (isinf(s)) {
        double m = fmax(fabs(v[0]), fmax(fabs(v[1]), fabs(v[2])));
        double a = v[0] / m, b = v[1] / m, c = v[2] / m;
        return m * sqrt(a * a + b * b + c * c);
    }
    return sqrt(s);
}

static void rotation_err(const double *r, double *err, double *det) {
    double a = r[0], b = r[1], c = r[2], d = r[3], e = r[4], f = r[5], g = r[6], h = r[7], i = r[8];
    double n00 = a * a + d * d + g * g - 1.0, n11 = b * b + e * e + h * h - 1.0;
    double n22 = c * c + f * f + i * i - 1.0;
    double n01 = a * b + d * e + g * h, n02 = a * c + d * f + g * i, n12 = b * c + e * f + h * i;
    *err = sqrt(n00 * n00 + n11 * n11 + n22 * n22 + 2.0 * (n01 * n01 + n02 * n02 + n12 * n12));
    *det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g);
}

static int beyond(const double *p) {
    return fabs(p[0]) > lim.position_limit || fabs(p[1]) > lim.position_limit
           || fabs(p[2]) > lim.position_limit;
}

/* Which bound finite STATE values break (-1: none), and the figure the sentence quotes. */
enum { V_POSITION, V_SPEED, V_SPIN, V_GRIPPER_VELOCITY, V_GRIPPER_ANGLE, V_FORCE, V_TORQUE, V_GRIPPER_FORCE };

static int state_check(const double *v, double *figure) {
    if (beyond(v))
        return V_POSITION;
    double speed = norm3(v + 12), spin = norm3(v + 15);
    if (speed > lim.max_linear_velocity) { *figure = speed; return V_SPEED; }
    if (spin > lim.max_angular_velocity) { *figure = spin; return V_SPIN; }
    if (fabs(v[19]) > lim.max_gripper_velocity) { *figure = v[19]; return V_GRIPPER_VELOCITY; }
    if (fabs(v[18]) > lim.gripper_angle_limit) { *figure = v[18]; return V_GRIPPER_ANGLE; }
    return -1;
}

static int force_check(const double *v, double *figure) {
    double force = norm3(v), torque = norm3(v + 3);
    if (force > lim.max_force) { *figure = force; return V_FORCE; }
    if (torque > lim.max_torque) { *figure = torque; return V_TORQUE; }
    if (fabs(v[6]) > lim.max_gripper_force) { *figure = v[6]; return V_GRIPPER_FORCE; }
    return -1;
}

static int violation_reason(int violation) {
    static const int map[] = {R_POSITION, R_VELOCITY, R_VELOCITY, R_VELOCITY, R_GRIPPER_ANGLE,
                              R_FORCE, R_TORQUE, R_GRIPPER_FORCE};
    return map[violation];
}

/* A double as Python formats it: 'r' (repr) or 'g' with 6 digits. NULL on error. */
static PyObject *fmt(double x, char code) {
    char *s = PyOS_double_to_string(x, code, code == 'r' ? 0 : 6, code == 'r' ? Py_DTSF_ADD_DOT_0 : 0, NULL);
    if (s == NULL)
        return PyErr_NoMemory();
    PyObject *out = PyUnicode_FromString(s);
    PyMem_Free(s);
    return out;
}

/* The sentence for a violation: "what exceeds which bound". New reference or NULL. */
static PyObject *sentence(int violation, const double *v, double figure) {
    PyObject *a = NULL, *b = NULL, *c = NULL, *out = NULL;
    switch (violation) {
    case V_POSITION:
        if ((a = fmt(v[0], 'r')) && (b = fmt(v[1], 'r')) && (c = fmt(v[2], 'r'))) {
            PyObject *bound = fmt(lim.position_limit, 'r');
            if (bound)
                out = PyUnicode_FromFormat("position [%U, %U, %U] m leaves +-%U m", a, b, c, bound);
            Py_XDECREF(bound);
        }
        break;
    case V_SPEED: case V_SPIN: case V_GRIPPER_VELOCITY: case V_GRIPPER_ANGLE:
    case V_FORCE: case V_TORQUE: case V_GRIPPER_FORCE: {
        static const char *text[] = {
            NULL, "|linear velocity| = %U m/s exceeds %U m/s",
            "|angular velocity| = %U rad/s exceeds %U rad/s",
            "gripper velocity %U rad/s exceeds +-%U rad/s", "gripper angle %U rad leaves +-pi rad",
            "|force| = %U N exceeds the sigma.7's %U N", "|torque| = %U N m exceeds the sigma.7's %U N m",
            "gripper force %U N exceeds the sigma.7's +-%U N",
        };
        const double bounds[] = {0, lim.max_linear_velocity, lim.max_angular_velocity,
                                 lim.max_gripper_velocity, 0, lim.max_force, lim.max_torque,
                                 lim.max_gripper_force};
        if ((a = fmt(figure, 'g')) && (b = fmt(bounds[violation], 'r')))
            out = PyUnicode_FromFormat(text[violation], a, b);
        break;
    }
    }
    Py_XDECREF(a); Py_XDECREF(b); Py_XDECREF(c);
    return out;
}

/* 1 with out filled (in C order) if obj is a float64 buffer of exactly n values, such as a
 * numpy array of any shape and strides (no Python objects made); 0 if it is not one. */
static int array_doubles(PyObject *obj, double *out, Py_ssize_t n) {
    Py_buffer view;
    if (!PyObject_CheckBuffer(obj))
        return 0;
    if (PyObject_GetBuffer(obj, &view, PyBUF_RECORDS_RO) < 0) {
        PyErr_Clear();
        return 0;
    }
    int ok = view.itemsize == 8 && view.len == n * 8 && view.format != NULL
             && (strcmp(view.format, "d") == 0 || strcmp(view.format, "=d") == 0)
             && PyBuffer_ToContiguous(out, &view, n * 8, 'C') == 0;
    PyBuffer_Release(&view);
    if (!ok)
        PyErr_Clear();
    return ok;
}

/* n doubles from such an array or from any sequence of at least n numbers. 0 on success. */
static int doubles_from_sequence(PyObject *seq, double *out, Py_ssize_t n, const char *what) {
    if (array_doubles(seq, out, n))
        return 0;
    PyObject *fast = PySequence_Fast(seq, what);
    if (fast == NULL)
        return -1;
    if (PySequence_Fast_GET_SIZE(fast) < n) {
        PyErr_Format(PyExc_ValueError, "%s needs %zd values, got %zd", what, n, PySequence_Fast_GET_SIZE(fast));
        Py_DECREF(fast);
        return -1;
    }
    PyObject **items = PySequence_Fast_ITEMS(fast);
    for (Py_ssize_t i = 0; i < n; i++) {
        out[i] = PyFloat_AsDouble(items[i]);
        if (out[i] == -1.0 && PyErr_Occurred()) {
            Py_DECREF(fast);
            return -1;
        }
    }
    Py_DECREF(fast);
    return 0;
}

static int limits_ready(void) {
    if (!lim.set)
        PyErr_SetString(PyExc_RuntimeError, "import firmware_io.sigma7_limits before using _sigma7_wire");
    return lim.set;
}

static PyObject *violation_result(int violation, const double *v, double figure) {
    if (violation < 0)
        Py_RETURN_NONE;
    PyObject *text = sentence(violation, v, figure);
    if (text == NULL)
        return NULL;
    PyObject *reason = reasons[violation_reason(violation)];
    return Py_BuildValue("(ON)", reason, text);
}

PyDoc_STRVAR(state_violation_doc,
"state_violation(values) -> (reason, sentence) | None\n\n"
"STATE values (position 3, rotation 9, velocity 3, angular velocity 3, gripper angle,\n"
"gripper velocity) outside what a sigma.7 can report, else None. The values must be\n"
"finite (the caller checks that first, under its own reason).");

static PyObject *py_state_violation(PyObject *mod, PyObject *values) {
    double v[STATE_VALUES], figure = 0.0;
    if (!limits_ready() || doubles_from_sequence(values, v, STATE_VALUES, "STATE values") < 0)
        return NULL;
    int violation = state_check(v, &figure); /* before figure is read */
    return violation_result(violation, v, figure);
}

PyDoc_STRVAR(force_violation_doc,
"force_violation(values) -> (reason, sentence) | None\n\n"
"A FORCE payload (fx fy fz tx ty tz fg) outside the device's range, else None. The values\n"
"must be finite (the caller checks that first, under its own reason).");

static PyObject *py_force_violation(PyObject *mod, PyObject *values) {
    double v[FORCE_VALUES], figure = 0.0;
    if (!limits_ready() || doubles_from_sequence(values, v, FORCE_VALUES, "FORCE values") < 0)
        return NULL;
    int violation = force_check(v, &figure); /* before figure is read */
    return violation_result(violation, v, figure);
}

/* n doubles from an object's float64 array attribute (C-contiguous, native order). */
static int doubles_from_array(PyObject *obj, PyObject *name, double *out, Py_ssize_t n) {
    PyObject *array = PyObject_GetAttr(obj, name);
    if (array == NULL)
        return -1;
    int ok = array_doubles(array, out, n);
    Py_DECREF(array);
    if (!ok)
        PyErr_Format(PyExc_TypeError, "%U must be a float64 array of %zd values", name, n);
    return ok ? 0 : -1;
}

PyDoc_STRVAR(beyond_stops_doc,
"beyond_stops(position) -> bool\n\n"
"Whether a handle position (3 numbers, m) leaves the mechanism's range (+-POSITION_LIMIT per axis).");

static PyObject *py_beyond_stops(PyObject *mod, PyObject *position) {
    double p[3];
    if (!limits_ready() || doubles_from_sequence(position, p, 3, "a position") < 0)
        return NULL;
    return PyBool_FromLong(beyond(p));
}

PyDoc_STRVAR(rotation_error_doc,
"rotation_error(r) -> (err, det)\n\n"
"(||R^T R - I||_F, det R) of a row-major 3x3: 9 numbers, or a float64 3x3 array as it is.");

static PyObject *py_rotation_error(PyObject *mod, PyObject *r) {
    double v[9], err, det;
    if (!array_doubles(r, v, 9)) {
        Py_ssize_t n = PyObject_Length(r);
        if (n != 9)
            return n < 0 ? NULL : PyErr_Format(PyExc_ValueError, "rotation_error needs 9 numbers, got %zd", n);
        if (doubles_from_sequence(r, v, 9, "rotation_error needs 9 numbers") < 0)
            return NULL;
    }
    rotation_err(v, &err, &det);
    return Py_BuildValue("(dd)", err, det);
}

PyDoc_STRVAR(crc32_doc, "crc32(data) -> int\n\nCRC-32 of a bytes-like object, as zlib.crc32 gives it.");

static PyObject *py_crc32(PyObject *mod, PyObject *arg) {
    Py_buffer view;
    if (PyObject_GetBuffer(arg, &view, PyBUF_SIMPLE) < 0)
        return NULL;
    uint32_t c = crc32_of(view.buf, view.len);
    PyBuffer_Release(&view);
    return PyLong_FromUnsignedLong(c);
}

/* ---- encoding ----------------------------------------------------------------------- */

/* The u32 a sequence number must fit, or -1 with ValueError set. */
static int64_t sequence_u32(PyObject *seq) {
    PyObject *index = PyNumber_Index(seq);
    if (index == NULL)
        return -1;
    int overflow;
    long long v = PyLong_AsLongLongAndOverflow(index, &overflow);
    Py_DECREF(index);
    if (v == -1 && PyErr_Occurred())
        return -1;
    if (overflow || v < 0 || v > 0xFFFFFFFFLL) {
        PyErr_Format(PyExc_ValueError, "sequence %S does not fit in a u32", seq);
        return -1;
    }
    return v;
}

/* Header + payload (+ HMAC tag under key, setting AUTH_FLAG) + CRC-32 of what precedes it. */
static PyObject *frame_bytes(long type, uint32_t seq, double ts, const unsigned char *payload,
                             Py_ssize_t len, PyObject *key) {
    if (key != Py_None)
        type |= AUTH_FLAG;
    if (type < 0 || type > 255)
        return PyErr_Format(PyExc_ValueError, "frame type %ld does not fit in a u8", type);
    if (len > 0xFFFF)
        return PyErr_Format(PyExc_ValueError, "payload of %zd bytes does not fit a u16 length", len);
    Py_ssize_t body = HEADER_SIZE + len, tag = key != Py_None ? TAG_SIZE : 0;
    PyObject *out = PyBytes_FromStringAndSize(NULL, body + tag + CRC_SIZE);
    if (out == NULL)
        return NULL;
    unsigned char *p = (unsigned char *)PyBytes_AS_STRING(out);
    p[0] = 'S'; p[1] = '7'; p[2] = VERSION; p[3] = (unsigned char)type;
    p[4] = (unsigned char)len; p[5] = (unsigned char)(len >> 8);
    store_u32(p + 6, seq);
    store_f64(p + 10, ts);
    memcpy(p + HEADER_SIZE, payload, (size_t)len);
    if (tag) {
        PyObject *msg = PyMemoryView_FromMemory((char *)p, body, PyBUF_READ);
        PyObject *digest = msg ? PyObject_CallFunctionObjArgs(hmac_digest, key, msg, str_sha256, NULL) : NULL;
        Py_XDECREF(msg);
        if (digest == NULL || !PyBytes_Check(digest) || PyBytes_GET_SIZE(digest) != TAG_SIZE) {
            if (digest != NULL)
                PyErr_SetString(PyExc_RuntimeError, "hmac.digest did not give 32 bytes");
            Py_XDECREF(digest);
            Py_DECREF(out);
            return NULL;
        }
        memcpy(p + body, PyBytes_AS_STRING(digest), TAG_SIZE);
        Py_DECREF(digest);
    }
    store_u32(p + body + tag, crc32_of(p, body + tag));
    return out;
}

PyDoc_STRVAR(encode_frame_doc,
"encode_frame(frame_type, sequence, timestamp, payload, key=None) -> bytes\n\n"
"Header + payload (+ HMAC tag under `key`, setting AUTH_FLAG) + CRC-32 of everything before it.\n"
"Low level on purpose: tests and fault injection use it to build frames that the typed\n"
"encoders would refuse (non-finite values, bad rotations).");

static PyObject *py_encode_frame(PyObject *mod, PyObject *args, PyObject *kwds) {
    static char *kwlist[] = {"frame_type", "sequence", "timestamp", "payload", "key", NULL};
    long type;
    PyObject *seq_obj, *key = Py_None;
    double ts;
    Py_buffer payload;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "lOdy*|O", kwlist, &type, &seq_obj, &ts, &payload, &key))
        return NULL;
    int64_t seq = sequence_u32(seq_obj);
    PyObject *out = seq < 0 ? NULL : frame_bytes(type, (uint32_t)seq, ts, payload.buf, payload.len, key);
    PyBuffer_Release(&payload);
    return out;
}

static PyObject *refuse(const char *what, int violation, const double *v, double figure) {
    if (violation < 0) {
        PyErr_Format(PyExc_ValueError, "%s holds a non-finite value; it is never put on the wire", what);
    } else {
        PyObject *text = sentence(violation, v, figure);
        if (text != NULL)
            PyErr_Format(PyExc_ValueError, "%s: %U; it is never put on the wire", what, text);
        Py_XDECREF(text);
    }
    return NULL;
}

/* The 164 STATE payload bytes of a Sigma7State into p, checked. 0 on success. */
static int fill_state_payload(PyObject *state, unsigned char *p) {
    double v[STATE_VALUES], figure = 0.0;
    if (!limits_ready() || doubles_from_array(state, s_position, v, 3) < 0
        || doubles_from_array(state, s_rotation, v + 3, 9) < 0
        || doubles_from_array(state, s_linear_velocity, v + 12, 3) < 0
        || doubles_from_array(state, s_angular_velocity, v + 15, 3) < 0)
        return -1;
    PyObject *names[2] = {s_gripper_angle, s_gripper_velocity};
    for (int k = 0; k < 2; k++) {
        PyObject *x = PyObject_GetAttr(state, names[k]);
        if (x == NULL)
            return -1;
        v[18 + k] = PyFloat_AsDouble(x);
        Py_DECREF(x);
        if (v[18 + k] == -1.0 && PyErr_Occurred())
            return -1;
    }
    if (!all_finite(v, STATE_VALUES)) {
        refuse("sigma.7 state", -1, v, 0.0);
        return -1;
    }
    int violation = state_check(v, &figure);
    if (violation >= 0) {
        refuse("sigma.7 state", violation, v, figure);
        return -1;
    }
    PyObject *b = PyObject_GetAttr(state, s_buttons);
    unsigned long mask = b ? PyLong_AsUnsignedLong(b) : 0;
    Py_XDECREF(b);
    if (b == NULL || (mask == (unsigned long)-1 && PyErr_Occurred()))
        return -1;
    if (mask > 0xFFFFFFFFul) {
        PyErr_SetString(PyExc_ValueError, "button mask does not fit in a u32");
        return -1;
    }
    for (int i = 0; i < STATE_VALUES; i++)
        store_f64(p + 8 * i, v[i]);
    store_u32(p + 8 * STATE_VALUES, (uint32_t)mask);
    return 0;
}

PyDoc_STRVAR(state_payload_doc,
"state_payload(state) -> bytes\n\n"
"The 164-byte STATE payload of `state`. Raises ValueError for a non-finite or out-of-range field.");

static PyObject *py_state_payload(PyObject *mod, PyObject *state) {
    unsigned char p[STATE_PAYLOAD_SIZE];
    if (fill_state_payload(state, p) < 0)
        return NULL;
    return PyBytes_FromStringAndSize((const char *)p, STATE_PAYLOAD_SIZE);
}

/* sequence and timestamp of a message; -1 on error. */
static int frame_stamp(PyObject *msg, int64_t *seq, double *ts) {
    PyObject *t = PyObject_GetAttr(msg, s_timestamp);
    if (t == NULL)
        return -1;
    *ts = PyFloat_AsDouble(t);
    Py_DECREF(t);
    if (*ts == -1.0 && PyErr_Occurred())
        return -1;
    PyObject *s = PyObject_GetAttr(msg, s_sequence);
    if (s == NULL)
        return -1;
    *seq = sequence_u32(s);
    Py_DECREF(s);
    return *seq < 0 ? -1 : 0;
}

PyDoc_STRVAR(encode_state_doc,
"encode_state(state, key=None) -> bytes\n\n"
"A STATE frame (AUTH_STATE under `key`). Raises ValueError for a non-finite or out-of-range field.");

static PyObject *py_encode_state(PyObject *mod, PyObject *args, PyObject *kwds) {
    static char *kwlist[] = {"state", "key", NULL};
    PyObject *state, *key = Py_None;
    unsigned char p[STATE_PAYLOAD_SIZE];
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O|O", kwlist, &state, &key))
        return NULL;
    PyObject *t = PyObject_GetAttr(state, s_timestamp);
    double ts = t ? PyFloat_AsDouble(t) : -1.0;
    Py_XDECREF(t);
    if (t == NULL || (ts == -1.0 && PyErr_Occurred()))
        return NULL;
    if (!isfinite(ts))
        return refuse("sigma.7 state timestamp", -1, NULL, 0.0);
    int64_t seq;
    if (fill_state_payload(state, p) < 0 || frame_stamp(state, &seq, &ts) < 0)
        return NULL;
    return frame_bytes(TYPE_STATE, (uint32_t)seq, ts, p, STATE_PAYLOAD_SIZE, key);
}

PyDoc_STRVAR(encode_force_doc,
"encode_force(cmd, key=None) -> bytes\n\n"
"A FORCE frame (AUTH_FORCE under `key`). Raises ValueError for a non-finite value or one\n"
"beyond the sigma.7's force, torque or gripper force (firmware_io.sigma7_limits).");

static PyObject *py_encode_force(PyObject *mod, PyObject *args, PyObject *kwds) {
    static char *kwlist[] = {"cmd", "key", NULL};
    PyObject *cmd, *key = Py_None;
    double v[FORCE_VALUES + 1], figure = 0.0;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O|O", kwlist, &cmd, &key))
        return NULL;
    if (!limits_ready() || doubles_from_array(cmd, s_force, v, 3) < 0
        || doubles_from_array(cmd, s_torque, v + 3, 3) < 0)
        return NULL;
    PyObject *names[2] = {s_gripper_force, s_timestamp};
    for (int k = 0; k < 2; k++) {
        PyObject *x = PyObject_GetAttr(cmd, names[k]);
        if (x == NULL)
            return NULL;
        v[6 + k] = PyFloat_AsDouble(x);
        Py_DECREF(x);
        if (v[6 + k] == -1.0 && PyErr_Occurred())
            return NULL;
    }
    if (!all_finite(v, FORCE_VALUES + 1))
        return refuse("force command", -1, v, 0.0);
    int violation = force_check(v, &figure);
    if (violation >= 0)
        return refuse("force command", violation, v, figure);
    unsigned char p[FORCE_PAYLOAD_SIZE];
    for (int i = 0; i < FORCE_VALUES; i++)
        store_f64(p + 8 * i, v[i]);
    int64_t seq;
    double ts;
    if (frame_stamp(cmd, &seq, &ts) < 0)
        return NULL;
    return frame_bytes(TYPE_FORCE, (uint32_t)seq, ts, p, FORCE_PAYLOAD_SIZE, key);
}

/* ---- the message types' constructors ------------------------------------------------ */

/* The n = prod(dims) values of a float64 field into dst (C order), converted by np.array as
 * Python would and shape-checked (ValueError naming the field). 0 on success. */
static int copy_field(PyObject *value, PyObject *shape, int ndim, const Py_ssize_t *dims, const char *name,
                      unsigned char *dst) {
    Py_ssize_t n = 1;
    for (int k = 0; k < ndim; k++)
        n *= dims[k];
    Py_buffer view;
    if (PyObject_CheckBuffer(value) && PyObject_GetBuffer(value, &view, PyBUF_RECORDS_RO) == 0) {
        int fits = view.ndim == ndim && view.itemsize == 8 && view.format != NULL
                   && (strcmp(view.format, "d") == 0 || strcmp(view.format, "=d") == 0);
        for (int k = 0; fits && k < ndim; k++)
            fits = view.shape[k] == dims[k];
        double tmp[9];
        if (fits && PyBuffer_ToContiguous(tmp, &view, n * 8, 'C') == 0) {
            PyBuffer_Release(&view);
            for (Py_ssize_t i = 0; i < n; i++)
                store_f64(dst + 8 * i, tmp[i]);
            return 0;
        }
        PyBuffer_Release(&view);
        PyErr_Clear();
    } else {
        PyErr_Clear();
    }
    /* anything else (lists, other dtypes, wrong shapes): numpy converts, or says why not */
    PyObject *args[2] = {value, f8_dtype};
    PyObject *array = PyObject_Vectorcall(np_array, args, 2, NULL);
    if (array == NULL)
        return -1;
    PyObject *got = PyObject_GetAttr(array, s_shape);
    int same = got ? PyObject_RichCompareBool(got, shape, Py_EQ) : -1;
    if (same == 0)
        PyErr_Format(PyExc_ValueError, "%s must have shape %R, got %R", name, shape, got);
    Py_XDECREF(got);
    int rc = same == 1 ? copy_field(array, shape, ndim, dims, name, dst) : -1;
    Py_DECREF(array);
    return rc;
}

/* Read-only float64 arrays over one private bytes object of little-endian doubles, as the
 * fields of a message: position, rotation (3x3), linear and angular velocity for a STATE,
 * force and torque for a FORCE. 0 on success. */
static int put_arrays(PyObject *dict, int kind, PyObject *raw);

/* Store name -> value (stolen) in obj's __dict__; -1 on error (value released). */
static int put(PyObject *dict, PyObject *name, PyObject *value) {
    if (value == NULL)
        return -1;
    int rc = PyDict_SetItem(dict, name, value);
    Py_DECREF(value);
    return rc;
}

static PyObject *instance_dict(PyObject *self) {
    PyObject *dict = PyObject_GenericGetDict(self, NULL);
    if (dict != NULL && !PyDict_Check(dict)) {
        Py_DECREF(dict);
        PyErr_SetString(PyExc_TypeError, "a sigma.7 message needs an instance __dict__");
        return NULL;
    }
    return dict;
}

static int bound(void) {
    if (button_values == NULL)
        PyErr_SetString(PyExc_RuntimeError, "import firmware_io.sigma7_frames before using _sigma7_wire");
    return button_values != NULL;
}

PyDoc_STRVAR(init_state_doc,
"init_state(self, position, rotation, linear_velocity, angular_velocity, gripper_angle,\n"
"           gripper_velocity, buttons, sequence, timestamp)\n\n"
"Sigma7State.__init__: private read-only float64 copies of the arrays (shape-checked),\n"
"floats, and the button mask as Buttons (ValueError if it sets bits beyond the four).");

static PyObject *py_init_state(PyObject *mod, PyObject *const *a, Py_ssize_t n) {
    if (n != 10)
        return PyErr_Format(PyExc_TypeError, "init_state takes 10 arguments, got %zd", n);
    if (!bound())
        return NULL;
    PyObject *dict = instance_dict(a[0]);
    if (dict == NULL)
        return NULL;
    static const char *names[] = {"position", "rotation", "linear_velocity", "angular_velocity"};
    static const Py_ssize_t d3[] = {3}, d33[] = {3, 3};
    static const int offsets[] = {0, 3, 12, 15};
    unsigned char block[8 * 18];
    PyObject *mask = NULL;
    for (int k = 0; k < 4; k++)
        if (copy_field(a[1 + k], k == 1 ? shape33 : shape3, k == 1 ? 2 : 1, k == 1 ? d33 : d3, names[k],
                       block + 8 * offsets[k]) < 0)
            goto fail;
    PyObject *raw = PyBytes_FromStringAndSize((const char *)block, sizeof block);
    if (raw == NULL || put_arrays(dict, TYPE_STATE, raw) < 0) {
        Py_XDECREF(raw);
        goto fail;
    }
    Py_DECREF(raw);
    if (put(dict, s_gripper_angle, PyNumber_Float(a[5])) < 0
        || put(dict, s_gripper_velocity, PyNumber_Float(a[6])) < 0)
        goto fail;
    mask = PyNumber_Long(a[7]);
    if (mask == NULL)
        goto fail;
    int overflow;
    long long m = PyLong_AsLongLongAndOverflow(mask, &overflow);
    if (m == -1 && PyErr_Occurred())
        goto fail;
    if (overflow || m < 0 || m > (long long)ALL_BUTTONS) {
        PyObject *hex = PyObject_Format(mask, s_hash_x);
        if (hex != NULL)
            PyErr_Format(PyExc_ValueError, "button mask %U sets bits other than the four Buttons", hex);
        Py_XDECREF(hex);
        goto fail;
    }
    Py_CLEAR(mask);
    if (put(dict, s_buttons, Py_NewRef(PyTuple_GET_ITEM(button_values, m))) < 0
        || put(dict, s_sequence, Py_NewRef(a[8])) < 0
        || put(dict, s_timestamp, PyNumber_Float(a[9])) < 0)
        goto fail;
    Py_DECREF(dict);
    Py_RETURN_NONE;
fail:
    Py_XDECREF(mask);
    Py_DECREF(dict);
    return NULL;
}

PyDoc_STRVAR(init_force_doc,
"init_force(self, force, torque, gripper_force, sequence, timestamp)\n\n"
"ForceCommand.__init__: private read-only float64 copies of force and torque (shape-checked) and floats.");

static PyObject *py_init_force(PyObject *mod, PyObject *const *a, Py_ssize_t n) {
    if (n != 6)
        return PyErr_Format(PyExc_TypeError, "init_force takes 6 arguments, got %zd", n);
    PyObject *dict = instance_dict(a[0]);
    if (dict == NULL)
        return NULL;
    static const Py_ssize_t d3[] = {3};
    unsigned char block[8 * 6];
    int rc = copy_field(a[1], shape3, 1, d3, "force", block) < 0
             || copy_field(a[2], shape3, 1, d3, "torque", block + 24) < 0;
    PyObject *raw = rc ? NULL : PyBytes_FromStringAndSize((const char *)block, sizeof block);
    rc = rc || raw == NULL || put_arrays(dict, TYPE_FORCE, raw) < 0
             || put(dict, s_gripper_force, PyNumber_Float(a[3])) < 0
             || put(dict, s_sequence, Py_NewRef(a[4])) < 0
             || put(dict, s_timestamp, PyNumber_Float(a[5])) < 0;
    Py_XDECREF(raw);
    Py_DECREF(dict);
    if (rc)
        return NULL;
    Py_RETURN_NONE;
}

/* ---- the stream decoder ------------------------------------------------------------- */

typedef struct {
    PyObject_HEAD
    int kind;                /* TYPE_STATE or TYPE_FORCE */
    int type_byte;           /* kind, with AUTH_FLAG when keyed */
    Py_ssize_t payload_size, frame_size;
    PyObject *key;           /* None: unauthenticated */
    unsigned char *buf;
    Py_ssize_t len, cap;
    int in_garbage;
    int busy;                /* inside feed: the HMAC call-back may switch threads */
    int has_last;
    uint32_t last_seq;
    double last_ts;
    PyObject *rejected;      /* collections.Counter */
    Py_ssize_t accepted, missed, skipped_bytes;
} Decoder;

static int decoder_init(Decoder *self, PyObject *args, PyObject *kwds) {
    static char *kwlist[] = {"frame_type", "key", NULL};
    PyObject *frame_type = NULL, *key = Py_None;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "|OO", kwlist, &frame_type, &key))
        return -1;
    if (self->busy) {
        PyErr_SetString(PyExc_RuntimeError, "StreamDecoder.__init__ during feed");
        return -1;
    }
    long kind = TYPE_STATE;
    if (frame_type != NULL) {
        kind = PyLong_Check(frame_type) ? PyLong_AsLong(frame_type) : -1;
        if (kind == -1 && PyErr_Occurred())
            PyErr_Clear();
        if (kind != TYPE_STATE && kind != TYPE_FORCE) {
            PyErr_Format(PyExc_ValueError, "StreamDecoder decodes STATE or FORCE frames, not %R", frame_type);
            return -1;
        }
    }
    PyObject *rejected = PyObject_CallNoArgs(counter_cls);
    if (rejected == NULL)
        return -1;
    Py_XSETREF(self->rejected, rejected);
    Py_INCREF(key);
    Py_XSETREF(self->key, key);
    self->kind = (int)kind;
    self->type_byte = (int)kind | (key != Py_None ? AUTH_FLAG : 0);
    self->payload_size = kind == TYPE_STATE ? STATE_PAYLOAD_SIZE : FORCE_PAYLOAD_SIZE;
    self->frame_size = HEADER_SIZE + self->payload_size + (key != Py_None ? TAG_SIZE : 0) + CRC_SIZE;
    self->len = 0;
    self->in_garbage = 0;
    self->has_last = 0;
    self->last_seq = 0;
    self->last_ts = -INFINITY;
    self->accepted = self->missed = self->skipped_bytes = 0;
    return 0;
}

static void decoder_dealloc(Decoder *self) {
    PyObject_GC_UnTrack(self);
    Py_CLEAR(self->rejected);
    Py_CLEAR(self->key);
    PyMem_Free(self->buf);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int decoder_traverse(Decoder *self, visitproc visit, void *arg) {
    Py_VISIT(self->rejected);
    Py_VISIT(self->key);
    return 0;
}

static int decoder_clear(Decoder *self) {
    Py_CLEAR(self->rejected);
    Py_CLEAR(self->key);
    return 0;
}

static int count(Decoder *self, int reason) {
    PyObject *key = reasons[reason];
    PyObject *old = PyDict_GetItemWithError(self->rejected, key);
    if (old == NULL && PyErr_Occurred())
        return -1;
    long n = old ? PyLong_AsLong(old) : 0;
    if (n == -1 && PyErr_Occurred())
        return -1;
    PyObject *value = PyLong_FromLong(n + 1);
    return put(self->rejected, key, value);
}

/* One read-only (rows, 3) array over the bytes (numpy.ndarray(shape, dtype, buffer)), whose
 * rows are the vectors and rows 1-3 the rotation: views only, no reshape (a frame a ms). */
static int put_arrays(PyObject *dict, int kind, PyObject *raw) {
    PyObject *args = PyTuple_Pack(3, kind == TYPE_STATE ? shape63 : shape23, f8_dtype, raw);
    PyObject *array = args ? PyObject_Call(np_ndarray, args, NULL) : NULL;
    Py_XDECREF(args);
    if (array == NULL)
        return -1;
    int rc;
    if (kind == TYPE_STATE)
        rc = put(dict, s_position, PySequence_GetItem(array, 0)) < 0
             || put(dict, s_rotation, PyObject_GetItem(array, rotation_rows)) < 0
             || put(dict, s_linear_velocity, PySequence_GetItem(array, 4)) < 0
             || put(dict, s_angular_velocity, PySequence_GetItem(array, 5)) < 0;
    else
        rc = put(dict, s_force, PySequence_GetItem(array, 0)) < 0 || put(dict, s_torque, PySequence_GetItem(array, 1)) < 0;
    Py_DECREF(array);
    return rc ? -1 : 0;
}

/* The message of a frame that passed every check (fields set directly: already checked). */
static PyObject *build(Decoder *self, const unsigned char *payload, uint32_t seq, double ts, const double *v,
                       uint32_t buttons) {
    PyObject *cls = self->kind == TYPE_STATE ? state_cls : force_cls;
    PyObject *empty = PyTuple_New(0);
    PyObject *msg = empty ? PyBaseObject_Type.tp_new((PyTypeObject *)cls, empty, NULL) : NULL;
    Py_XDECREF(empty);
    PyObject *dict = msg ? instance_dict(msg) : NULL;
    PyObject *raw = dict ? PyBytes_FromStringAndSize((const char *)payload, self->payload_size) : NULL;
    int rc = raw == NULL || put_arrays(dict, self->kind, raw) < 0;
    Py_XDECREF(raw);
    if (!rc && self->kind == TYPE_STATE)
        rc = put(dict, s_gripper_angle, PyFloat_FromDouble(v[18])) < 0
             || put(dict, s_gripper_velocity, PyFloat_FromDouble(v[19])) < 0
             || put(dict, s_buttons, Py_NewRef(PyTuple_GET_ITEM(button_values, buttons))) < 0;
    else if (!rc)
        rc = put(dict, s_gripper_force, PyFloat_FromDouble(v[6])) < 0;
    rc = rc || put(dict, s_sequence, PyLong_FromUnsignedLong(seq)) < 0
         || put(dict, s_timestamp, PyFloat_FromDouble(ts)) < 0;
    Py_XDECREF(dict);
    if (rc) {
        Py_XDECREF(msg);
        return NULL;
    }
    return msg;
}

/* A frame whose framing and CRC are good: its message (*out), or the reason it is refused
 * (return value >= 0). -2 on a Python error. */
static int check(Decoder *self, const unsigned char *f, PyObject **out) {
    Py_ssize_t body = HEADER_SIZE + self->payload_size;
    if (self->key != Py_None) {
        PyObject *msg = PyMemoryView_FromMemory((char *)f, body, PyBUF_READ);
        PyObject *tag = msg ? PyObject_CallFunctionObjArgs(hmac_digest, self->key, msg, str_sha256, NULL) : NULL;
        Py_XDECREF(msg);
        if (tag == NULL)
            return -2;
        unsigned char diff = !PyBytes_Check(tag) || PyBytes_GET_SIZE(tag) != TAG_SIZE;
        for (int i = 0; !diff && i < TAG_SIZE; i++)  /* every byte: no early exit on a match */
            diff |= (unsigned char)(PyBytes_AS_STRING(tag)[i] ^ f[body + i]);
        Py_DECREF(tag);
        if (diff)
            return R_BAD_TAG;
    }
    uint32_t seq = load_u32(f + 6);
    double ts = load_f64(f + 10), v[STATE_VALUES], figure;
    if (!isfinite(ts))
        return R_NON_FINITE;
    const unsigned char *p = f + HEADER_SIZE;
    uint32_t buttons = 0;
    if (self->kind == TYPE_STATE) {
        for (int i = 0; i < STATE_VALUES; i++)
            v[i] = load_f64(p + 8 * i);
        if (!all_finite(v, STATE_VALUES))
            return R_NON_FINITE;
        int violation = state_check(v, &figure);
        if (violation >= 0)
            return violation_reason(violation);
        buttons = load_u32(p + 8 * STATE_VALUES);
        if (buttons & ~ALL_BUTTONS)
            return R_BAD_BUTTONS;
        double err, det;
        rotation_err(v + 3, &err, &det);
        if (!(err < orthonormal_tol && det > 0.0))
            return R_BAD_ROTATION;
    } else {
        for (int i = 0; i < FORCE_VALUES; i++)
            v[i] = load_f64(p + 8 * i);
        if (!all_finite(v, FORCE_VALUES))
            return R_NON_FINITE;
        int violation = force_check(v, &figure);
        if (violation >= 0)
            return violation_reason(violation);
    }
    if (self->has_last && seq == self->last_seq)
        return R_DUPLICATE;
    if (self->has_last && seq < self->last_seq)
        return R_OLD;
    if (ts < self->last_ts)
        return R_STALE;
    if (self->has_last)
        self->missed += (Py_ssize_t)(seq - self->last_seq - 1);
    self->has_last = 1;
    self->last_seq = seq;
    self->last_ts = ts;
    self->accepted += 1;
    *out = build(self, p, seq, ts, v, buttons);
    return *out == NULL ? -2 : -1;
}

static Py_ssize_t find_magic(const unsigned char *buf, Py_ssize_t from, Py_ssize_t n) {
    for (Py_ssize_t i = from; i + 1 < n; i++) {
        const unsigned char *s = memchr(buf + i, 'S', (size_t)(n - 1 - i));
        if (s == NULL)
            return -1;
        i = s - buf;
        if (buf[i + 1] == '7')
            return i;
    }
    return -1;
}

static int reject(Decoder *self, int reason) {
    self->in_garbage = 1; /* the bytes up to the next magic belong to this rejection */
    return count(self, reason);
}

PyDoc_STRVAR(feed_doc,
"feed(data) -> list\n\nEvery complete valid frame in the bytes so far, oldest first. Never raises on bytes.");

static PyObject *decoder_feed(Decoder *self, PyObject *arg) {
    Py_buffer data;
    if (self->rejected == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "StreamDecoder.__init__ was not called");
        return NULL;
    }
    if (!bound() || !limits_ready())
        return NULL;
    if (self->busy) {
        PyErr_SetString(PyExc_RuntimeError, "StreamDecoder.feed called again before it returned (another thread?)");
        return NULL;
    }
    if (PyObject_GetBuffer(arg, &data, PyBUF_SIMPLE) < 0)
        return NULL;
    if (self->len + data.len > self->cap) {
        Py_ssize_t cap = self->cap * 2 > self->len + data.len ? self->cap * 2 : self->len + data.len;
        unsigned char *grown = PyMem_Realloc(self->buf, (size_t)cap);
        if (grown == NULL) {
            PyBuffer_Release(&data);
            return PyErr_NoMemory();
        }
        self->buf = grown;
        self->cap = cap;
    }
    memcpy(self->buf + self->len, data.buf, (size_t)data.len);
    self->len += data.len;
    PyBuffer_Release(&data);

    PyObject *out = PyList_New(0);
    if (out == NULL)
        return NULL;
    self->busy = 1;
    unsigned char *buf = self->buf;
    Py_ssize_t n = self->len, pos = 0, body = self->frame_size - CRC_SIZE;
    for (;;) {
        Py_ssize_t start = find_magic(buf, pos, n);
        if (start != pos) {
            Py_ssize_t keep = n > 0 && buf[n - 1] == 'S'; /* may be the first half of a magic */
            Py_ssize_t stop = start >= 0 ? start : (n - keep > pos ? n - keep : pos);
            if (stop > pos) {
                if (!self->in_garbage) {
                    self->in_garbage = 1;
                    if (count(self, R_BAD_MAGIC) < 0)
                        goto error;
                }
                self->skipped_bytes += stop - pos;
            }
            pos = stop;
            if (start < 0)
                break;
        }
        if (n - pos < HEADER_SIZE)
            break;
        const unsigned char *f = buf + pos;
        Py_ssize_t length = f[4] | f[5] << 8;
        int rc;
        if (f[2] != VERSION)
            rc = reject(self, R_BAD_VERSION);
        else if (f[3] != self->type_byte)
            rc = reject(self, R_BAD_TYPE);
        else if (length != self->payload_size)
            rc = reject(self, R_BAD_LENGTH);
        else if (n - pos < self->frame_size)
            break; /* a plausible frame, still arriving */
        else if (crc32_of(f, body) != load_u32(f + body))
            rc = reject(self, R_BAD_CRC);
        else {
            PyObject *message = NULL;
            int reason = check(self, f, &message);
            if (reason == -2)
                goto error;
            pos += self->frame_size;
            self->in_garbage = 0;
            if (reason >= 0)
                rc = count(self, reason);
            else {
                rc = PyList_Append(out, message);
                Py_DECREF(message);
            }
            if (rc < 0)
                goto error;
            continue;
        }
        if (rc < 0)
            goto error;
        pos += 1;
    }
    memmove(buf, buf + pos, (size_t)(n - pos));
    self->len = n - pos;
    self->busy = 0;
    return out;
error:
    memmove(buf, buf + pos, (size_t)(n - pos));
    self->len = n - pos;
    self->busy = 0;
    Py_DECREF(out);
    return NULL;
}

static PyObject *decoder_buffered(Decoder *self, void *closure) {
    return PyLong_FromSsize_t(self->len);
}

static PyMethodDef decoder_methods[] = {
    {"feed", (PyCFunction)decoder_feed, METH_O, feed_doc},
    {"__class_getitem__", Py_GenericAlias, METH_O | METH_CLASS, "StreamDecoder[Sigma7State] in annotations"},
    {NULL},
};

static PyMemberDef decoder_members[] = {
    {"rejected", T_OBJECT, offsetof(Decoder, rejected), READONLY, "refused frames by reason (a Counter)"},
    {"accepted", T_PYSSIZET, offsetof(Decoder, accepted), READONLY, "frames accepted"},
    {"missed", T_PYSSIZET, offsetof(Decoder, missed), READONLY,
     "sequence numbers skipped between accepted frames (lost frames)"},
    {"skipped_bytes", T_PYSSIZET, offsetof(Decoder, skipped_bytes), READONLY, "bytes skipped while rescanning"},
    {NULL},
};

static PyGetSetDef decoder_getset[] = {
    {"buffered", (getter)decoder_buffered, NULL, "bytes kept for an incomplete frame (< MAX_FRAME)", NULL},
    {NULL},
};

PyDoc_STRVAR(decoder_doc,
"StreamDecoder(frame_type=FrameType.STATE, key=None)\n\n"
"Turns arbitrary byte chunks into valid messages of one type; see docs/protocols.md.\n\n"
"Frames may be split or merged across `feed` calls. After a bad frame the decoder\n"
"rescans from the byte after its magic, so a corrupted length cannot swallow the good\n"
"frames behind it. Only accepted frames move the sequence and timestamp forward. The\n"
"buffer never keeps more than one incomplete frame (< MAX_FRAME bytes) between calls.\n"
"With `key` it accepts only AUTH_ frames whose HMAC-SHA256 tag is right.");

static PyTypeObject DecoderType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "firmware_io._sigma7_wire.StreamDecoder",
    .tp_basicsize = sizeof(Decoder),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = decoder_doc,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)decoder_init,
    .tp_dealloc = (destructor)decoder_dealloc,
    .tp_traverse = (traverseproc)decoder_traverse,
    .tp_clear = (inquiry)decoder_clear,
    .tp_methods = decoder_methods,
    .tp_members = decoder_members,
    .tp_getset = decoder_getset,
};

/* ---- what Python hands over ---------------------------------------------------------- */

PyDoc_STRVAR(set_limits_doc,
"set_limits(*, max_force, max_torque, max_gripper_force, position_limit, max_linear_velocity,\n"
"           max_angular_velocity, max_gripper_velocity, gripper_angle_limit)\n\n"
"The sigma.7's range, from firmware_io.sigma7_limits (called once, at its import).");

static PyObject *py_set_limits(PyObject *mod, PyObject *args, PyObject *kwds) {
    static char *kwlist[] = {"max_force", "max_torque", "max_gripper_force", "position_limit",
                             "max_linear_velocity", "max_angular_velocity", "max_gripper_velocity",
                             "gripper_angle_limit", NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "$dddddddd", kwlist, &lim.max_force, &lim.max_torque,
                                     &lim.max_gripper_force, &lim.position_limit, &lim.max_linear_velocity,
                                     &lim.max_angular_velocity, &lim.max_gripper_velocity,
                                     &lim.gripper_angle_limit))
        return NULL;
    lim.set = 1;
    Py_RETURN_NONE;
}

PyDoc_STRVAR(bind_doc,
"bind(state_cls, force_cls, button_values, orthonormal_tol)\n\n"
"The message classes the decoder builds, the 16 Buttons values by mask, and the rotation\n"
"tolerance, from firmware_io.sigma7_frames (called once, at its import).");

static PyObject *py_bind(PyObject *mod, PyObject *args) {
    PyObject *s, *f, *b;
    double tol;
    if (!PyArg_ParseTuple(args, "O!O!O!d", &PyType_Type, &s, &PyType_Type, &f, &PyTuple_Type, &b, &tol))
        return NULL;
    if (PyTuple_GET_SIZE(b) != (Py_ssize_t)ALL_BUTTONS + 1)
        return PyErr_Format(PyExc_ValueError, "button_values must hold %u values", ALL_BUTTONS + 1);
    Py_INCREF(s); Py_XSETREF(state_cls, s);
    Py_INCREF(f); Py_XSETREF(force_cls, f);
    Py_INCREF(b); Py_XSETREF(button_values, b);
    orthonormal_tol = tol;
    Py_RETURN_NONE;
}

static PyMethodDef module_methods[] = {
    {"set_limits", (PyCFunction)(void (*)(void))py_set_limits, METH_VARARGS | METH_KEYWORDS, set_limits_doc},
    {"bind", py_bind, METH_VARARGS, bind_doc},
    {"crc32", py_crc32, METH_O, crc32_doc},
    {"rotation_error", py_rotation_error, METH_O, rotation_error_doc},
    {"state_violation", py_state_violation, METH_O, state_violation_doc},
    {"force_violation", py_force_violation, METH_O, force_violation_doc},
    {"beyond_stops", py_beyond_stops, METH_O, beyond_stops_doc},
    {"encode_frame", (PyCFunction)(void (*)(void))py_encode_frame, METH_VARARGS | METH_KEYWORDS, encode_frame_doc},
    {"state_payload", py_state_payload, METH_O, state_payload_doc},
    {"encode_state", (PyCFunction)(void (*)(void))py_encode_state, METH_VARARGS | METH_KEYWORDS, encode_state_doc},
    {"encode_force", (PyCFunction)(void (*)(void))py_encode_force, METH_VARARGS | METH_KEYWORDS, encode_force_doc},
    {"init_state", (PyCFunction)(void (*)(void))py_init_state, METH_FASTCALL, init_state_doc},
    {"init_force", (PyCFunction)(void (*)(void))py_init_force, METH_FASTCALL, init_force_doc},
    {NULL},
};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "firmware_io._sigma7_wire",
    "The sigma.7 link's frame codec in C (issue 18); use it through firmware_io.sigma7_frames.",
    -1, module_methods,
};

static PyObject *attr_of(const char *module, const char *name) {
    PyObject *m = PyImport_ImportModule(module);
    if (m == NULL)
        return NULL;
    PyObject *a = PyObject_GetAttrString(m, name);
    Py_DECREF(m);
    return a;
}

static int intern(PyObject **slot, const char *text) {
    *slot = PyUnicode_InternFromString(text);
    return *slot == NULL ? -1 : 0;
}

PyMODINIT_FUNC PyInit__sigma7_wire(void) {
    crc_init();
    if (PyType_Ready(&DecoderType) < 0)
        return NULL;
    PyObject *lo = PyLong_FromLong(1), *hi = PyLong_FromLong(4);
    rotation_rows = lo && hi ? PySlice_New(lo, hi, NULL) : NULL;
    Py_XDECREF(lo); Py_XDECREF(hi);
    if (rotation_rows == NULL)
        return NULL;
    for (int k = 0; k < N_REASONS; k++)
        if (intern(&reasons[k], reason_names[k]) < 0)
            return NULL;
    if (intern(&s_position, "position") < 0 || intern(&s_rotation, "rotation") < 0
        || intern(&s_linear_velocity, "linear_velocity") < 0 || intern(&s_angular_velocity, "angular_velocity") < 0
        || intern(&s_gripper_angle, "gripper_angle") < 0 || intern(&s_gripper_velocity, "gripper_velocity") < 0
        || intern(&s_buttons, "buttons") < 0 || intern(&s_sequence, "sequence") < 0
        || intern(&s_timestamp, "timestamp") < 0 || intern(&s_force, "force") < 0
        || intern(&s_torque, "torque") < 0 || intern(&s_gripper_force, "gripper_force") < 0
        || intern(&s_shape, "shape") < 0
        || intern(&s_hash_x, "#x") < 0 || intern(&str_sha256, "sha256") < 0)
        return NULL;
    shape33 = Py_BuildValue("(ii)", 3, 3);
    shape3 = Py_BuildValue("(i)", 3);
    shape63 = Py_BuildValue("(ii)", 6, 3);
    shape23 = Py_BuildValue("(ii)", 2, 3);
    np_array = attr_of("numpy", "array");
    np_ndarray = attr_of("numpy", "ndarray");
    PyObject *dtype = attr_of("numpy", "dtype");
    f8_dtype = dtype ? PyObject_CallFunction(dtype, "s", "<f8") : NULL;
    Py_XDECREF(dtype);
    counter_cls = attr_of("collections", "Counter");
    hmac_digest = attr_of("hmac", "digest");
    if (!shape33 || !shape3 || !shape63 || !shape23 || !np_array || !np_ndarray || !f8_dtype || !counter_cls
        || !hmac_digest)
        return NULL;
    PyObject *m = PyModule_Create(&module_def);
    if (m == NULL)
        return NULL;
    Py_INCREF(&DecoderType);
    if (PyModule_AddObject(m, "StreamDecoder", (PyObject *)&DecoderType) < 0
        || PyModule_AddIntConstant(m, "HEADER_SIZE", HEADER_SIZE) < 0
        || PyModule_AddIntConstant(m, "CRC_SIZE", CRC_SIZE) < 0
        || PyModule_AddIntConstant(m, "TAG_SIZE", TAG_SIZE) < 0
        || PyModule_AddIntConstant(m, "STATE_PAYLOAD_SIZE", STATE_PAYLOAD_SIZE) < 0
        || PyModule_AddIntConstant(m, "FORCE_PAYLOAD_SIZE", FORCE_PAYLOAD_SIZE) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    PyObject *names = PyTuple_New(N_REASONS);
    if (names == NULL) {
        Py_DECREF(m);
        return NULL;
    }
    for (int k = 0; k < N_REASONS; k++) {
        Py_INCREF(reasons[k]);
        PyTuple_SET_ITEM(names, k, reasons[k]);
    }
    if (PyModule_AddObject(m, "REASONS", names) < 0) {
        Py_DECREF(names);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
