/* One physics step of the dynamic drives, compiled (twin/plant/drives.py, ``Plant.step``).
 *
 * drives.py holds the same arithmetic in numpy and is the reference: tests/plant/test_plant.py
 * checks that both give the same velocities, joint angles and clamping flags, bit for bit (the
 * operations are the same IEEE ones in the same order: differences, products, comparisons). A
 * sample takes three such steps of 13 joints, some 25 small array operations each in numpy.
 *
 *   drive_step(target, drive, gain, cap, vmax, lo, hi, q, h, speed, pos)
 *       all C-contiguous float64 arrays of shape (13,) but speed and pos, bool (or uint8) arrays
 *       of shape (13,); twin/_buffers.h checks each and raises TypeError for a wrong one. For each joint: the drive's
 *       velocity follows the target through its lag gain, its change capped at cap; then it is
 *       clamped to the speed limit vmax and so that the joint stays in [lo, hi] over the step of
 *       h [s]. drive := the clamped velocity, q := q + drive h; speed, pos |= whether the speed
 *       or position clamp changed the velocity (beyond 1e-12 and 1e-15 rad/s).
 *
 * Plain IEEE double arithmetic; the build turns floating-point contraction off.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#include "../_buffers.h"

/* numpy's minimum and maximum of two finite doubles. */
static double lesser(double a, double b) { return a <= b ? a : b; }
static double greater(double a, double b) { return a >= b ? a : b; }

static PyObject *drive_step(PyObject *self, PyObject *args) {
    PyObject *o[11];
    double h;
    if (!PyArg_ParseTuple(args, "OOOOOOOOdOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6],
                          &o[7], &h, &o[8], &o[9]))
        return NULL;
    const BufferSpec spec[10] = {
        {o[0], "target", 'd', 'r', 1, {13}}, {o[1], "drive", 'd', 'w', 1, {13}},
        {o[2], "gain", 'd', 'r', 1, {13}},   {o[3], "cap", 'd', 'r', 1, {13}},
        {o[4], "vmax", 'd', 'r', 1, {13}},   {o[5], "lo", 'd', 'r', 1, {13}},
        {o[6], "hi", 'd', 'r', 1, {13}},     {o[7], "q", 'd', 'w', 1, {13}},
        {o[8], "speed", '?', 'w', 1, {13}},  {o[9], "pos", '?', 'w', 1, {13}},
    };
    Py_buffer b[10];
    if (take_buffers("drive_step", spec, b, 10))
        return NULL;
    {
        const double *target = b[0].buf, *gain = b[2].buf, *cap = b[3].buf, *vmax = b[4].buf;
        const double *lo = b[5].buf, *hi = b[6].buf;
        double *drive = b[1].buf, *q = b[7].buf;
        char *speed = b[8].buf, *pos = b[9].buf;
        for (int i = 0; i < 13; i++) {
            double step = (target[i] - drive[i]) * gain[i];
            double v = drive[i] + lesser(greater(step, -cap[i]), cap[i]);
            double vs = lesser(greater(v, -vmax[i]), vmax[i]);
            double vp = lesser(greater(vs, (lo[i] - q[i]) / h), (hi[i] - q[i]) / h);
            if (fabs(vs - v) > 1e-12)
                speed[i] = 1;
            if (fabs(vp - vs) > 1e-15)
                pos[i] = 1;
            drive[i] = vp;
            q[i] = q[i] + vp * h;
        }
    }
    release_buffers(b, 10);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"drive_step", drive_step, METH_VARARGS, "One physics step of the 13 dynamic drives."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_drives", "The dynamic drives' step, compiled.", -1, methods,
};

PyMODINIT_FUNC PyInit__drives(void) { return PyModule_Create(&module); }
