/* The PSM joint bus's per-frame work, compiled: DBC-laid-out frames <-> values, and the joint checks.
 *
 * Four frames cross each arm's bus every millisecond, and each end also checks the joint
 * values against the limits and the tracking tolerance; in Python that was a large share
 * of a lock-step tick. Nothing here knows psm.dbc: `firmware_io.dbc_layout` hands every
 * message's layout (byte offset and struct code of each signal, as cantools parsed them)
 * to `Layout`, and `firmware_io.psm_limits` hands its tables to `JointLimits`.
 *
 * The socketcand client (`firmware_io.socketcand_bus`) turns the daemon's ASCII lines into
 * can.Message objects here too (`socketcand_frames`), with the same message builder, and
 * writes its frames' `< send ... >` lines (`socketcand_send_line`).
 *
 * Floats are IEEE: float32 signals round to nearest, a value beyond float32 is written as
 * +-inf (as cantools writes it). Build with -O2 -ffp-contract=off: no fused multiply-add,
 * so every machine computes the same bits.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* the slots of can.Message (python-can 4), all set on every message built here */
#define N_SLOTS 12
static const char *SLOT_NAMES[N_SLOTS] = {
    "timestamp", "arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame", "channel",
    "dlc", "data", "is_fd", "is_rx", "bitrate_switch", "error_state_indicator",
};
enum { S_TIMESTAMP, S_ID, S_EXTENDED, S_REMOTE, S_ERROR, S_CHANNEL, S_DLC, S_DATA, S_FD, S_RX, S_BRS, S_ESI };
static PyObject *slot_str[N_SLOTS];
#ifdef Py_T_OBJECT_EX
#define MEMBER_OBJECT_EX Py_T_OBJECT_EX
#else
#define MEMBER_OBJECT_EX T_OBJECT_EX
#endif
#ifdef Py_READONLY
#define MEMBER_READONLY Py_READONLY
#else
#define MEMBER_READONLY READONLY
#endif
static PyObject *empty_tuple, *zero_float;
static PyObject *str_bad_length, *str_non_finite, *str_bad_enum;

/* --- messages ----------------------------------------------------------------------- */
/* can.Message's slots are member descriptors: an object pointer at a fixed offset of the
 * instance. Reading and writing them there (what the descriptors themselves do) costs a
 * load and a store; the offsets are looked up once per message class. */

typedef struct {
    PyTypeObject *type;
    Py_ssize_t offset[N_SLOTS];
} SlotOffsets;

static SlotOffsets known_class;

static const SlotOffsets *
slot_offsets(PyTypeObject *type)
{
    if (known_class.type == type)
        return &known_class;
    SlotOffsets found = {type, {0}};
    for (int i = 0; i < N_SLOTS; i++) {
        PyObject *descr = PyObject_GetAttr((PyObject *)type, slot_str[i]);
        if (descr == NULL)
            return NULL;
        int is_slot = Py_IS_TYPE(descr, &PyMemberDescr_Type) &&
                      ((PyMemberDescrObject *)descr)->d_member->type == MEMBER_OBJECT_EX &&
                      !(((PyMemberDescrObject *)descr)->d_member->flags & MEMBER_READONLY);
        if (is_slot)
            found.offset[i] = ((PyMemberDescrObject *)descr)->d_member->offset;
        Py_DECREF(descr);
        if (!is_slot) {
            PyErr_Format(PyExc_TypeError, "%s.%U is not a writable slot", type->tp_name, slot_str[i]);
            return NULL;
        }
    }
    Py_XDECREF(known_class.type);
    Py_INCREF(type);
    known_class = found;
    return &known_class;
}

/* A new instance of `type` (can.Message) with every slot set from `values` (references stolen). */
static PyObject *
new_message(PyTypeObject *type, PyObject **values)
{
    const SlotOffsets *slots = slot_offsets(type);
    PyObject *msg = slots == NULL ? NULL : type->tp_new(type, empty_tuple, NULL);
    for (int i = 0; i < N_SLOTS; i++) {
        if (msg == NULL) {
            Py_DECREF(values[i]);
            continue;
        }
        PyObject **slot = (PyObject **)((char *)msg + slots->offset[i]);
        Py_XSETREF(*slot, values[i]);
    }
    return msg;
}

static PyObject *
message_copy(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "message_copy(msg, channel, is_rx) takes 3 arguments");
        return NULL;
    }
    PyObject *msg = args[0], *values[N_SLOTS];
    const SlotOffsets *slots = slot_offsets(Py_TYPE(msg));
    int is_rx = PyObject_IsTrue(args[2]);
    if (slots == NULL || is_rx < 0)
        return NULL;
    for (int i = 0; i < N_SLOTS; i++) {
        values[i] = *(PyObject **)((char *)msg + slots->offset[i]);
        if (values[i] == NULL) {
            PyErr_Format(PyExc_AttributeError, "the message to copy has no %U", slot_str[i]);
            return NULL;
        }
    }
    PyObject *data = PyByteArray_FromObject(values[S_DATA]);  /* the receiver's own bytes */
    if (data == NULL)
        return NULL;
    for (int i = 0; i < N_SLOTS; i++)
        Py_INCREF(values[i]);
    Py_SETREF(values[S_DATA], data);
    Py_SETREF(values[S_CHANNEL], Py_NewRef(args[1]));
    Py_SETREF(values[S_RX], PyBool_FromLong(is_rx));
    return new_message(Py_TYPE(msg), values);
}

/* --- Layout ------------------------------------------------------------------------- */

typedef struct {
    Py_ssize_t offset;
    int size;        /* bytes */
    int is_float;
    int is_signed;
    PyObject *names;  /* enum signal: dict raw int -> name; else NULL */
    PyObject *values; /* enum signal: dict name -> raw int; else NULL */
} Field;

typedef struct {
    PyObject_HEAD
    PyObject *name;
    Py_ssize_t length;
    Py_ssize_t n_fields;
    Field *fields;
    Py_ssize_t n_groups;
    Py_ssize_t *groups;   /* 0: one value; n > 0: a tuple of n values */
    int finite;
    PyTypeObject *frame;  /* a tuple subclass (NamedTuple), or NULL for a plain tuple */
    PyTypeObject *message_type;
    PyObject *header[N_SLOTS];  /* the message slots every frame of this layout shares */
} Layout;

static void
Layout_dealloc(Layout *self)
{
    for (Py_ssize_t i = 0; i < self->n_fields; i++) {
        Py_XDECREF(self->fields[i].names);
        Py_XDECREF(self->fields[i].values);
    }
    PyMem_Free(self->fields);
    PyMem_Free(self->groups);
    Py_XDECREF(self->name);
    Py_XDECREF(self->frame);
    Py_XDECREF(self->message_type);
    for (int i = 0; i < N_SLOTS; i++)
        Py_XDECREF(self->header[i]);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int
parse_code(const char *code, Field *f)
{
    if (strlen(code) != 1)
        return -1;
    switch (code[0]) {
    case 'b': case 'B': f->size = 1; break;
    case 'h': case 'H': f->size = 2; break;
    case 'i': case 'I': case 'f': f->size = 4; break;
    case 'q': case 'Q': case 'd': f->size = 8; break;
    default: return -1;
    }
    f->is_float = code[0] == 'f' || code[0] == 'd';
    f->is_signed = f->is_float || (code[0] >= 'a' && code[0] <= 'z');
    return 0;
}

static int
parse_fields(Layout *self, PyObject *fields, PyObject *enums)
{
    PyObject *seq = PySequence_Fast(fields, "fields must be a sequence of (offset, code)");
    if (seq == NULL)
        return -1;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq), end = 0;
    self->fields = PyMem_Calloc(n ? n : 1, sizeof(Field));
    if (self->fields == NULL) {
        Py_DECREF(seq);
        PyErr_NoMemory();
        return -1;
    }
    self->n_fields = n;
    for (Py_ssize_t i = 0; i < n; i++) {
        Field *f = &self->fields[i];
        const char *code;
        if (!PyArg_ParseTuple(PySequence_Fast_GET_ITEM(seq, i), "ns", &f->offset, &code))
            goto fail;
        /* in order and apart: a frame of at most 64 bytes has at most 64 fields */
        if (parse_code(code, f) < 0 || f->offset < end || f->offset + f->size > self->length) {
            PyErr_Format(PyExc_ValueError, "%U: field %zd (%zd, %s) overlaps another or does not fit a "
                         "%zd-byte frame", self->name, i, f->offset, code, self->length);
            goto fail;
        }
        end = f->offset + f->size;
    }
    Py_DECREF(seq);
    if (enums == NULL || enums == Py_None)
        return 0;
    seq = PySequence_Fast(enums, "enums must be a sequence of dicts or None");
    if (seq == NULL)
        return -1;
    if (PySequence_Fast_GET_SIZE(seq) != self->n_fields) {
        PyErr_Format(PyExc_ValueError, "%U: enums needs one entry per field", self->name);
        goto fail;
    }
    for (Py_ssize_t i = 0; i < self->n_fields; i++) {
        PyObject *names = PySequence_Fast_GET_ITEM(seq, i), *key, *value;
        Field *f = &self->fields[i];
        if (names == Py_None)
            continue;
        if (!PyDict_Check(names) || f->is_float) {
            PyErr_Format(PyExc_ValueError, "%U: field %zd: an enum is a dict on an integer field", self->name, i);
            goto fail;
        }
        f->names = Py_NewRef(names);
        f->values = PyDict_New();
        if (f->values == NULL)
            goto fail;
        Py_ssize_t pos = 0;
        while (PyDict_Next(names, &pos, &key, &value))
            if (PyDict_SetItem(f->values, value, key) < 0)
                goto fail;
    }
    Py_DECREF(seq);
    return 0;
fail:
    Py_DECREF(seq);
    return -1;
}

static int
parse_shape(Layout *self, PyObject *shape)
{
    Py_ssize_t n = shape == NULL || shape == Py_None ? self->n_fields : PySequence_Length(shape), total = 0;
    if (n < 0)
        return -1;
    self->n_groups = n;
    self->groups = PyMem_Calloc(n ? n : 1, sizeof(Py_ssize_t));
    if (self->groups == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    for (Py_ssize_t g = 0; g < n; g++) {
        if (shape != NULL && shape != Py_None) {
            PyObject *item = PySequence_GetItem(shape, g);
            if (item == NULL)
                return -1;
            self->groups[g] = PyLong_AsSsize_t(item);
            Py_DECREF(item);
            if (self->groups[g] < 0) {
                if (!PyErr_Occurred())
                    PyErr_Format(PyExc_ValueError, "%U: a shape entry is 0 or a tuple length", self->name);
                return -1;
            }
        }
        Py_ssize_t width = self->groups[g] ? self->groups[g] : 1;
        for (Py_ssize_t k = total; k < total + width && k < self->n_fields; k++)
            if (self->fields[k].names != NULL && self->groups[g] != 0) {
                PyErr_Format(PyExc_ValueError, "%U: an enum field must stand alone in the shape", self->name);
                return -1;
            }
        total += width;
    }
    if (total != self->n_fields) {
        PyErr_Format(PyExc_ValueError, "%U: shape covers %zd values, the layout has %zd", self->name, total,
                     self->n_fields);
        return -1;
    }
    return 0;
}

static PyObject *
Layout_new(PyTypeObject *type, PyObject *args, PyObject *kwargs)
{
    static char *keywords[] = {"name", "length", "fields", "shape", "enums", "finite", "frame", "message_type",
                               "frame_id", "is_extended_id", "is_fd", "bitrate_switch", NULL};
    PyObject *name, *fields, *shape = NULL, *enums = NULL, *frame = Py_None, *message_type = NULL;
    PyObject *frame_id = NULL;
    Py_ssize_t length;
    int finite = 0, extended = 0, fd = 0, brs = 0;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "UnO|$OOpOOOppp:Layout", keywords, &name, &length, &fields,
                                     &shape, &enums, &finite, &frame, &message_type, &frame_id, &extended, &fd,
                                     &brs))
        return NULL;
    if (length < 0 || length > 64) {
        PyErr_Format(PyExc_ValueError, "%U: a CAN (FD) frame holds 0-64 bytes, not %zd", name, length);
        return NULL;
    }
    if (frame != Py_None && (!PyType_Check(frame) || !PyType_IsSubtype((PyTypeObject *)frame, &PyTuple_Type))) {
        PyErr_Format(PyExc_TypeError, "%U: frame must be a tuple subclass", name);
        return NULL;
    }
    if (message_type != NULL && !PyType_Check(message_type)) {
        PyErr_Format(PyExc_TypeError, "%U: message_type must be a class", name);
        return NULL;
    }
    Layout *self = (Layout *)type->tp_alloc(type, 0);
    if (self == NULL)
        return NULL;
    self->name = Py_NewRef(name);
    self->length = length;
    self->finite = finite;
    if (parse_fields(self, fields, enums) < 0 || parse_shape(self, shape) < 0)
        goto fail;
    if (frame != Py_None) {
        self->frame = (PyTypeObject *)Py_NewRef(frame);
        if (self->frame->tp_itemsize != sizeof(PyObject *)) {
            PyErr_Format(PyExc_TypeError, "%U: frame must be a plain tuple subclass", name);
            goto fail;
        }
    }
    if (message_type != NULL) {
        self->message_type = (PyTypeObject *)Py_NewRef(message_type);
        self->header[S_TIMESTAMP] = Py_NewRef(zero_float);
        self->header[S_ID] = frame_id != NULL ? PyNumber_Index(frame_id) : PyLong_FromLong(0);
        self->header[S_EXTENDED] = PyBool_FromLong(extended);
        self->header[S_REMOTE] = Py_NewRef(Py_False);
        self->header[S_ERROR] = Py_NewRef(Py_False);
        self->header[S_CHANNEL] = Py_NewRef(Py_None);
        self->header[S_DLC] = PyLong_FromSsize_t(length);
        self->header[S_FD] = PyBool_FromLong(fd);
        self->header[S_RX] = Py_NewRef(Py_True);
        self->header[S_BRS] = PyBool_FromLong(brs);
        self->header[S_ESI] = Py_NewRef(Py_False);
        if (self->header[S_ID] == NULL || self->header[S_DLC] == NULL)
            goto fail;
    }
    return (PyObject *)self;
fail:
    Py_DECREF(self);
    return NULL;
}

static int
put_integer(Layout *self, Py_ssize_t i, PyObject *value, uint8_t *out)
{
    const Field *f = &self->fields[i];
    PyObject *raw = NULL;
    if (f->values != NULL) {
        raw = PyDict_GetItemWithError(f->values, value);
        if (raw == NULL) {
            if (!PyErr_Occurred())
                PyErr_Format(PyExc_KeyError, "%U: %R is not a value of field %zd", self->name, value, i);
            return -1;
        }
        value = raw;
    }
    int bits = 8 * f->size, overflow = 0;
    uint64_t word;
    if (f->is_signed) {
        long long v = PyLong_AsLongLongAndOverflow(value, &overflow);
        if (v == -1 && PyErr_Occurred())
            return -1;
        if (overflow || (bits < 64 && (v < -(1LL << (bits - 1)) || v >= (1LL << (bits - 1)))))
            goto out_of_range;
        word = (uint64_t)v;
    } else {
        long long v = PyLong_AsLongLongAndOverflow(value, &overflow);
        if (v == -1 && PyErr_Occurred())
            return -1;
        if (overflow < 0 || (!overflow && v < 0))
            goto out_of_range;
        if (!overflow) {
            word = (uint64_t)v;
        } else {  /* at least 2^63: only a 64-bit field holds it */
            PyObject *index = PyNumber_Index(value);
            if (index == NULL)
                return -1;
            word = PyLong_AsUnsignedLongLong(index);
            Py_DECREF(index);
            if (word == (uint64_t)-1 && PyErr_Occurred()) {
                if (!PyErr_ExceptionMatches(PyExc_OverflowError))
                    return -1;
                PyErr_Clear();
                goto out_of_range;
            }
        }
        if (bits < 64 && word >> bits)
            goto out_of_range;
    }
    for (int b = 0; b < f->size; b++)
        out[f->offset + b] = (uint8_t)(word >> (8 * b));
    return 0;
out_of_range:
    PyErr_Format(PyExc_OverflowError, "%U: field %zd = %R does not fit %d %s bits", self->name, i, value, bits,
                 f->is_signed ? "signed" : "unsigned");
    return -1;
}

static int
put_value(Layout *self, Py_ssize_t i, PyObject *value, uint8_t *out)
{
    const Field *f = &self->fields[i];
    if (!f->is_float)
        return put_integer(self, i, value, out);
    double d = PyFloat_AsDouble(value);
    if (d == -1.0 && PyErr_Occurred())
        return -1;
    uint64_t word;
    if (f->size == 4) {
        float x = (float)d;  /* IEEE: round to nearest; beyond float32 -> +-inf */
        uint32_t w;
        memcpy(&w, &x, 4);
        word = w;
    } else {
        memcpy(&word, &d, 8);
    }
    for (int b = 0; b < f->size; b++)
        out[f->offset + b] = (uint8_t)(word >> (8 * b));
    return 0;
}

/* The payload of `args` (one per shape entry: a value, or a sequence of n values) as a bytearray. */
static PyObject *
pack_args(Layout *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != self->n_groups) {
        PyErr_Format(PyExc_TypeError, "%U takes %zd arguments, got %zd", self->name, self->n_groups, nargs);
        return NULL;
    }
    PyObject *data = PyByteArray_FromStringAndSize(NULL, self->length);
    if (data == NULL)
        return NULL;
    uint8_t *out = (uint8_t *)PyByteArray_AS_STRING(data);
    memset(out, 0, self->length);
    Py_ssize_t i = 0;
    for (Py_ssize_t g = 0; g < nargs; g++) {
        Py_ssize_t n = self->groups[g];
        if (n == 0) {
            if (put_value(self, i++, args[g], out) < 0)
                goto fail;
            continue;
        }
        PyObject *seq = PySequence_Fast(args[g], "a tuple group takes a sequence");
        if (seq == NULL)
            goto fail;
        if (PySequence_Fast_GET_SIZE(seq) != n) {
            PyErr_Format(PyExc_ValueError, "%U: argument %zd needs %zd values, got %zd", self->name, g, n,
                         PySequence_Fast_GET_SIZE(seq));
            Py_DECREF(seq);
            goto fail;
        }
        PyObject **items = PySequence_Fast_ITEMS(seq);
        for (Py_ssize_t k = 0; k < n; k++)
            if (put_value(self, i++, items[k], out) < 0) {
                Py_DECREF(seq);
                goto fail;
            }
        Py_DECREF(seq);
    }
    return data;
fail:
    Py_DECREF(data);
    return NULL;
}

static PyObject *
Layout_pack(Layout *self, PyObject *const *args, Py_ssize_t nargs)
{
    return pack_args(self, args, nargs);
}

static PyObject *
Layout_message(Layout *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (self->message_type == NULL) {
        PyErr_Format(PyExc_TypeError, "%U was built without a message_type", self->name);
        return NULL;
    }
    PyObject *data = pack_args(self, args, nargs);
    if (data == NULL)
        return NULL;
    PyObject *values[N_SLOTS];
    for (int i = 0; i < N_SLOTS; i++)
        values[i] = i == S_DATA ? data : Py_NewRef(self->header[i]);
    return new_message(self->message_type, values);
}

/* One field of `in` as a Python value; *reason set (borrowed) if the frame must be rejected. */
static PyObject *
get_value(Layout *self, Py_ssize_t i, const uint8_t *in, PyObject **reason)
{
    const Field *f = &self->fields[i];
    uint64_t word = 0;
    for (int b = 0; b < f->size; b++)
        word |= (uint64_t)in[f->offset + b] << (8 * b);
    if (f->is_float) {
        double d;
        if (f->size == 4) {
            uint32_t w = (uint32_t)word;
            float x;
            memcpy(&x, &w, 4);
            d = x;
        } else {
            memcpy(&d, &word, 8);
        }
        if (self->finite && !isfinite(d)) {
            *reason = str_non_finite;
            return NULL;
        }
        return PyFloat_FromDouble(d);
    }
    PyObject *value;
    if (f->is_signed) {
        int shift = 64 - 8 * f->size;
        value = PyLong_FromLongLong((long long)(word << shift) >> shift);  /* sign-extend */
    } else {
        value = PyLong_FromUnsignedLongLong(word);
    }
    if (value == NULL || f->names == NULL)
        return value;
    PyObject *name = PyDict_GetItemWithError(f->names, value);
    Py_DECREF(value);
    if (name == NULL && !PyErr_Occurred())
        *reason = str_bad_enum;
    return Py_XNewRef(name);
}

static PyObject *
Layout_decode(Layout *self, PyObject *data)
{
    Py_buffer view;
    if (PyObject_GetBuffer(data, &view, PyBUF_SIMPLE) < 0)
        return NULL;
    if (view.len != self->length) {
        PyBuffer_Release(&view);
        return Py_NewRef(str_bad_length);
    }
    const uint8_t *in = view.buf;
    PyObject *reason = NULL, *items[64];  /* a frame has at most 64 one-byte fields */
    Py_ssize_t i = 0, g;
    for (g = 0; g < self->n_groups; g++) {
        Py_ssize_t n = self->groups[g];
        if (n == 0) {
            items[g] = get_value(self, i++, in, &reason);
        } else {
            items[g] = PyTuple_New(n);
            for (Py_ssize_t k = 0; items[g] != NULL && k < n; k++) {
                PyObject *value = get_value(self, i++, in, &reason);
                if (value == NULL)
                    Py_CLEAR(items[g]);
                else
                    PyTuple_SET_ITEM(items[g], k, value);
            }
        }
        if (items[g] == NULL)
            break;
    }
    PyBuffer_Release(&view);
    PyObject *result = NULL;
    if (g == self->n_groups) {
        result = self->frame != NULL ? self->frame->tp_alloc(self->frame, g) : PyTuple_New(g);
        if (result != NULL) {
            for (Py_ssize_t k = 0; k < g; k++)
                PyTuple_SET_ITEM(result, k, items[k]);
            return result;
        }
    } else if (reason != NULL) {
        result = Py_NewRef(reason);
    }
    for (Py_ssize_t k = 0; k < g; k++)
        Py_DECREF(items[k]);
    return result;
}

static PyObject *
Layout_get_length(Layout *self, void *closure)
{
    return PyLong_FromSsize_t(self->length);
}

static PyObject *
Layout_repr(Layout *self)
{
    return PyUnicode_FromFormat("<Layout %U: %zd bytes, %zd fields>", self->name, self->length, self->n_fields);
}

static PyMethodDef Layout_methods[] = {
    {"pack", (PyCFunction)(void (*)(void))Layout_pack, METH_FASTCALL,
     "pack(*values) -> bytearray: one argument per shape entry (a value, or a sequence of n values)."},
    {"message", (PyCFunction)(void (*)(void))Layout_message, METH_FASTCALL,
     "message(*values) -> message_type: pack(*values) in a frame with this layout's id and flags."},
    {"decode", (PyCFunction)Layout_decode, METH_O,
     "decode(data) -> frame, or 'bad_length', 'non_finite' (finite layouts) or 'bad_enum'."},
    {NULL},
};

static PyGetSetDef Layout_getset[] = {
    {"length", (getter)Layout_get_length, NULL, "payload bytes", NULL},
    {NULL},
};

static PyTypeObject LayoutType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "firmware_io._psm_wire.Layout",
    .tp_basicsize = sizeof(Layout),
    .tp_dealloc = (destructor)Layout_dealloc,
    .tp_repr = (reprfunc)Layout_repr,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Layout(name, length, fields, *, shape=None, enums=None, finite=False, frame=None,\n"
              "       message_type=None, frame_id=0, is_extended_id=False, is_fd=False, bitrate_switch=False)\n\n"
              "One message's packing. fields: (byte offset, struct code) per signal, in order;\n"
              "shape: per frame field 0 (one value) or n (a tuple of the next n values);\n"
              "enums: per signal None or {raw: name}; finite: floats must be finite;\n"
              "frame: the tuple subclass decode builds.",
    .tp_methods = Layout_methods,
    .tp_getset = Layout_getset,
    .tp_new = Layout_new,
};

/* --- JointLimits -------------------------------------------------------------------- */

typedef struct {
    PyObject_HEAD
    Py_ssize_t n;          /* arm joints; index n is the jaw */
    PyObject *names;       /* n + 1 str */
    PyObject *lower_obj;   /* n + 1 float, for the sentences */
    PyObject *upper_obj;
    double *lower, *upper; /* with the slack applied */
    double *tolerance;     /* n */
} JointLimits;

static void
JointLimits_dealloc(JointLimits *self)
{
    Py_XDECREF(self->names);
    Py_XDECREF(self->lower_obj);
    Py_XDECREF(self->upper_obj);
    PyMem_Free(self->lower);
    PyMem_Free(self->upper);
    PyMem_Free(self->tolerance);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *
float_tuple(PyObject *values, Py_ssize_t n, const char *what)
{
    PyObject *seq = PySequence_Fast(values, what), *out = NULL;
    if (seq == NULL)
        return NULL;
    if (PySequence_Fast_GET_SIZE(seq) != n) {
        PyErr_Format(PyExc_ValueError, "%s needs %zd values", what, n);
        goto done;
    }
    out = PyTuple_New(n);
    for (Py_ssize_t i = 0; out != NULL && i < n; i++) {
        PyObject *f = PyNumber_Float(PySequence_Fast_GET_ITEM(seq, i));
        if (f == NULL)
            Py_CLEAR(out);
        else
            PyTuple_SET_ITEM(out, i, f);
    }
done:
    Py_DECREF(seq);
    return out;
}

static PyObject *
JointLimits_new(PyTypeObject *type, PyObject *args, PyObject *kwargs)
{
    static char *keywords[] = {"names", "lower", "upper", "slack", "tolerance", NULL};
    PyObject *names, *lower, *upper, *tolerance;
    double slack;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "O!OOdO:JointLimits", keywords, &PyTuple_Type, &names, &lower,
                                     &upper, &slack, &tolerance))
        return NULL;
    Py_ssize_t total = PyTuple_GET_SIZE(names);
    if (total < 1) {
        PyErr_SetString(PyExc_ValueError, "JointLimits needs the joints' names, then the jaw's");
        return NULL;
    }
    JointLimits *self = (JointLimits *)type->tp_alloc(type, 0);
    if (self == NULL)
        return NULL;
    self->n = total - 1;
    self->names = Py_NewRef(names);
    self->lower_obj = float_tuple(lower, total, "lower");
    self->upper_obj = self->lower_obj ? float_tuple(upper, total, "upper") : NULL;
    PyObject *tol = self->upper_obj ? float_tuple(tolerance, self->n, "tolerance") : NULL;
    if (tol == NULL)
        goto fail;
    self->lower = PyMem_Calloc(total, sizeof(double));
    self->upper = PyMem_Calloc(total, sizeof(double));
    self->tolerance = PyMem_Calloc(total, sizeof(double));
    if (!self->lower || !self->upper || !self->tolerance) {
        Py_DECREF(tol);
        PyErr_NoMemory();
        goto fail;
    }
    for (Py_ssize_t i = 0; i < total; i++) {
        self->lower[i] = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(self->lower_obj, i)) - slack;
        self->upper[i] = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(self->upper_obj, i)) + slack;
        if (i < self->n)
            self->tolerance[i] = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(tol, i));
    }
    Py_DECREF(tol);
    return (PyObject *)self;
fail:
    Py_DECREF(self);
    return NULL;
}

/* 1 if `value` (index i) is outside its limits or NaN, 0 if inside, -1 on error. */
static int
outside(JointLimits *self, Py_ssize_t i, PyObject *value)
{
    double v = PyFloat_AsDouble(value);
    if (v == -1.0 && PyErr_Occurred())
        return -1;
    return !(self->lower[i] <= v && v <= self->upper[i]);
}

static PyObject *
violation_of(JointLimits *self, Py_ssize_t i, PyObject *value)
{
    return Py_BuildValue("(nN)", i, PyUnicode_FromFormat("%U = %R outside [%R, %R]", PyTuple_GET_ITEM(self->names, i),
                                                         value, PyTuple_GET_ITEM(self->lower_obj, i),
                                                         PyTuple_GET_ITEM(self->upper_obj, i)));
}

static PyObject *
JointLimits_violation(JointLimits *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "violation(q, jaw) takes 2 arguments");
        return NULL;
    }
    PyObject *seq = PySequence_Fast(args[0], "q must be a sequence of joint values");
    if (seq == NULL)
        return NULL;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    PyObject **q = PySequence_Fast_ITEMS(seq);
    for (Py_ssize_t i = 0; i < n && i < self->n; i++) {
        int bad = outside(self, i, q[i]);
        if (bad) {
            PyObject *result = bad < 0 ? NULL : violation_of(self, i, q[i]);
            Py_DECREF(seq);
            return result;
        }
    }
    Py_DECREF(seq);
    int bad = outside(self, self->n, args[1]);
    if (bad)
        return bad < 0 ? NULL : violation_of(self, self->n, args[1]);
    Py_RETURN_NONE;
}

static PyObject *
JointLimits_tracking(JointLimits *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "tracking(setpoint, measured) takes 2 arguments");
        return NULL;
    }
    PyObject *a = PySequence_Fast(args[0], "setpoint must be a sequence"), *b = NULL, *result = NULL;
    if (a == NULL || (b = PySequence_Fast(args[1], "measured must be a sequence")) == NULL)
        goto done;
    if (PySequence_Fast_GET_SIZE(a) < self->n || PySequence_Fast_GET_SIZE(b) < self->n) {
        PyErr_Format(PyExc_ValueError, "tracking needs at least %zd values on each side", self->n);
        goto done;
    }
    for (Py_ssize_t i = 0; i < self->n; i++) {
        double s = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(a, i));
        if (s == -1.0 && PyErr_Occurred())
            goto done;
        double m = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(b, i));
        if (m == -1.0 && PyErr_Occurred())
            goto done;
        double error = fabs(s - m);
        if (error > self->tolerance[i]) {
            result = Py_BuildValue("(nd)", i, error);
            goto done;
        }
    }
    result = Py_NewRef(Py_None);
done:
    Py_XDECREF(a);
    Py_XDECREF(b);
    return result;
}

static PyMethodDef JointLimits_methods[] = {
    {"violation", (PyCFunction)(void (*)(void))JointLimits_violation, METH_FASTCALL,
     "violation(q, jaw) -> (index, sentence) of the first non-finite or out-of-limit value, or None.\n"
     "q: the joints (values past the joints are ignored); the jaw's index is the number of joints."},
    {"tracking", (PyCFunction)(void (*)(void))JointLimits_tracking, METH_FASTCALL,
     "tracking(setpoint, measured) -> (index, |setpoint - measured|) of the first joint beyond its\n"
     "tolerance, or None (the jaw and anything past the joints are not compared)."},
    {NULL},
};

static PyTypeObject JointLimitsType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "firmware_io._psm_wire.JointLimits",
    .tp_basicsize = sizeof(JointLimits),
    .tp_dealloc = (destructor)JointLimits_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "JointLimits(names, lower, upper, slack, tolerance): names of the joints then the jaw,\n"
              "their (lower, upper) limits, the slack allowed beyond them, the joints' tracking tolerances.",
    .tp_methods = JointLimits_methods,
    .tp_new = JointLimits_new,
};

/* --- the module --------------------------------------------------------------------- */

/* Every message built here has all of can.Message's slots set: refuse a python-can whose
 * Message has others (they would be unset) or lacks one of ours. */
static int
check_message_slots(PyObject *slots)
{
    PyObject *can = PyImport_ImportModule("can"), *message = NULL, *theirs = NULL, *have = NULL, *want = NULL;
    PyObject *weakref = NULL;
    int same = -1;
    if (can == NULL || (message = PyObject_GetAttrString(can, "Message")) == NULL ||
        (theirs = PyObject_GetAttrString(message, "__slots__")) == NULL || (have = PySet_New(theirs)) == NULL ||
        (want = PySet_New(slots)) == NULL || (weakref = PyUnicode_FromString("__weakref__")) == NULL ||
        PySet_Add(want, weakref) < 0)
        goto done;
    same = PyObject_RichCompareBool(have, want, Py_EQ);
    if (same == 0)
        PyErr_Format(PyExc_ImportError, "firmware_io._psm_wire sets can.Message's slots %R, this python-can's "
                     "Message has %R", slots, theirs);
done:
    Py_XDECREF(weakref);
    Py_XDECREF(can);
    Py_XDECREF(message);
    Py_XDECREF(theirs);
    Py_XDECREF(have);
    Py_XDECREF(want);
    return same == 1 ? 0 : -1;
}

/* --- socketcand's frame lines --------------------------------------------------------- */
/* What `firmware_io.socketcand_bus` did per line in Python, word for word: `line.split()`,
 * `parts[0] == b"<"`, `float(parts[3])`, `int(ident, 16)`, `bytearray.fromhex(...)`, and the
 * can.Message of a `frame` or an `error` line; anything else (or any of those failing) is
 * malformed. The numbers go through CPython's own parsers, so they accept what float()
 * and int() accept. */

#define MAX_WORDS 6  /* a valid line has at most 5; a 6th only says "too many" */

static int is_hex_digit(char c) {
    return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f') || (c >= 'A' && c <= 'F');
}

static int hex_value(char c) {
    return c <= '9' ? c - '0' : (c | 0x20) - 'a' + 10;
}

/* A new reference to float(word) or int(word, 16); NULL (no error set) if it does not parse. */
static PyObject *parse_word(const char *word, Py_ssize_t size, int as_int) {
    PyObject *out = NULL;
    if (as_int) {
        char small[64];
        char *buffer = size < (Py_ssize_t)sizeof small ? small : PyMem_Malloc((size_t)size + 1);
        if (buffer == NULL)
            return NULL;  /* no memory for a word that long: malformed */
        if (memchr(word, 0, (size_t)size) == NULL) {  /* int(b"1\x00", 16) fails too */
            memcpy(buffer, word, (size_t)size);
            buffer[size] = 0;
            char *end = NULL;
            out = PyLong_FromString(buffer, &end, 16);
            if (out != NULL && end != buffer + size)
                Py_CLEAR(out);
        }
        if (buffer != small)
            PyMem_Free(buffer);
    } else {
        PyObject *text = PyBytes_FromStringAndSize(word, size);
        if (text != NULL) {
            out = PyFloat_FromString(text);
            Py_DECREF(text);
        }
    }
    if (out == NULL)
        PyErr_Clear();
    return out;
}

/* The message of one line (between '<'-side text and the '>' already cut off), a new
 * reference; Py_None (new reference) if malformed; NULL on a real error (memory). */
static PyObject *socketcand_line(const char *line, Py_ssize_t size, PyTypeObject *type, PyObject *channel) {
    const char *word[MAX_WORDS];
    Py_ssize_t length[MAX_WORDS];
    int n = 0;
    Py_ssize_t i = 0;
    while (i < size && n < MAX_WORDS) {
        while (i < size && Py_ISSPACE(line[i]))
            i++;
        if (i == size)
            break;
        Py_ssize_t start = i;
        while (i < size && !Py_ISSPACE(line[i]))
            i++;
        word[n] = line + start;
        length[n++] = i - start;
    }
    if (n < 4 || length[0] != 1 || word[0][0] != '<')
        Py_RETURN_NONE;
    int is_frame = length[1] == 5 && memcmp(word[1], "frame", 5) == 0 && n <= 5;
    int is_error = length[1] == 5 && memcmp(word[1], "error", 5) == 0 && n == 4;
    if (!is_frame && !is_error)
        Py_RETURN_NONE;
    PyObject *stamp = parse_word(word[3], length[3], 0);
    PyObject *ident = stamp == NULL ? NULL : parse_word(word[2], length[2], 1);
    if (ident == NULL) {
        Py_XDECREF(stamp);
        Py_RETURN_NONE;
    }
    PyObject *data;
    if (is_frame) {
        Py_ssize_t chars = n == 5 ? length[4] : 0;
        int valid = chars % 2 == 0;
        for (Py_ssize_t k = 0; valid && k < chars; k++)
            valid = is_hex_digit(word[4][k]);
        if (!valid) {
            Py_DECREF(stamp);
            Py_DECREF(ident);
            Py_RETURN_NONE;
        }
        data = PyByteArray_FromStringAndSize(NULL, chars / 2);
        if (data != NULL) {
            char *bytes = PyByteArray_AS_STRING(data);
            for (Py_ssize_t k = 0; k < chars / 2; k++)
                bytes[k] = (char)(hex_value(word[4][2 * k]) << 4 | hex_value(word[4][2 * k + 1]));
        }
    } else {
        data = PyByteArray_FromStringAndSize("\0", 1);  /* python-can's client gives one zero byte */
        PyObject *mask = data == NULL ? NULL : PyLong_FromUnsignedLong(0x1FFFFFFFUL);
        PyObject *masked = mask == NULL ? NULL : PyNumber_And(ident, mask);
        Py_XDECREF(mask);
        Py_SETREF(ident, masked);
        if (ident == NULL)
            Py_CLEAR(data);
    }
    if (data == NULL) {
        Py_DECREF(stamp);
        Py_XDECREF(ident);
        return NULL;
    }
    Py_ssize_t dlc = PyByteArray_GET_SIZE(data);
    PyObject *values[N_SLOTS];
    values[S_TIMESTAMP] = stamp;
    values[S_ID] = ident;
    values[S_EXTENDED] = PyBool_FromLong(is_error || length[2] != 3);
    values[S_REMOTE] = Py_NewRef(Py_False);
    values[S_ERROR] = PyBool_FromLong(is_error);
    values[S_CHANNEL] = Py_NewRef(channel);
    values[S_DLC] = PyLong_FromSsize_t(dlc);
    values[S_DATA] = data;
    values[S_FD] = PyBool_FromLong(dlc > 8);
    values[S_RX] = Py_NewRef(Py_True);
    values[S_BRS] = Py_NewRef(Py_False);
    values[S_ESI] = Py_NewRef(Py_False);
    if (values[S_DLC] == NULL) {
        for (int k = 0; k < N_SLOTS; k++)
            Py_XDECREF(values[k]);
        return NULL;
    }
    return new_message(type, values);
}

static PyObject *
socketcand_frames(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 4 || !PyBytes_Check(args[0]) || !PyType_Check(args[2]) || !PyLong_Check(args[3])) {
        PyErr_SetString(PyExc_TypeError, "socketcand_frames(text: bytes, channel, message_type, longest: int)");
        return NULL;
    }
    const char *text = PyBytes_AS_STRING(args[0]);
    Py_ssize_t size = PyBytes_GET_SIZE(args[0]), longest = PyLong_AsSsize_t(args[3]);
    if (longest == -1 && PyErr_Occurred())
        return NULL;
    PyTypeObject *type = (PyTypeObject *)args[2];
    PyObject *messages = PyList_New(0);
    if (messages == NULL)
        return NULL;
    long malformed = 0;
    Py_ssize_t start = 0;
    for (;;) {
        const char *end = memchr(text + start, '>', (size_t)(size - start));
        if (end == NULL)
            break;
        Py_ssize_t stop = end - text;
        PyObject *msg = socketcand_line(text + start, stop - start, type, args[1]);
        if (msg == NULL || (msg != Py_None && PyList_Append(messages, msg) < 0)) {
            Py_XDECREF(msg);
            Py_DECREF(messages);
            return NULL;
        }
        malformed += msg == Py_None;
        Py_DECREF(msg);
        start = stop + 1;
    }
    Py_ssize_t rest = size - start;
    if (rest > longest) {
        malformed++;
        rest = 0;
        start = size;
    }
    return Py_BuildValue("(NNl)", messages, PyBytes_FromStringAndSize(text + start, rest), malformed);
}

/* socketcand_send_line(ident, extended, length, data) -> bytes: the `< send ID LEN B0 B1 ... >`
 * line python-can 4.6's socketcand client writes for a frame: ID in upper-case hex (8 digits
 * extended, 3 standard, masked to 29 or 11 bits), LEN upper-case and the first LEN bytes of
 * data lower-case, all unpadded but the ID (python-can's f-strings, at a tenth of their cost). */
static PyObject *
socketcand_send_line(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    (void)module;
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "socketcand_send_line(ident: int, extended: bool, length: int, data)");
        return NULL;
    }
    unsigned long long ident = PyLong_AsUnsignedLongLongMask(args[0]);
    int extended = PyObject_IsTrue(args[1]);
    Py_ssize_t length = PyNumber_AsSsize_t(args[2], PyExc_OverflowError);
    if ((ident == (unsigned long long)-1 || length == -1 || extended < 0) && PyErr_Occurred())
        return NULL;
    if (length < 0) {
        PyErr_SetString(PyExc_ValueError, "socketcand_send_line: length must be >= 0");
        return NULL;
    }
    Py_buffer data;
    if (PyObject_GetBuffer(args[3], &data, PyBUF_SIMPLE) < 0)
        return NULL;
    Py_ssize_t n = length < data.len ? length : data.len;
    char line[64 + 3 * 64];  /* the ID and LEN words, then at most 64 bytes of "xx " */
    if (n > 64) {  /* CAN FD carries at most 64 bytes */
        PyBuffer_Release(&data);
        PyErr_Format(PyExc_ValueError, "socketcand_send_line: %zd data bytes, a CAN frame has at most 64", n);
        return NULL;
    }
    int at = extended ? snprintf(line, 64, "< send %08llX %zX ", ident & 0x1FFFFFFFull, length)
                      : snprintf(line, 64, "< send %03llX %zX ", ident & 0x7FFull, length);
    static const char digits[] = "0123456789abcdef";
    const unsigned char *bytes = (const unsigned char *)data.buf;
    for (Py_ssize_t i = 0; i < n; i++) {
        if (i > 0)
            line[at++] = ' ';
        if (bytes[i] >= 16)
            line[at++] = digits[bytes[i] >> 4];
        line[at++] = digits[bytes[i] & 15];
    }
    PyBuffer_Release(&data);
    line[at++] = ' ';
    line[at++] = '>';
    return PyBytes_FromStringAndSize(line, at);
}

static PyMethodDef module_methods[] = {
    {"message_copy", (PyCFunction)(void (*)(void))message_copy, METH_FASTCALL,
     "message_copy(msg, channel, is_rx) -> a new message like msg, with its own data, on channel."},
    {"socketcand_send_line", (PyCFunction)(void (*)(void))socketcand_send_line, METH_FASTCALL,
     "socketcand_send_line(ident, extended, length, data) -> bytes: the `< send ... >` line python-can's\n"
     "socketcand client writes for a frame (the first `length` bytes of data)."},
    {"socketcand_frames", (PyCFunction)(void (*)(void))socketcand_frames, METH_FASTCALL,
     "socketcand_frames(text, channel, message_type, longest) -> (messages, rest, malformed): the frame and\n"
     "error lines of socketcand's raw mode in text; rest is the unfinished line (dropped, and counted\n"
     "malformed, beyond longest bytes)."},
    {NULL},
};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "firmware_io._psm_wire",
    "The PSM joint bus's per-frame packing and joint checks, compiled (see firmware_io/_psm_wire.c).", -1,
    module_methods,
};

PyMODINIT_FUNC
PyInit__psm_wire(void)
{
    if (PyType_Ready(&LayoutType) < 0 || PyType_Ready(&JointLimitsType) < 0)
        return NULL;
    PyObject *slots = PyTuple_New(N_SLOTS);
    if (slots == NULL)
        return NULL;
    for (int i = 0; i < N_SLOTS; i++) {
        slot_str[i] = PyUnicode_InternFromString(SLOT_NAMES[i]);
        if (slot_str[i] == NULL)
            return NULL;
        PyTuple_SET_ITEM(slots, i, Py_NewRef(slot_str[i]));
    }
    if (check_message_slots(slots) < 0)
        return NULL;
    empty_tuple = PyTuple_New(0);
    zero_float = PyFloat_FromDouble(0.0);
    str_bad_length = PyUnicode_InternFromString("bad_length");
    str_non_finite = PyUnicode_InternFromString("non_finite");
    str_bad_enum = PyUnicode_InternFromString("bad_enum");
    if (!empty_tuple || !zero_float || !str_bad_length || !str_non_finite || !str_bad_enum)
        return NULL;
    PyObject *m = PyModule_Create(&module_def);
    if (m == NULL)
        return NULL;
    if (PyModule_AddObject(m, "MESSAGE_SLOTS", slots) < 0)
        return NULL;
    Py_INCREF(&LayoutType);
    Py_INCREF(&JointLimitsType);
    if (PyModule_AddObject(m, "Layout", (PyObject *)&LayoutType) < 0 ||
        PyModule_AddObject(m, "JointLimits", (PyObject *)&JointLimitsType) < 0)
        return NULL;
    return m;
}
