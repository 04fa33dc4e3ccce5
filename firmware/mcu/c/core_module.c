/* A slice's calls into libunicorn as a CPython extension module (_qcore): firmware/mcu/arm7tdmi.py
 * makes one Core per CPU, and the compiled machine (firmware/arm_machine.py ArmMachine._slice)
 * runs each slice through it. Through ctypes each of these calls cost a converter per argument,
 * a libffi call description and the interpreted method around it (a slice's run 10k
 * instructions, the CPSR 6k, a field of the clock 0.4k: docs/speed.md); here each is a method
 * call of the C API.
 *
 * Core(uc, state, emu_start, owner): uc the engine handle, state the address of the clock's
 * clock_state (cpu_clock.h), emu_start the address of libunicorn's uc_emu_start (the binding's
 * loaded library: no linking against unicorn), owner the binding's Uc, whose _hook_exception a
 * hook registered through the binding fills.
 *
 * run(limit, pc): the run's limit, its stop code cleared, uc_emu_start from pc (-1: the PC)
 * until the clock hook or a callback stops it, called with the GIL held as arm7tdmi.py's PyDLL
 * did (every MMIO callback and hook then takes it back for nothing). Returns the clock's stop
 * code (0: the limit), -err for an engine error, HOOK_RAISED when a binding hook raised.
 * cpsr(): CPSR. request_stop(code): the stop code, unless one is set. The attributes t, limit,
 * irq_due, stop, unmasked_at are the clock's fields. arm7tdmi.py _PyCore is the same in Python
 * (ctypes), for an install without the Python headers.
 *
 * set_call(fn, failed, r0, r1, r2): the address of a code hook for uc_hook_add (the Core as its
 * user data) that calls fn(r0, r1, r2) with those registers' values (a called function's first
 * three arguments: the firmware's phase marks) and hands an exception to failed(exception), as
 * mmio.c does; one such fn per Core.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stddef.h>
#include <stdint.h>

#include "cpu_clock.h"
#include "hand_over.h"

typedef int (*emu_start_fn)(void *uc, uint64_t begin, uint64_t until, uint64_t timeout, size_t count);

#define HOOK_RAISED (-(1 << 16))
#define UNTIL 0xFFFFFFFFu       /* never reached: the clock hook ends each run */

typedef struct {
    PyObject_HEAD
    void *uc;
    clock_state *s;
    emu_start_fn emu_start;
    PyObject *owner;
    PyObject *call_fn, *call_failed;   /* set_call's */
    int64_t call_regs[3];
} Core;

static PyObject *hook_exception_name;

static int core_init(Core *self, PyObject *args, PyObject *kw)
{
    unsigned long long uc, state, start;
    PyObject *owner;
    (void)kw;
    if (!PyArg_ParseTuple(args, "KKKO", &uc, &state, &start, &owner))
        return -1;
    if (!uc || !state || !start) {
        PyErr_SetString(PyExc_ValueError, "Core: a null handle, state or uc_emu_start");
        return -1;
    }
    self->uc = (void *)(uintptr_t)uc;
    self->s = (clock_state *)(uintptr_t)state;
    self->emu_start = (emu_start_fn)(uintptr_t)start;
    Py_INCREF(owner);
    Py_XSETREF(self->owner, owner);
    return 0;
}

static void core_dealloc(Core *self)
{
    Py_XDECREF(self->owner);
    Py_XDECREF(self->call_fn);
    Py_XDECREF(self->call_failed);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static uint32_t read_reg(Core *self, int64_t regid)
{
    uint32_t v = 0;            /* unicorn's ARM registers are 32-bit values */
    self->s->reg_read(self->uc, (int)regid, &v);
    return v;
}

static PyObject *core_run(Core *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "run(limit, pc)");
        return NULL;
    }
    long long limit = PyLong_AsLongLong(args[0]);
    long long pc = PyLong_AsLongLong(args[1]);
    if (PyErr_Occurred())
        return NULL;
    clock_state *s = self->s;
    s->limit = limit;
    s->stop = 0;
    if (pc < 0)
        pc = read_reg(self, s->pc_reg);
    int err = self->emu_start(self->uc, (uint64_t)pc, UNTIL, 0, 0);
    if (err)
        return PyLong_FromLong(-err);
    PyObject *raised = PyObject_GetAttr(self->owner, hook_exception_name);
    if (raised == NULL)
        return NULL;
    int none = raised == Py_None;
    Py_DECREF(raised);
    return PyLong_FromLongLong(none ? s->stop : HOOK_RAISED);
}

static PyObject *core_cpsr(Core *self, PyObject *unused)
{
    (void)unused;
    return PyLong_FromUnsignedLong(read_reg(self, self->s->cpsr_reg));
}

static PyObject *core_request_stop(Core *self, PyObject *code)
{
    long long c = PyLong_AsLongLong(code);
    if (c == -1 && PyErr_Occurred())
        return NULL;
    if (!self->s->stop)
        self->s->stop = c;
    Py_RETURN_NONE;
}

/* libunicorn's code hook of set_call */
static void call_hook(void *uc, uint64_t address, uint32_t size, void *user_data)
{
    Core *self = (Core *)user_data;
    (void)uc;
    (void)address;
    (void)size;
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *args[3];
    for (int i = 0; i < 3; i++)
        args[i] = PyLong_FromUnsignedLong(read_reg(self, self->call_regs[i]));
    if (args[0] != NULL && args[1] != NULL && args[2] != NULL) {
        PyObject *r = PyObject_Vectorcall(self->call_fn, args, 3, NULL);
        Py_XDECREF(r);
    }
    for (int i = 0; i < 3; i++)
        Py_XDECREF(args[i]);
    if (PyErr_Occurred())
        hand_over(self->call_failed);
    PyGILState_Release(g);
}

static PyObject *core_set_call(Core *self, PyObject *args)
{
    PyObject *fn, *failed;
    long long r0, r1, r2;
    if (!PyArg_ParseTuple(args, "OOLLL", &fn, &failed, &r0, &r1, &r2))
        return NULL;
    if (self->call_fn != NULL) {
        PyErr_SetString(PyExc_ValueError, "set_call: one call per Core");
        return NULL;
    }
    Py_INCREF(fn);
    Py_INCREF(failed);
    self->call_fn = fn;
    self->call_failed = failed;
    self->call_regs[0] = r0;
    self->call_regs[1] = r1;
    self->call_regs[2] = r2;
    return PyLong_FromVoidPtr((void *)(uintptr_t)call_hook);
}

/* the clock's fields as attributes: the getset closure is the field's offset */
static PyObject *field_get(Core *self, void *off)
{
    return PyLong_FromLongLong(*(int64_t *)((char *)self->s + (size_t)off));
}

static int field_set(Core *self, PyObject *v, void *off)
{
    if (v == NULL) {
        PyErr_SetString(PyExc_AttributeError, "a clock field cannot be deleted");
        return -1;
    }
    long long x = PyLong_AsLongLong(v);
    if (x == -1 && PyErr_Occurred())
        return -1;
    *(int64_t *)((char *)self->s + (size_t)off) = x;
    return 0;
}

#define FIELD(name) {#name, (getter)field_get, (setter)field_set, NULL, (void *)offsetof(clock_state, name)}

static PyGetSetDef core_getset[] = {
    FIELD(t), FIELD(limit), FIELD(irq_due), FIELD(stop), FIELD(unmasked_at),
    {NULL, NULL, NULL, NULL, NULL},
};

static PyMethodDef core_methods[] = {
    {"run", (PyCFunction)(void (*)(void))core_run, METH_FASTCALL, "run(limit, pc) -> stop code"},
    {"cpsr", (PyCFunction)core_cpsr, METH_NOARGS, "CPSR"},
    {"request_stop", (PyCFunction)core_request_stop, METH_O, "request_stop(code): unless a stop is set"},
    {"set_call", (PyCFunction)core_set_call, METH_VARARGS, "set_call(fn, failed, r0, r1, r2) -> code hook address"},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject CoreType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "_qcore.Core",
    .tp_basicsize = sizeof(Core),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "A slice's calls into libunicorn (core_module.c)",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)core_init,
    .tp_dealloc = (destructor)core_dealloc,
    .tp_methods = core_methods,
    .tp_getset = core_getset,
};

static struct PyModuleDef core_module = {
    PyModuleDef_HEAD_INIT, "_qcore", "A slice's calls into libunicorn (firmware/mcu/c/core_module.c)", -1, NULL, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__qcore(void)
{
    if (PyType_Ready(&CoreType) < 0)
        return NULL;
    hook_exception_name = PyUnicode_InternFromString("_hook_exception");
    if (hook_exception_name == NULL)
        return NULL;
    PyObject *m = PyModule_Create(&core_module);
    if (m == NULL)
        return NULL;
    Py_INCREF(&CoreType);
    if (PyModule_AddObject(m, "Core", (PyObject *)&CoreType) < 0 ||
        PyModule_AddIntConstant(m, "HOOK_RAISED", HOOK_RAISED) < 0) {
        Py_DECREF(&CoreType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
