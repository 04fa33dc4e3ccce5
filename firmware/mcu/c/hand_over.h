/* The pending Python exception handed to failed(exception), its traceback kept: a callback from
 * libunicorn (an MMIO access, mmio.c; a code hook, core_module.c) cannot raise through unicorn's
 * C frames, so it records the exception on the CPU (Arm7tdmi.hook_failed), which stops the slice
 * and raises it in run(). */
#ifndef QF_HAND_OVER_H
#define QF_HAND_OVER_H

#include <Python.h>

static void hand_over(PyObject *failed)
{
    PyObject *type, *value, *tb;
    PyErr_Fetch(&type, &value, &tb);
    PyErr_NormalizeException(&type, &value, &tb);
    if (value != NULL && tb != NULL)
        PyException_SetTraceback(value, tb);
    PyObject *r = value != NULL ? PyObject_CallOneArg(failed, value) : NULL;
    if (r == NULL)
        PyErr_WriteUnraisable(failed);
    Py_XDECREF(r);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(tb);
}

#endif
