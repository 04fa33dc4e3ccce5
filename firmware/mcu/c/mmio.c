/* MMIO windows as C callbacks of libunicorn (firmware/mcu/arm7tdmi.py Arm7tdmi.add_mmio_c):
 * libunicorn calls qmmio_read / qmmio_write with a window as user data; they charge the bus's
 * wait states to the CPU's clock (clock_state.t, cpu_clock.c) and call the window's Python
 * `access(address, size, value or None, t)` through the C API, t the CPU's time after the wait
 * states (the instant the block sees). Through ctypes the
 * same call costs a libffi closure, a converter per argument and a tuple, about as much as the
 * register's model behind it.
 *
 * The emulation is started with the GIL held (arm7tdmi.py _EMU_START), so PyGILState_Ensure
 * only counts; it keeps these callbacks right when a run is started without it (the binding's
 * emu_start: a debugger's single step). An exception of `access` is handed to the window's
 * `failed(exception)`, which ends the run for run() to raise it, as the Python callbacks do.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>

#include "hand_over.h"

/* shared with Python as arm7tdmi.py _MmioWindow, in this order */
typedef struct {
    PyObject *access;      /* access(address, size, value | None, t) -> int (a read's value) */
    PyObject *failed;      /* failed(exception) */
    uint64_t base;         /* the window's first address: libunicorn gives offsets from it */
    int64_t *t;            /* the CPU's time, MCLK cycles (clock_state.t) */
    int64_t wait_states;   /* added to it by each access */
} qmmio_window;

static uint64_t call_access(qmmio_window *w, uint64_t off, unsigned size, int write, uint64_t value)
{
    PyGILState_STATE g = PyGILState_Ensure();
    uint64_t out = 0;
    PyObject *args[4];
    *w->t += w->wait_states;
    args[0] = PyLong_FromUnsignedLongLong(w->base + off);
    args[1] = PyLong_FromUnsignedLong(size);
    if (write) {
        args[2] = PyLong_FromUnsignedLongLong(value);
    } else {
        Py_INCREF(Py_None);
        args[2] = Py_None;
    }
    args[3] = PyLong_FromLongLong(*w->t);
    if (args[0] != NULL && args[1] != NULL && args[2] != NULL && args[3] != NULL) {
        PyObject *r = PyObject_Vectorcall(w->access, args, 4, NULL);
        if (r != NULL) {
            if (!write)
                out = PyLong_AsUnsignedLongLongMask(r);
            Py_DECREF(r);
        }
    }
    Py_XDECREF(args[0]);
    Py_XDECREF(args[1]);
    Py_XDECREF(args[2]);
    Py_XDECREF(args[3]);
    if (PyErr_Occurred())
        hand_over(w->failed);
    PyGILState_Release(g);
    return out;
}

uint64_t qmmio_read(void *uc, uint64_t off, unsigned size, void *user_data)
{
    (void)uc;
    return call_access((qmmio_window *)user_data, off, size, 0, 0);
}

void qmmio_write(void *uc, uint64_t off, unsigned size, uint64_t value, void *user_data)
{
    (void)uc;
    call_access((qmmio_window *)user_data, off, size, 1, value);
}
