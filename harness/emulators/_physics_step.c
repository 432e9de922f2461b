/* The PSM world's physics step on a thread of its own, without the GIL (issue 18).
 *
 * In a lock-step tick the arms are servoed, then the world steps, then the controller runs
 * on the STATE frames the arms sent before the step: the step and the controller's update
 * need nothing of each other. pybullet's stepSimulation holds the GIL for the whole step
 * (60-80 us of a 300 us tick), so here a native thread submits the same command pybullet
 * would (b3InitStepSimulationCommand, b3SubmitClientCommandAndWaitStatus, the functions of
 * pybullet's own shared object) while the tick's thread runs the controller. The world is
 * the same world and gets the same commands in the same order, so every result is the same.
 *
 * pybullet keeps its client handles private (a static array in pybullet.c). This file is
 * therefore also loaded into the process's global symbol scope before pybullet
 * (harness/emulators/pybullet_quiet.py), where its b3ConnectPhysicsDirect below is the one
 * pybullet's connect(DIRECT) calls through its PLT: it calls pybullet's own function,
 * keeps the handle it returns and returns it unchanged. Without that (pybullet imported
 * first), no handle is kept and the world steps inline, as before.
 *
 * Python API:
 *   bind(pybullet_path)                  resolve pybullet's functions (ImportError if not there)
 *   take_direct_handle() -> int | None   the handle of the DIRECT client made last (once)
 *   Stepper(handle, idle_spin=0.0)       .start(): step on the thread; .finish(): wait for it
 *                                        (GIL released); .close(): end the thread; between steps
 *                                        the thread polls `idle_spin` s before it sleeps
 * While a step runs nothing else may use that pybullet client: `finish` comes first.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <dlfcn.h>
#include <pthread.h>
#include <time.h>

typedef void *(*connect_fn)(void);
typedef void *(*init_step_fn)(void *);
typedef void *(*submit_fn)(void *, void *);
typedef int (*can_submit_fn)(void *);

static connect_fn real_connect;
static init_step_fn init_step;
static submit_fn submit_and_wait;
static can_submit_fn can_submit;
static void *last_handle;

/* What pybullet's connect(DIRECT) calls (see above). Before `bind` it cannot be reached:
 * pybullet is imported, and so bound, before any client is made. */
__attribute__((visibility("default"))) void *b3ConnectPhysicsDirect(void) {
    void *handle = real_connect != NULL ? real_connect() : NULL;
    last_handle = handle;
    return handle;
}

static PyObject *bind(PyObject *self, PyObject *arg) {
    const char *path = PyUnicode_AsUTF8(arg);
    if (path == NULL)
        return NULL;
    void *library = dlopen(path, RTLD_NOW | RTLD_NOLOAD);
    if (library == NULL) {
        PyErr_Format(PyExc_ImportError, "pybullet is not loaded from %s", path);
        return NULL;
    }
    real_connect = (connect_fn)dlsym(library, "b3ConnectPhysicsDirect");
    init_step = (init_step_fn)dlsym(library, "b3InitStepSimulationCommand");
    submit_and_wait = (submit_fn)dlsym(library, "b3SubmitClientCommandAndWaitStatus");
    can_submit = (can_submit_fn)dlsym(library, "b3CanSubmitCommand");
    dlclose(library);  /* pybullet's module keeps it loaded */
    if (!real_connect || !init_step || !submit_and_wait || !can_submit || real_connect == b3ConnectPhysicsDirect) {
        real_connect = NULL;
        PyErr_SetString(PyExc_ImportError, "pybullet's client functions were not found");
        return NULL;
    }
    Py_RETURN_NONE;
}

static PyObject *take_direct_handle(PyObject *self, PyObject *unused) {
    void *handle = last_handle;
    last_handle = NULL;
    if (handle == NULL)
        Py_RETURN_NONE;
    return PyLong_FromVoidPtr(handle);
}

/* s the tick's thread polls for a step to end before it sleeps (a step takes 40-80 us) */
#define FINISH_SPIN 0.0005

typedef struct {
    PyObject_HEAD
    void *client;
    pthread_t thread;
    pthread_mutex_t lock;
    pthread_cond_t wake;
    int running;  /* the thread exists */
    int pending;  /* a step asked for and not yet taken */
    int busy;     /* a step asked for and not yet done */
    int stop;
    int unfinished;  /* started and not yet finished by the caller (kept under the GIL) */
    double idle_spin;  /* s the thread polls for the next step before it sleeps */
} Stepper;

static inline void cpu_relax(void) {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#elif defined(__aarch64__)
    __asm__ __volatile__("yield");
#endif
}

static double seconds(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* Polls *flag until it equals want or `budget` s pass; whether it did. */
static int spin_until(int *flag, int want, double budget) {
    if (budget <= 0.0)
        return __atomic_load_n(flag, __ATOMIC_ACQUIRE) == want;
    double end = seconds() + budget;
    for (int i = 0;; i++) {
        if (__atomic_load_n(flag, __ATOMIC_ACQUIRE) == want)
            return 1;
        if ((i & 63) == 63 && seconds() > end)
            return 0;
        cpu_relax();
    }
}

static void *serve(void *arg) {
    Stepper *s = (Stepper *)arg;
    for (;;) {
        spin_until(&s->pending, 1, s->idle_spin);
        pthread_mutex_lock(&s->lock);
        while (!s->pending && !s->stop)
            pthread_cond_wait(&s->wake, &s->lock);
        if (s->stop)
            break;
        __atomic_store_n(&s->pending, 0, __ATOMIC_RELAXED);
        pthread_mutex_unlock(&s->lock);
        if (can_submit(s->client))  /* as pybullet's stepSimulation does */
            submit_and_wait(s->client, init_step(s->client));
        pthread_mutex_lock(&s->lock);
        __atomic_store_n(&s->busy, 0, __ATOMIC_RELEASE);
        pthread_cond_broadcast(&s->wake);
        pthread_mutex_unlock(&s->lock);
    }
    pthread_mutex_unlock(&s->lock);
    return NULL;
}

static int Stepper_init(Stepper *s, PyObject *args, PyObject *kwds) {
    PyObject *handle;
    double idle_spin = 0.0;
    if (!PyArg_ParseTuple(args, "O!|d:Stepper", &PyLong_Type, &handle, &idle_spin))
        return -1;
    if (s->running) {
        PyErr_SetString(PyExc_RuntimeError, "Stepper: already started");
        return -1;
    }
    s->idle_spin = idle_spin;
    if (init_step == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Stepper: bind() was not called");
        return -1;
    }
    s->client = PyLong_AsVoidPtr(handle);
    if (s->client == NULL) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "Stepper: a null client handle");
        return -1;
    }
    pthread_mutex_init(&s->lock, NULL);
    pthread_cond_init(&s->wake, NULL);
    if (pthread_create(&s->thread, NULL, serve, s) != 0) {
        PyErr_SetString(PyExc_OSError, "Stepper: could not start its thread");
        return -1;
    }
    s->running = 1;
    return 0;
}

static PyObject *Stepper_start(Stepper *s, PyObject *unused) {
    if (!s->running || s->stop) {
        PyErr_SetString(PyExc_RuntimeError, "Stepper.start: closed");
        return NULL;
    }
    if (s->unfinished) {
        PyErr_SetString(PyExc_RuntimeError, "Stepper.start: the last step was not finished");
        return NULL;
    }
    s->unfinished = 1;
    pthread_mutex_lock(&s->lock);
    __atomic_store_n(&s->busy, 1, __ATOMIC_RELAXED);
    __atomic_store_n(&s->pending, 1, __ATOMIC_RELEASE);
    pthread_cond_broadcast(&s->wake);
    pthread_mutex_unlock(&s->lock);
    Py_RETURN_NONE;
}

static PyObject *Stepper_finish(Stepper *s, PyObject *unused) {
    s->unfinished = 0;
    if (!s->running || spin_until(&s->busy, 0, FINISH_SPIN))  /* the step is about done: no sleep and wake */
        Py_RETURN_NONE;
    Py_BEGIN_ALLOW_THREADS
    pthread_mutex_lock(&s->lock);
    while (s->busy)
        pthread_cond_wait(&s->wake, &s->lock);
    pthread_mutex_unlock(&s->lock);
    Py_END_ALLOW_THREADS
    Py_RETURN_NONE;
}

static void stop_thread(Stepper *s) {
    if (!s->running)
        return;
    pthread_mutex_lock(&s->lock);
    while (s->busy)  /* a step under way ends first */
        pthread_cond_wait(&s->wake, &s->lock);
    s->stop = 1;
    pthread_cond_broadcast(&s->wake);
    pthread_mutex_unlock(&s->lock);
    pthread_join(s->thread, NULL);
    pthread_mutex_destroy(&s->lock);
    pthread_cond_destroy(&s->wake);
    s->running = 0;
}

static PyObject *Stepper_close(Stepper *s, PyObject *unused) {
    Py_BEGIN_ALLOW_THREADS
    stop_thread(s);
    Py_END_ALLOW_THREADS
    Py_RETURN_NONE;
}

static void Stepper_dealloc(Stepper *s) {
    Py_BEGIN_ALLOW_THREADS
    stop_thread(s);
    Py_END_ALLOW_THREADS
    Py_TYPE(s)->tp_free((PyObject *)s);
}

static PyMethodDef Stepper_methods[] = {
    {"start", (PyCFunction)Stepper_start, METH_NOARGS, "start(): the next step, on the thread"},
    {"finish", (PyCFunction)Stepper_finish, METH_NOARGS, "finish(): wait until the step started is done"},
    {"close", (PyCFunction)Stepper_close, METH_NOARGS, "close(): end the thread (after the step under way)"},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject StepperType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "harness.emulators._physics_step.Stepper",
    .tp_basicsize = sizeof(Stepper),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Steps one pybullet client on a native thread of its own.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Stepper_init,
    .tp_dealloc = (destructor)Stepper_dealloc,
    .tp_methods = Stepper_methods,
};

static PyMethodDef methods[] = {
    {"bind", bind, METH_O, "bind(pybullet_path): resolve pybullet's functions"},
    {"take_direct_handle", take_direct_handle, METH_NOARGS,
     "take_direct_handle() -> int | None: the handle of the DIRECT client made last, once"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_physics_step", "The PSM world's physics step without the GIL (see the C source).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__physics_step(void) {
    if (PyType_Ready(&StepperType) < 0)
        return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL)
        return NULL;
    Py_INCREF(&StepperType);
    if (PyModule_AddObject(m, "Stepper", (PyObject *)&StepperType) < 0) {
        Py_DECREF(&StepperType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
