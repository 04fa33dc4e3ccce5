/* controller.c as a CPython extension module (_qcontrol): qc_step called straight from Python,
 * without ctypes' per-call buffer copies. Only glue: the control law is controller.c, linked in
 * unchanged. firmware/fastpath.py builds it with the system compiler and the Python headers,
 * checks it against the Python controller before first use, and otherwise falls back to ctypes
 * (controller.c alone) or to the Python.
 *
 * The controller state is a bytearray of state_size() bytes (a qc_state_t), so that
 * copy.deepcopy of the owner copies it. Integers go in as ctypes' c_int32 setter takes them
 * (an int, masked to 32 bits; a float is a TypeError) and come out as Python ints, out[0] (the
 * cycle, a uint32) unsigned, the rest signed. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "controller.h"

static qc_state_t *state_of(PyObject *o)
{
    if (!PyByteArray_CheckExact(o) || PyByteArray_GET_SIZE(o) != (Py_ssize_t)sizeof(qc_state_t)) {
        PyErr_Format(PyExc_TypeError, "a bytearray of %zd bytes (qc_state_t) expected", (Py_ssize_t)sizeof(qc_state_t));
        return NULL;
    }
    return (qc_state_t *)PyByteArray_AS_STRING(o);
}

static int as_int32s(PyObject *o, int32_t *dst, Py_ssize_t n, const char *what)
{
    PyObject *seq, **items;
    Py_ssize_t i, got;
    int ok = 0;
    if (PyList_CheckExact(o) || PyTuple_CheckExact(o)) {
        seq = o;
        Py_INCREF(seq);
    } else {
        seq = PySequence_Fast(o, what);
        if (seq == NULL)
            return -1;
    }
    got = PySequence_Fast_GET_SIZE(seq);
    if (got != n) {
        PyErr_Format(PyExc_ValueError, "%s: %zd values expected, got %zd", what, n, got);
        ok = -1;
    } else {
        items = PySequence_Fast_ITEMS(seq);
        for (i = 0; i < n; i++) {
            PyObject *x = items[i];
            unsigned long u;
            if (PyFloat_Check(x)) {
                PyErr_SetString(PyExc_TypeError, "int expected instead of float");
                ok = -1;
                break;
            }
            u = PyLong_AsUnsignedLongMask(x);
            if (u == (unsigned long)-1 && PyErr_Occurred()) {
                ok = -1;
                break;
            }
            dst[i] = (int32_t)(uint32_t)u;
        }
    }
    Py_DECREF(seq);
    return ok;
}

static PyObject *py_state_size(PyObject *mod, PyObject *unused)
{
    (void)mod;
    (void)unused;
    return PyLong_FromSize_t(sizeof(qc_state_t));
}

static PyObject *py_init(PyObject *mod, PyObject *st)
{
    qc_state_t *s = state_of(st);
    (void)mod;
    if (s == NULL)
        return NULL;
    qc_init(s);
    Py_RETURN_NONE;
}

static PyObject *py_reset(PyObject *mod, PyObject *st)
{
    qc_state_t *s = state_of(st);
    (void)mod;
    if (s == NULL)
        return NULL;
    qc_reset(s);
    Py_RETURN_NONE;
}

/* set_params(st, params): qc_state_t.params[:] = params */
static PyObject *py_set_params(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    qc_state_t *s;
    int32_t p[QC_N_PARAMS];
    (void)mod;
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "set_params(state, params)");
        return NULL;
    }
    s = state_of(args[0]);
    if (s == NULL || as_int32s(args[1], p, QC_N_PARAMS, "set_params(): params") < 0)
        return NULL;
    memcpy(s->params, p, sizeof p);
    Py_RETURN_NONE;
}

/* step(st, inputs) -> list of QC_N_OUT ints */
static PyObject *py_step(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    qc_state_t *s;
    int32_t in[QC_N_IN], out[QC_N_OUT];
    PyObject *res;
    Py_ssize_t i;
    (void)mod;
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "step(state, inputs)");
        return NULL;
    }
    s = state_of(args[0]);
    if (s == NULL || as_int32s(args[1], in, QC_N_IN, "step(): inputs") < 0)
        return NULL;
    qc_step(s, in, out);
    res = PyList_New(QC_N_OUT);
    if (res == NULL)
        return NULL;
    for (i = 0; i < QC_N_OUT; i++) {
        PyObject *v = i == 0 ? PyLong_FromUnsignedLong((uint32_t)out[0]) : PyLong_FromLong(out[i]);
        if (v == NULL) {
            Py_DECREF(res);
            return NULL;
        }
        PyList_SET_ITEM(res, i, v);
    }
    return res;
}

static PyObject *py_sizes(PyObject *mod, PyObject *unused)
{
    (void)mod;
    (void)unused;
    return Py_BuildValue("(iii)", QC_N_PARAMS, QC_N_IN, QC_N_OUT);
}

static PyMethodDef methods[] = {
    {"state_size", py_state_size, METH_NOARGS, "sizeof(qc_state_t)"},
    {"sizes", py_sizes, METH_NOARGS, "(QC_N_PARAMS, QC_N_IN, QC_N_OUT) as compiled"},
    {"init", py_init, METH_O, "init(state): power-on state with the default tunables"},
    {"reset", py_reset, METH_O, "reset(state): power-on state, tunables kept"},
    {"set_params", (PyCFunction)(void (*)(void))py_set_params, METH_FASTCALL, "set_params(state, params)"},
    {"step", (PyCFunction)(void (*)(void))py_step, METH_FASTCALL, "step(state, inputs) -> outputs"},
    {NULL, NULL, 0, NULL}
};

static struct PyModuleDef moddef = {PyModuleDef_HEAD_INIT, "_qcontrol", "controller.c for CPython", -1, methods,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__qcontrol(void)
{
    return PyModule_Create(&moddef);
}
