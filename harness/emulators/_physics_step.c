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
 * first), no handle is kept and `PsmWorld` refuses to start, saying so.
 *
 * After each step the same code reads what the emulators read of the world before the next
 * one: each watched body's joint states (position, velocity, applied motor torque: what
 * pybullet's getJointStates reports) and one link's frame with forward kinematics (what
 * getLinkState(..., computeForwardKinematics=True)[4:6] reports), one state request per
 * body (b3RequestActualStateCommandInit, b3GetJointState, b3GetLinkState). The tick's
 * thread then takes these numbers without a call into pybullet (it made 3-6 a tick). The
 * arms' motor commands (setJointMotorControlArray with POSITION_CONTROL) go the other way:
 * the tick's thread leaves them here and the step submits them first, with the same calls.
 *
 * Python API:
 *   bind(pybullet_path)                  resolve pybullet's functions (ImportError if not there)
 *   take_direct_handle() -> int | None   the handle of the DIRECT client made last (once)
 *   Stepper(handle, watch, idle_spin=None)
 *       watch: ((body, (joint, ...), link, (q index, ...), (u index, ...)), ...), the bodies
 *              read after every step (slots 0..), the indices those of getJointInfo
 *       .command(slot, targets, position_gains, velocity_gains, forces): the body's position
 *                 control, submitted just before the next step as setJointMotorControlArray does
 *       .start(): command, step and read, on the thread (idle_spin a float: between steps the
 *                 thread polls that many s before it sleeps) or at once (idle_spin None)
 *       .finish(): wait for it (GIL released), or step here if the thread has not woken for
 *                  it yet (counted in .stolen); .refresh(): read again now (after a reset)
 *       .joints(slot) -> (positions, velocities, motor torques); .link(slot) -> (xyz, xyzw)
 *       .close(): end the thread
 * While a step runs nothing else may use that pybullet client: `finish` comes first.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <dlfcn.h>
#include <pthread.h>
#include <string.h>
#include <time.h>

typedef void *(*connect_fn)(void);
typedef void *(*init_step_fn)(void *);
typedef void *(*submit_fn)(void *, void *);
typedef int (*can_submit_fn)(void *);
typedef void *(*state_request_fn)(void *, int);
typedef int (*state_flag_fn)(void *, int);
typedef void *(*control_init_fn)(void *, int, int);
typedef int (*control_set_fn)(void *, int, double);

/* pybullet's b3JointSensorState and b3LinkState (SharedMemoryPublic.h), as laid out there */
typedef struct {
    double position, velocity, reaction[6], motor_torque;
} JointSensorState;
typedef struct {
    double com_position[3], com_orientation[4], inertial_position[3], inertial_orientation[4];
    double frame_position[3], frame_orientation[4];
    double linear_velocity[3], angular_velocity[3], aabb_min[3], aabb_max[3];
} LinkState;
typedef int (*joint_state_fn)(void *, void *, int, JointSensorState *);
typedef int (*link_state_fn)(void *, void *, int, LinkState *);

static connect_fn real_connect;
static init_step_fn init_step;
static submit_fn submit_and_wait;
static can_submit_fn can_submit;
static state_request_fn request_state;
static state_flag_fn with_kinematics;
static joint_state_fn joint_state;
static link_state_fn link_state;
static control_init_fn control_init;
static control_set_fn set_position, set_kp, set_velocity, set_kd, set_force;
static void *last_handle;

/* pybullet's POSITION_CONTROL (SharedMemoryPublic.h) */
#define CONTROL_MODE_POSITION_VELOCITY_PD 2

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
    const struct {
        const char *name;
        void **slot;
    } symbols[] = {
        {"b3ConnectPhysicsDirect", (void **)&real_connect},
        {"b3InitStepSimulationCommand", (void **)&init_step},
        {"b3SubmitClientCommandAndWaitStatus", (void **)&submit_and_wait},
        {"b3CanSubmitCommand", (void **)&can_submit},
        {"b3RequestActualStateCommandInit", (void **)&request_state},
        {"b3RequestActualStateCommandComputeForwardKinematics", (void **)&with_kinematics},
        {"b3GetJointState", (void **)&joint_state},
        {"b3GetLinkState", (void **)&link_state},
        {"b3JointControlCommandInit2", (void **)&control_init},
        {"b3JointControlSetDesiredPosition", (void **)&set_position},
        {"b3JointControlSetKp", (void **)&set_kp},
        {"b3JointControlSetDesiredVelocity", (void **)&set_velocity},
        {"b3JointControlSetKd", (void **)&set_kd},
        {"b3JointControlSetMaximumForce", (void **)&set_force},
    };
    int found = 1;
    for (size_t i = 0; i < sizeof symbols / sizeof symbols[0]; i++)
        found &= (*symbols[i].slot = dlsym(library, symbols[i].name)) != NULL;
    dlclose(library);  /* pybullet's module keeps it loaded */
    if (!found || real_connect == b3ConnectPhysicsDirect) {
        real_connect = NULL;
        init_step = NULL;  /* what Stepper checks */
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
#define MAX_BODIES 4
#define MAX_JOINTS 16

/* One watched body: what is read of it after every step. */
typedef struct {
    int body, njoints, link;
    int joints[MAX_JOINTS], q_index[MAX_JOINTS], u_index[MAX_JOINTS];  /* the q and u indices of getJointInfo */
    double position[MAX_JOINTS], velocity[MAX_JOINTS], torque[MAX_JOINTS];
    double frame_position[3], frame_orientation[4];
    int commanded;  /* a motor command waits for the next step */
    double target[MAX_JOINTS], kp[MAX_JOINTS], kd[MAX_JOINTS], force[MAX_JOINTS];
} Watched;

typedef struct {
    PyObject_HEAD
    void *client;
    pthread_t thread;
    pthread_mutex_t lock;
    pthread_cond_t wake;
    int running;   /* the thread exists */
    int pending;   /* a step asked for and not yet taken */
    int busy;      /* a step asked for and not yet done */
    int stop;
    int unfinished;  /* started and not yet finished by the caller (kept under the GIL) */
    int read_ok;     /* the last read found every joint and link (written before `busy` drops) */
    long stolen;     /* steps the tick's thread took itself because the thread had not woken */
    double idle_spin;  /* s the thread polls for the next step before it sleeps */
    int nwatched;
    Watched watched[MAX_BODIES];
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

/* Every watched body's joint states and link frame, as getJointStates and
 * getLinkState(computeForwardKinematics=True) would report them now; whether all were found. */
static int read_states(Stepper *s) {
    for (int b = 0; b < s->nwatched; b++) {
        Watched *w = &s->watched[b];
        if (!can_submit(s->client))
            return 0;
        void *command = request_state(s->client, w->body);
        with_kinematics(command, 1);
        void *status = submit_and_wait(s->client, command);
        for (int j = 0; j < w->njoints; j++) {
            JointSensorState state;
            if (!joint_state(s->client, status, w->joints[j], &state))
                return 0;
            w->position[j] = state.position;
            w->velocity[j] = state.velocity;
            w->torque[j] = state.motor_torque;
        }
        LinkState link;
        if (!link_state(s->client, status, w->link, &link))
            return 0;
        memcpy(w->frame_position, link.frame_position, sizeof w->frame_position);
        memcpy(w->frame_orientation, link.frame_orientation, sizeof w->frame_orientation);
    }
    return 1;
}

/* The motor commands given since the last step, each as pybullet's
 * setJointMotorControlArray(POSITION_CONTROL, targetPositions, positionGains, velocityGains,
 * forces) submits it: the desired velocity 0, one command per body. */
static void submit_commands(Stepper *s) {
    for (int b = 0; b < s->nwatched; b++) {
        Watched *w = &s->watched[b];
        if (!w->commanded || !can_submit(s->client))
            continue;
        void *command = control_init(s->client, w->body, CONTROL_MODE_POSITION_VELOCITY_PD);
        for (int j = 0; j < w->njoints; j++) {
            set_position(command, w->q_index[j], w->target[j]);
            set_kp(command, w->u_index[j], w->kp[j]);
            set_velocity(command, w->u_index[j], 0.0);
            set_kd(command, w->u_index[j], w->kd[j]);
            set_force(command, w->u_index[j], w->force[j]);
        }
        submit_and_wait(s->client, command);
        w->commanded = 0;
    }
}

/* The motor commands, one step as pybullet's stepSimulation does it, then the reads. */
static void step_and_read(Stepper *s) {
    submit_commands(s);
    if (can_submit(s->client))
        submit_and_wait(s->client, init_step(s->client));
    s->read_ok = read_states(s);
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
        pthread_mutex_unlock(&s->lock);
        if (!__atomic_exchange_n(&s->pending, 0, __ATOMIC_ACQ_REL))
            continue;  /* the tick's thread came for it first and stepped itself (Stepper_finish) */
        step_and_read(s);
        pthread_mutex_lock(&s->lock);
        __atomic_store_n(&s->busy, 0, __ATOMIC_RELEASE);
        pthread_cond_broadcast(&s->wake);
        pthread_mutex_unlock(&s->lock);
    }
    pthread_mutex_unlock(&s->lock);
    return NULL;
}

/* The ints of a tuple of `n` into `out`. */
static int ints(PyObject *tuple, Py_ssize_t n, int *out) {
    if (PyTuple_GET_SIZE(tuple) != n) {
        PyErr_SetString(PyExc_ValueError, "Stepper watch: the joints and their q and u indices differ in length");
        return -1;
    }
    for (Py_ssize_t j = 0; j < n; j++) {
        out[j] = (int)PyLong_AsLong(PyTuple_GET_ITEM(tuple, j));
        if (out[j] == -1 && PyErr_Occurred())
            return -1;
    }
    return 0;
}

/* One watched body: (body, (joint, ...), link, (q index, ...), (u index, ...)). */
static int parse_body(Watched *w, PyObject *item) {
    PyObject *joints, *q_index, *u_index;
    if (!PyArg_ParseTuple(item, "iO!iO!O!:Stepper watch", &w->body, &PyTuple_Type, &joints, &w->link, &PyTuple_Type,
                          &q_index, &PyTuple_Type, &u_index))
        return -1;
    Py_ssize_t m = PyTuple_GET_SIZE(joints);
    if (m > MAX_JOINTS) {
        PyErr_Format(PyExc_ValueError, "Stepper: at most %d joints a body", MAX_JOINTS);
        return -1;
    }
    w->njoints = (int)m;
    return ints(joints, m, w->joints) < 0 || ints(q_index, m, w->q_index) < 0 || ints(u_index, m, w->u_index) < 0
               ? -1 : 0;
}

/* watch: a sequence of watched bodies (`parse_body`), slots 0.. in its order */
static int parse_watch(Stepper *s, PyObject *watch) {
    PyObject *bodies = PySequence_Fast(watch, "Stepper: watch must be a sequence of (body, joints, link, q, u)");
    if (bodies == NULL)
        return -1;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(bodies);
    int status = 0;
    if (n > MAX_BODIES) {
        PyErr_Format(PyExc_ValueError, "Stepper: at most %d watched bodies", MAX_BODIES);
        status = -1;
    }
    for (Py_ssize_t b = 0; b < n && status == 0; b++)
        status = parse_body(&s->watched[b], PySequence_Fast_GET_ITEM(bodies, b));
    if (status == 0)
        s->nwatched = (int)n;
    Py_DECREF(bodies);
    return status;
}

static int Stepper_init(Stepper *s, PyObject *args, PyObject *kwds) {
    static char *keywords[] = {"handle", "watch", "idle_spin", NULL};
    PyObject *handle, *watch, *spin = Py_None;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O!O|O:Stepper", keywords, &PyLong_Type, &handle, &watch, &spin))
        return -1;
    if (s->client != NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Stepper: already made");
        return -1;
    }
    if (init_step == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Stepper: bind() was not called");
        return -1;
    }
    void *client = PyLong_AsVoidPtr(handle);
    if (client == NULL) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "Stepper: a null client handle");
        return -1;
    }
    int threaded = spin != Py_None;  /* else every step at once, in `start` */
    s->idle_spin = threaded ? PyFloat_AsDouble(spin) : 0.0;
    if (PyErr_Occurred() || parse_watch(s, watch) < 0)
        return -1;
    s->client = client;
    s->read_ok = read_states(s);
    if (!s->read_ok) {
        s->client = NULL;
        PyErr_SetString(PyExc_ValueError, "Stepper: a watched body, joint or link is not in the world");
        return -1;
    }
    if (!threaded)
        return 0;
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
    if (s->client == NULL || s->stop) {
        PyErr_SetString(PyExc_RuntimeError, "Stepper.start: closed");
        return NULL;
    }
    if (s->unfinished) {
        PyErr_SetString(PyExc_RuntimeError, "Stepper.start: the last step was not finished");
        return NULL;
    }
    s->unfinished = 1;
    if (!s->running) {
        step_and_read(s);
        Py_RETURN_NONE;
    }
    pthread_mutex_lock(&s->lock);
    __atomic_store_n(&s->busy, 1, __ATOMIC_RELAXED);
    __atomic_store_n(&s->pending, 1, __ATOMIC_RELEASE);
    pthread_cond_broadcast(&s->wake);
    pthread_mutex_unlock(&s->lock);
    Py_RETURN_NONE;
}

static PyObject *Stepper_finish(Stepper *s, PyObject *unused) {
    s->unfinished = 0;
    if (!s->running)
        Py_RETURN_NONE;
    if (__atomic_exchange_n(&s->pending, 0, __ATOMIC_ACQ_REL)) {
        /* The thread has not even woken for the step (on a busy core it can wait its turn for
         * half a millisecond): step here, as inline, and the thread finds nothing to do. */
        step_and_read(s);
        __atomic_store_n(&s->busy, 0, __ATOMIC_RELEASE);
        s->stolen += 1;
        Py_RETURN_NONE;
    }
    if (spin_until(&s->busy, 0, FINISH_SPIN))  /* the step is about done: no sleep and wake */
        Py_RETURN_NONE;
    Py_BEGIN_ALLOW_THREADS
    pthread_mutex_lock(&s->lock);
    while (s->busy)
        pthread_cond_wait(&s->wake, &s->lock);
    pthread_mutex_unlock(&s->lock);
    Py_END_ALLOW_THREADS
    Py_RETURN_NONE;
}

/* The watched body in `slot`, while no step is under way (the thread does not touch it then). */
static Watched *idle_slot(Stepper *s, long slot) {
    if (slot < 0 || slot >= s->nwatched) {
        PyErr_Format(PyExc_IndexError, "Stepper: no watched body in slot %ld", slot);
        return NULL;
    }
    if (s->unfinished) {
        PyErr_SetString(PyExc_RuntimeError, "Stepper: a step is under way (finish it first)");
        return NULL;
    }
    return &s->watched[slot];
}

/* The watched body in `slot` once its numbers may be read (no step under way, the last read whole). */
static Watched *readable(Stepper *s, PyObject *arg) {
    long slot = PyLong_AsLong(arg);
    if (slot == -1 && PyErr_Occurred())
        return NULL;
    Watched *w = idle_slot(s, slot);
    if (w != NULL && !s->read_ok) {
        PyErr_SetString(PyExc_RuntimeError, "Stepper: the world's state could not be read after the last step");
        return NULL;
    }
    return w;
}

static PyObject *floats(const double *values, int n) {
    PyObject *t = PyTuple_New(n);
    if (t == NULL)
        return NULL;
    for (int i = 0; i < n; i++) {
        PyObject *v = PyFloat_FromDouble(values[i]);
        if (v == NULL) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, i, v);
    }
    return t;
}

static PyObject *Stepper_joints(Stepper *s, PyObject *arg) {
    Watched *w = readable(s, arg);
    if (w == NULL)
        return NULL;
    PyObject *q = floats(w->position, w->njoints), *qd = floats(w->velocity, w->njoints);
    PyObject *tau = floats(w->torque, w->njoints);
    if (q == NULL || qd == NULL || tau == NULL) {
        Py_XDECREF(q);
        Py_XDECREF(qd);
        Py_XDECREF(tau);
        return NULL;
    }
    return Py_BuildValue("(NNN)", q, qd, tau);
}

static PyObject *Stepper_link(Stepper *s, PyObject *arg) {
    Watched *w = readable(s, arg);
    if (w == NULL)
        return NULL;
    PyObject *xyz = floats(w->frame_position, 3), *xyzw = floats(w->frame_orientation, 4);
    if (xyz == NULL || xyzw == NULL) {
        Py_XDECREF(xyz);
        Py_XDECREF(xyzw);
        return NULL;
    }
    return Py_BuildValue("(NN)", xyz, xyzw);
}

/* The doubles of a sequence of exactly `n` numbers into `out`. */
static int doubles(PyObject *values, int n, double *out, const char *what) {
    PyObject *seq = PySequence_Fast(values, what);
    if (seq == NULL)
        return -1;
    if (PySequence_Fast_GET_SIZE(seq) != n) {
        PyErr_Format(PyExc_ValueError, "Stepper.command: %s needs %d values", what, n);
        Py_DECREF(seq);
        return -1;
    }
    for (int i = 0; i < n; i++) {
        out[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(seq, i));
        if (out[i] == -1.0 && PyErr_Occurred()) {
            Py_DECREF(seq);
            return -1;
        }
    }
    Py_DECREF(seq);
    return 0;
}

static PyObject *Stepper_command(Stepper *s, PyObject *args) {
    int slot;
    PyObject *targets, *kp, *kd, *force;
    if (!PyArg_ParseTuple(args, "iOOOO:command", &slot, &targets, &kp, &kd, &force))
        return NULL;
    Watched *w = idle_slot(s, slot);
    if (w == NULL)
        return NULL;
    double t[MAX_JOINTS], p[MAX_JOINTS], d[MAX_JOINTS], f[MAX_JOINTS];
    if (doubles(targets, w->njoints, t, "targets") < 0 || doubles(kp, w->njoints, p, "position gains") < 0 ||
        doubles(kd, w->njoints, d, "velocity gains") < 0 || doubles(force, w->njoints, f, "forces") < 0)
        return NULL;
    size_t size = sizeof(double) * (size_t)w->njoints;
    memcpy(w->target, t, size);
    memcpy(w->kp, p, size);
    memcpy(w->kd, d, size);
    memcpy(w->force, f, size);
    w->commanded = 1;
    Py_RETURN_NONE;
}

static PyObject *Stepper_refresh(Stepper *s, PyObject *unused) {
    if (s->client == NULL || s->unfinished) {
        PyErr_SetString(PyExc_RuntimeError, "Stepper.refresh: closed or a step under way");
        return NULL;
    }
    s->read_ok = read_states(s);
    if (!s->read_ok) {
        PyErr_SetString(PyExc_RuntimeError, "Stepper.refresh: the world's state could not be read");
        return NULL;
    }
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
    s->client = NULL;
    Py_RETURN_NONE;
}

static void Stepper_dealloc(Stepper *s) {
    Py_BEGIN_ALLOW_THREADS
    stop_thread(s);
    Py_END_ALLOW_THREADS
    Py_TYPE(s)->tp_free((PyObject *)s);
}

static PyMethodDef Stepper_methods[] = {
    {"start", (PyCFunction)Stepper_start, METH_NOARGS, "start(): the next step and its reads (on the thread, if any)"},
    {"finish", (PyCFunction)Stepper_finish, METH_NOARGS, "finish(): wait until the step started is done"},
    {"joints", (PyCFunction)Stepper_joints, METH_O,
     "joints(slot) -> (positions, velocities, motor torques) of the watched body, as read after the last step"},
    {"link", (PyCFunction)Stepper_link, METH_O,
     "link(slot) -> (xyz, quaternion xyzw) of the watched link's frame, as read after the last step"},
    {"refresh", (PyCFunction)Stepper_refresh, METH_NOARGS, "refresh(): read the watched bodies again now"},
    {"command", (PyCFunction)Stepper_command, METH_VARARGS,
     "command(slot, targets, position_gains, velocity_gains, forces): position control from the next step on"},
    {"close", (PyCFunction)Stepper_close, METH_NOARGS, "close(): end the thread (after the step under way)"},
    {NULL, NULL, 0, NULL},
};

static PyMemberDef Stepper_members[] = {
    {"stolen", T_LONG, offsetof(Stepper, stolen), READONLY,
     "steps the tick's thread took itself in `finish` because the thread had not woken for them"},
    {NULL, 0, 0, 0, NULL},
};

static PyTypeObject StepperType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "harness.emulators._physics_step.Stepper",
    .tp_basicsize = sizeof(Stepper),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Steps one pybullet client (on a native thread of its own) and reads its watched bodies.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Stepper_init,
    .tp_dealloc = (destructor)Stepper_dealloc,
    .tp_methods = Stepper_methods,
    .tp_members = Stepper_members,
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
