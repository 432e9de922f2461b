/* Non-blocking socket reads and writes that keep the GIL: the 1 kHz thread's system calls.
 *
 * Python's socket methods release the GIL around every system call, even one that cannot
 * block. A thread that gives the GIL up gets it back only when the thread holding it lets
 * go, which a worker running Python does after the switch interval (0.2 ms in our loops):
 * the convoy effect of CPython's GIL (bpo-7946). A control tick makes about six such calls
 * (two masters' reads, each PSM bus's read and write), so while marker tracking or the
 * forward pass ran in a worker thread a tick could wait six switch intervals. These calls
 * pass MSG_DONTWAIT, so they return in microseconds whatever the socket's mode, and hold
 * the GIL throughout: the tick's only hand-over is its sleep between deadlines.
 *
 * recv_now(fd, size) -> bytes | None   None: nothing queued now; b"": the peer closed
 * send_now(fd, data) -> int            bytes the kernel took (0: its buffer is full now)
 * queued(fd) -> int                    bytes the kernel holds for fd, unread (FIONREAD): the
 *                                      lock-step rig's check that loopback delivered a frame
 * They retry EINTR and raise OSError (errno) for anything else (ECONNRESET, EPIPE, EBADF).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <errno.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/types.h>

static PyObject *recv_now(PyObject *self, PyObject *args) {
    int fd;
    Py_ssize_t size;
    if (!PyArg_ParseTuple(args, "in:recv_now", &fd, &size))
        return NULL;
    if (size <= 0) {
        PyErr_SetString(PyExc_ValueError, "recv_now: size must be > 0");
        return NULL;
    }
    PyObject *out = PyBytes_FromStringAndSize(NULL, size);
    if (out == NULL)
        return NULL;
    ssize_t got;
    do {
        got = recv(fd, PyBytes_AS_STRING(out), (size_t)size, MSG_DONTWAIT);
    } while (got < 0 && errno == EINTR);
    if (got < 0) {
        Py_DECREF(out);
        if (errno == EAGAIN || errno == EWOULDBLOCK)
            Py_RETURN_NONE;
        return PyErr_SetFromErrno(PyExc_OSError);
    }
    if (got < size && _PyBytes_Resize(&out, got) < 0)
        return NULL;
    return out;
}

static PyObject *send_now(PyObject *self, PyObject *args) {
    int fd;
    Py_buffer data;
    if (!PyArg_ParseTuple(args, "iy*:send_now", &fd, &data))
        return NULL;
    ssize_t sent;
    do {
        sent = send(fd, data.buf, (size_t)data.len, MSG_DONTWAIT | MSG_NOSIGNAL);
    } while (sent < 0 && errno == EINTR);
    PyBuffer_Release(&data);
    if (sent < 0) {
        if (errno == EAGAIN || errno == EWOULDBLOCK)
            return PyLong_FromLong(0);
        return PyErr_SetFromErrno(PyExc_OSError);
    }
    return PyLong_FromSsize_t(sent);
}

static PyObject *queued(PyObject *self, PyObject *fd_obj) {
    long fd = PyLong_AsLong(fd_obj);
    if (fd == -1 && PyErr_Occurred())
        return NULL;
    int count = 0, result;
    do {
        result = ioctl((int)fd, FIONREAD, &count);
    } while (result < 0 && errno == EINTR);
    if (result < 0)
        return PyErr_SetFromErrno(PyExc_OSError);
    return PyLong_FromLong(count);
}

static PyMethodDef methods[] = {
    {"recv_now", recv_now, METH_VARARGS, "recv_now(fd, size) -> bytes | None: one MSG_DONTWAIT recv, GIL held"},
    {"send_now", send_now, METH_VARARGS, "send_now(fd, data) -> int: one MSG_DONTWAIT send, GIL held"},
    {"queued", queued, METH_O, "queued(fd) -> int: bytes the kernel holds for fd, unread (FIONREAD)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_socket_io", "Non-blocking socket calls that keep the GIL (see the C source).", -1, methods,
};

PyMODINIT_FUNC PyInit__socket_io(void) { return PyModule_Create(&module); }
