/* Float64 values in and out of Python objects, for the controller's C leaves
 * (controller._kinematics, controller._servo_math).
 *
 * Inputs are read through the buffer protocol when they are float64 arrays (what the
 * controller passes every tick) and otherwise converted as numpy.asarray(x, float)
 * would, so a list or an integer array works too; outputs are new numpy arrays filled
 * through their buffers. Plain CPython C API: numpy's own C API is not needed.
 */
#ifndef CONTROLLER_DOUBLES_H
#define CONTROLLER_DOUBLES_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

typedef struct {
    PyObject *empty;   /* numpy.empty */
    PyObject *asarray; /* numpy.asarray */
} Numpy;

static int numpy_load(Numpy *np) {
    PyObject *numpy = PyImport_ImportModule("numpy");
    if (numpy == NULL) return -1;
    np->empty = PyObject_GetAttrString(numpy, "empty");
    np->asarray = PyObject_GetAttrString(numpy, "asarray");
    Py_DECREF(numpy);
    return np->empty != NULL && np->asarray != NULL ? 0 : -1;
}

static int numpy_visit(Numpy *np, visitproc visit, void *arg) {
    Py_VISIT(np->empty);
    Py_VISIT(np->asarray);
    return 0;
}

static void numpy_clear(Numpy *np) {
    Py_CLEAR(np->empty);
    Py_CLEAR(np->asarray);
}

/* 1 if `view` holds native float64 values. */
static int is_float64(const Py_buffer *view) {
    return view->itemsize == 8 && view->format != NULL && strcmp(view->format, "d") == 0;
}

/* The rows x cols elements (row-major) of a 2-D array-like; a 1-D one when rows is 0 (then
 * the first `cols` of at least `cols`) or -1 (then exactly `cols`). 1 if `obj` has another
 * shape, -1 on an error. */
static int read_doubles(Numpy *np, PyObject *obj, Py_ssize_t rows, Py_ssize_t cols, double *out) {
    PyObject *array = NULL;
    for (int attempt = 0; attempt < 2; attempt++) {
        PyObject *source = attempt == 0 ? obj : array;
        Py_buffer view;
        if (PyObject_CheckBuffer(source) && PyObject_GetBuffer(source, &view, PyBUF_RECORDS_RO) == 0) {
            if (is_float64(&view)) {
                int shaped = rows <= 0 ? view.ndim == 1 && (rows == 0 ? view.shape[0] >= cols : view.shape[0] == cols)
                                       : view.ndim == 2 && view.shape[0] == rows && view.shape[1] == cols;
                if (shaped) {
                    const char *base = (const char *)view.buf;
                    Py_ssize_t n_rows = rows <= 0 ? 1 : rows, row_stride = rows <= 0 ? 0 : view.strides[0];
                    Py_ssize_t col_stride = view.strides[view.ndim - 1];
                    for (Py_ssize_t i = 0; i < n_rows; i++)
                        for (Py_ssize_t j = 0; j < cols; j++)
                            memcpy(&out[i * cols + j], base + i * row_stride + j * col_stride, sizeof(double));
                }
                PyBuffer_Release(&view);
                Py_XDECREF(array);
                return shaped ? 0 : 1;
            }
            PyBuffer_Release(&view);
        }
        PyErr_Clear();
        if (attempt == 0 && (array = PyObject_CallFunctionObjArgs(np->asarray, obj, (PyObject *)&PyFloat_Type, NULL))
                                == NULL)
            return -1;
    }
    Py_XDECREF(array);
    return 1;
}

/* The first n of at least n values of a 1-D array-like; ValueError naming `what` otherwise. */
static int read_vector(Numpy *np, PyObject *obj, Py_ssize_t n, double *out, const char *what) {
    int shaped = read_doubles(np, obj, 0, n, out);
    if (shaped == 1) PyErr_Format(PyExc_ValueError, "%s needs a vector of at least %zd values", what, n);
    return shaped == 0 ? 0 : -1;
}

/* A new float64 numpy array of `shape` holding `values` (C order). */
static PyObject *new_array(Numpy *np, PyObject *shape, const double *values, Py_ssize_t n) {
    PyObject *array = PyObject_CallOneArg(np->empty, shape);
    if (array == NULL) return NULL;
    Py_buffer view;
    if (PyObject_GetBuffer(array, &view, PyBUF_CONTIG) < 0) {
        Py_DECREF(array);
        return NULL;
    }
    memcpy(view.buf, values, (size_t)n * sizeof(double));
    PyBuffer_Release(&view);
    return array;
}

#endif
