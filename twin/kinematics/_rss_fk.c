/* The 6-RSS forward kinematics' Newton iteration, compiled (twin/kinematics/rss.py).
 *
 * rss.py's ``rss_fk`` holds the same iteration in numpy and Python floats and is the reference:
 * tests/kinematics/test_rss.py checks that both give the same pose to rounding. The plant closes
 * the leader's loops with it once or twice a sample and PBLF-FF predicts with it, so its dozen
 * small array operations per Newton step are most of its cost in Python.
 *
 *   fk(geometry, q, guess, tol_m, max_iter, out) -> status
 *       geometry: B (6 x 3), u (6 x 3), d (6 x 3), crank, rod (56 doubles); q (6) [rad]; guess
 *       and out: the top three rows of T_pb_pe (12). status 0: converged (out holds the pose);
 *       1: the loop Jacobian is singular; 2: a Newton step is not finite; 3: no convergence
 *       within max_iter. rss.py raises the same errors for them as its own loop does.
 *
 * Plain IEEE double arithmetic; the build turns floating-point contraction off.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#include "../_buffers.h"
#include "_small.h"

/* R := Rodrigues(w) @ R. */
static void turn(const double w[3], double R[3][3]) {
    double W[3][3], out[3][3];
    rodrigues(w[0], w[1], w[2], W);
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            out[r][c] = W[r][0] * R[0][c] + W[r][1] * R[1][c] + W[r][2] * R[2][c];
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            R[r][c] = out[r][c];
}

static PyObject *fk(PyObject *self, PyObject *args) {
    PyObject *o_geo, *o_q, *o_guess, *o_out;
    double tol;
    int max_iter;
    if (!PyArg_ParseTuple(args, "OOOdiO", &o_geo, &o_q, &o_guess, &tol, &max_iter, &o_out))
        return NULL;
    const Py_ssize_t d = sizeof(double);
    const BufferSpec spec[4] = {
        {o_geo, 56 * d, 0, "geometry"}, {o_q, 6 * d, 0, "q"},
        {o_guess, 12 * d, 0, "guess"},  {o_out, 12 * d, 1, "out"},
    };
    Py_buffer b[4];
    if (take_buffers(spec, b, 4))
        return NULL;
    int status = 3;
    {
        const double *G = b[0].buf, *q = b[1].buf, *g = b[2].buf;
        double *out = b[3].buf;
        const double *B = G, *U = G + 18, *D = G + 36, crank = G[54], rod = G[55];
        double C[6][3], R[3][3], t[3];
        for (int i = 0; i < 6; i++) {
            double c = cos(q[i]), s = sin(q[i]);
            for (int r = 0; r < 3; r++)
                C[i][r] = B[3 * i + r] + crank * (c * U[3 * i + r] + s * (r == 2 ? 1.0 : 0.0));
        }
        for (int r = 0; r < 3; r++) {
            for (int c = 0; c < 3; c++)
                R[r][c] = g[4 * r + c];
            t[r] = g[4 * r + 3];
        }
        for (int it = 0; it < max_iter; it++) {
            double J[6][6], f[6], fmax = 0.0;
            for (int i = 0; i < 6; i++) {
                const double *d = D + 3 * i;
                double Rd[3], rr[3];
                for (int r = 0; r < 3; r++) {
                    Rd[r] = d[0] * R[r][0] + d[1] * R[r][1] + d[2] * R[r][2];
                    rr[r] = Rd[r] + t[r] - C[i][r];
                }
                J[i][0] = rr[0];
                J[i][1] = rr[1];
                J[i][2] = rr[2];
                J[i][3] = Rd[1] * rr[2] - Rd[2] * rr[1];
                J[i][4] = Rd[2] * rr[0] - Rd[0] * rr[2];
                J[i][5] = Rd[0] * rr[1] - Rd[1] * rr[0];
                f[i] = 0.5 * ((rr[0] * rr[0] + rr[1] * rr[1] + rr[2] * rr[2]) - rod * rod);
                if (fabs(f[i]) > fmax)
                    fmax = fabs(f[i]);
            }
            if (fmax / rod < tol) {
                status = 0;
                break;
            }
            double rhs[6], dx[6];
            for (int i = 0; i < 6; i++)
                rhs[i] = -f[i];
            if (solve6(J, rhs, dx)) {
                status = 1;
                break;
            }
            double step = 0.0;
            for (int i = 0; i < 6; i++)
                step += dx[i] * dx[i];
            step = sqrt(step);
            if (!isfinite(step)) {
                status = 2;
                break;
            }
            if (step > 0.05)
                for (int i = 0; i < 6; i++)
                    dx[i] = dx[i] * (0.05 / step);
            turn(dx + 3, R);
            for (int r = 0; r < 3; r++)
                t[r] = t[r] + dx[r];
            if (step < 1e-7 && tol >= 1e-12) {
                status = 0;
                break;
            }
        }
        if (status == 0)
            for (int r = 0; r < 3; r++) {
                for (int c = 0; c < 3; c++)
                    out[4 * r + c] = R[r][c];
                out[4 * r + 3] = t[r];
            }
    }
    release_buffers(b, 4);
    return PyLong_FromLong(status);
}

static PyMethodDef methods[] = {
    {"fk", fk, METH_VARARGS, "6-RSS forward kinematics by Newton from a guess."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_rss_fk", "The 6-RSS forward kinematics, compiled.", -1, methods,
};

PyMODINIT_FUNC PyInit__rss_fk(void) { return PyModule_Create(&module); }
