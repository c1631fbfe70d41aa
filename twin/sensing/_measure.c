/* The photogrammetry measurement's arithmetic per sample, compiled (twin/sensing/sensor.py).
 *
 * sensor.py holds the same steps in numpy, and is the reference: tests/sensing/test_sensor.py
 * checks that both give the same measurement to rounding. Here they are loops over the 58
 * reflectors, where numpy spends most of its time in per-call work on arrays of 58 rows.
 *
 *   geometry(params, objects, poses, pts, uv, ok, ray_from, ray_to) -> m
 *       Eq. 4-5 (true reflectors into F_ps), Eq. 3 (both cameras' pixels), the field of view
 *       and the reflectors' facing cone; for the m candidates seen by both cameras, the two
 *       lines of sight in F_pb (camera 0's m rays, then camera 1's) for the plant's ray test.
 *   select(ok, n, n_platform, m, blocked, uv_all, noisy, noise, model_all, uv, model) -> split
 *       After the ray test: the m candidates (ok, in order) whose line of sight is blocked
 *       (blocked, m bytes) are no longer ok; the k visible reflectors' pixels (uv_all, 2 x n x 2)
 *       plus the pixel noise drawn for them (noise, 2 x k x 2; added where noisy) are packed into
 *       uv (2 x k x 2) and their model points (model_all, n x 3) into model (k x 3), in order;
 *       returns how many of them are the platform's (the first n_platform reflectors).
 *   triangulate(cams, uv, model, split, tri, moments)
 *       Midpoints of the two viewing rays of each visible reflector's noisy pixels, and per
 *       object (rows [0, split) and [split, m)) the centroids of model and measured points and
 *       their cross-covariance, the rigid fit's input.
 *   fit(moments, o, model, tri, lo, hi, T) -> RMS distance of the fitted model to the points [m]
 *       The rigid fit of object o (0 or 1) from its moments: the rotation by Horn's quaternion
 *       method (the unit eigenvector of the largest eigenvalue of the 4 x 4 symmetric matrix
 *       built from the cross-covariance, by Jacobi's method), which is the proper rotation the
 *       reference's Kabsch SVD with its reflection fix gives, to rounding; then t = cb - R ca.
 *       T (16) is the fitted pose T_ps_obj; the RMS is over rows [lo, hi) of model and tri.
 *
 * Arguments are C-contiguous float64 arrays (ok and blocked: bool or uint8) of the shapes above,
 * laid out as sensor.py packs them; twin/_buffers.h checks each one's type, shape and contiguity
 * and raises TypeError for a wrong one. The arithmetic is plain IEEE double; the build turns floating-point contraction off, so every
 * machine rounds the same way.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#include "../_buffers.h"

/* params: R_cam_ps (2 x 9), t_cam_ps (2 x 3), c_ps (2 x 3), f = fx fy cx cy (2 x 4),
 * size = w h (2 x 2), cos_cone, T_pb_ps (3 x 4 rows), c_pb (2 x 3), los_margin. */
#define P_R 0
#define P_T 18
#define P_C 24
#define P_F 30
#define P_SIZE 38
#define P_COS 42
#define P_PB 43
#define P_CPB 55
#define P_MARGIN 61
#define P_LEN 62

static PyObject *geometry(PyObject *self, PyObject *args) {
    PyObject *o_par, *o_obj, *o_pose, *o_pts, *o_uv, *o_ok, *o_from, *o_to;
    Py_ssize_t n, n_p;
    if (!PyArg_ParseTuple(args, "OOOnnOOOOO", &o_par, &o_obj, &o_pose, &n, &n_p, &o_pts, &o_uv,
                          &o_ok, &o_from, &o_to))
        return NULL;
    if (n_p < 0 || n_p > n) {
        PyErr_SetString(PyExc_ValueError, "geometry: n_platform outside [0, n]");
        return NULL;
    }
    const BufferSpec spec[8] = {
        {o_par, "params", 'd', 'r', 1, {P_LEN}},
        {o_obj, "objects", 'd', 'r', 2, {n, 6}},
        {o_pose, "poses", 'd', 'r', 2, {2, 12}},
        {o_pts, "pts", 'd', 'w', 2, {n, 3}},
        {o_uv, "uv", 'd', 'w', 3, {2, n, 2}},
        {o_ok, "ok", '?', 'w', 1, {n}},
        {o_from, "ray_from", 'd', 'w', 2, {2 * n, 3}},
        {o_to, "ray_to", 'd', 'w', 2, {2 * n, 3}},
    };
    Py_buffer b[8];
    if (take_buffers("geometry", spec, b, 8))
        return NULL;
    PyObject *result;
    {
        const double *P = b[0].buf, *O = b[1].buf, *pose = b[2].buf;
        double *pts = b[3].buf, *uv = b[4].buf, *from = b[6].buf, *to = b[7].buf;
        unsigned char *ok = b[5].buf;
        Py_ssize_t m = 0;
        for (Py_ssize_t i = 0; i < n; i++) {
            const double *T = pose + (i < n_p ? 0 : 12); /* T_ps_pe, then T_ps_se */
            const double *q = O + 6 * i, *nq = q + 3;
            double p[3], nr[3];
            for (int r = 0; r < 3; r++) {
                const double *row = T + 4 * r;
                p[r] = q[0] * row[0] + q[1] * row[1] + q[2] * row[2] + row[3];
                nr[r] = nq[0] * row[0] + nq[1] * row[1] + nq[2] * row[2];
            }
            pts[3 * i] = p[0];
            pts[3 * i + 1] = p[1];
            pts[3 * i + 2] = p[2];
            int seen = 1;
            for (int c = 0; c < 2; c++) {
                const double *R = P + P_R + 9 * c, *t = P + P_T + 3 * c, *f = P + P_F + 4 * c;
                double pc[3];
                for (int r = 0; r < 3; r++)
                    pc[r] = R[3 * r] * p[0] + R[3 * r + 1] * p[1] + R[3 * r + 2] * p[2] + t[r];
                double z = pc[2];
                double u = f[0] * pc[0] / z + f[2];
                double v = f[1] * pc[1] / z + f[3];
                uv[(c * n + i) * 2] = u;
                uv[(c * n + i) * 2 + 1] = v;
                const double *cam = P + P_C + 3 * c;
                double tc0 = cam[0] - p[0], tc1 = cam[1] - p[1], tc2 = cam[2] - p[2];
                int facing = nr[0] * tc0 + nr[1] * tc1 + nr[2] * tc2 >
                             P[P_COS] * sqrt(tc0 * tc0 + tc1 * tc1 + tc2 * tc2);
                int inside = z > 0 && u >= 0 && u < P[P_SIZE + 2 * c] && v >= 0 &&
                             v < P[P_SIZE + 2 * c + 1];
                seen = seen && inside && facing;
            }
            ok[i] = (unsigned char)seen;
            m += seen;
        }
        /* Lines of sight of the candidates, in F_pb: camera 0's m rays, then camera 1's. */
        const double *A = P + P_PB, margin = P[P_MARGIN];
        Py_ssize_t j = 0;
        for (Py_ssize_t i = 0; i < n; i++) {
            if (!ok[i])
                continue;
            const double *p = pts + 3 * i;
            double q[3];
            for (int r = 0; r < 3; r++)
                q[r] = p[0] * A[4 * r] + p[1] * A[4 * r + 1] + p[2] * A[4 * r + 2] + A[4 * r + 3];
            for (int c = 0; c < 2; c++) {
                const double *cam = P + P_CPB + 3 * c;
                double dx = q[0] - cam[0], dy = q[1] - cam[1], dz = q[2] - cam[2];
                double len = sqrt(dx * dx + dy * dy + dz * dz);
                double *fr = from + 3 * (c * m + j), *t = to + 3 * (c * m + j);
                fr[0] = cam[0];
                fr[1] = cam[1];
                fr[2] = cam[2];
                t[0] = q[0] - dx / len * margin;
                t[1] = q[1] - dy / len * margin;
                t[2] = q[2] - dz / len * margin;
            }
            j++;
        }
        result = PyLong_FromSsize_t(m);
    }
    release_buffers(b, 8);
    return result;
}

/* cams: per camera Kinv (9, rows) then T_ps_cam (12, rows 3 x 4): 2 x 21. */
static PyObject *select_visible(PyObject *self, PyObject *args) {
    PyObject *o_ok, *o_blocked, *o_uv_all, *o_noise, *o_model_all, *o_uv, *o_model;
    Py_ssize_t n, n_p, m;
    int noisy;
    if (!PyArg_ParseTuple(args, "OnnnOOpOOOO", &o_ok, &n, &n_p, &m, &o_blocked, &o_uv_all, &noisy,
                          &o_noise, &o_model_all, &o_uv, &o_model))
        return NULL;
    if (m < 0 || m > n || n_p < 0 || n_p > n) {
        PyErr_SetString(PyExc_ValueError, "select: m or n_platform outside [0, n]");
        return NULL;
    }
    /* uv, model and noise are checked for their k visible reflectors below, once k is known. */
    const BufferSpec spec[7] = {
        {o_ok, "ok", '?', 'w', 1, {n}},
        {o_blocked, "blocked", '?', 'r', 1, {m}},
        {o_uv_all, "uv_all", 'd', 'r', 3, {2, n, 2}},
        {o_noise, "noise", 'd', 'r', 0, {0}},
        {o_model_all, "model_all", 'd', 'r', 2, {n, 3}},
        {o_uv, "uv", 'd', 'w', 0, {0}},
        {o_model, "model", 'd', 'w', 0, {0}},
    };
    Py_buffer b[7];
    if (take_buffers("select", spec, b, 7))
        return NULL;
    char *ok = b[0].buf;
    const char *blocked = b[1].buf;
    /* The candidates (ok, in order) whose line of sight is clear: k of them, counted first so
     * that nothing is written before the buffers for them are checked. */
    Py_ssize_t j = 0, k = 0;
    for (Py_ssize_t i = 0; i < n; i++)
        if (ok[i]) {
            if (!(j < m && blocked[j]))
                k++;
            j++;
        }
    /* The k visible reflectors' pixels and model points, and their noise where it is added. */
    const BufferSpec visible[3] = {
        {o_uv, "uv", 'd', 'w', 0, {4 * k}},
        {o_model, "model", 'd', 'w', 0, {3 * k}},
        {o_noise, "noise", 'd', 'r', 0, {4 * k}},
    };
    const int at[3] = {5, 6, 3};
    for (int j = 0; j < (noisy ? 3 : 2); j++)
        if (!fits(&visible[j], &b[at[j]])) {
            refuse("select", &visible[j], &b[at[j]]);
            release_buffers(b, 7);
            return NULL;
        }
    j = 0;
    for (Py_ssize_t i = 0; i < n; i++)
        if (ok[i]) {
            if (j < m && blocked[j])
                ok[i] = 0;
            j++;
        }
    const double *uv_all = b[2].buf, *noise = b[3].buf, *model_all = b[4].buf;
    double *uv = b[5].buf, *model = b[6].buf;
    Py_ssize_t t = 0, split = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        if (!ok[i])
            continue;
        for (int c = 0; c < 2; c++)
            for (int r = 0; r < 2; r++) {
                double px = uv_all[(c * n + i) * 2 + r];
                uv[(c * k + t) * 2 + r] = noisy ? px + noise[(c * k + t) * 2 + r] : px;
            }
        for (int r = 0; r < 3; r++)
            model[3 * t + r] = model_all[3 * i + r];
        if (i < n_p)
            split++;
        t++;
    }
    release_buffers(b, 7);
    return PyLong_FromSsize_t(split);
}

static PyObject *triangulate(PyObject *self, PyObject *args) {
    PyObject *o_cam, *o_uv, *o_model, *o_tri, *o_mom;
    Py_ssize_t m, split;
    if (!PyArg_ParseTuple(args, "OOOnnOO", &o_cam, &o_uv, &o_model, &m, &split, &o_tri, &o_mom))
        return NULL;
    if (split < 0 || split > m) {
        PyErr_SetString(PyExc_ValueError, "split outside [0, m]");
        return NULL;
    }
    /* uv, model and tri are the reused buffers of select: at least their first m rows. */
    const BufferSpec spec[5] = {
        {o_cam, "cams", 'd', 'r', 1, {42}},
        {o_uv, "uv", 'd', 'r', 0, {4 * m}},
        {o_model, "model", 'd', 'r', 0, {3 * m}},
        {o_tri, "tri", 'd', 'w', 0, {3 * m}},
        {o_mom, "moments", 'd', 'w', 2, {2, 15}},
    };
    Py_buffer b[5];
    if (take_buffers("triangulate", spec, b, 5))
        return NULL;
    {
        const double *C = b[0].buf, *uv = b[1].buf, *model = b[2].buf;
        double *tri = b[3].buf, *mom = b[4].buf;
        const double *T0 = C + 9, *T1 = C + 21 + 9;
        double c0[3] = {T0[3], T0[7], T0[11]}, c1[3] = {T1[3], T1[7], T1[11]};
        double w[3] = {c0[0] - c1[0], c0[1] - c1[1], c0[2] - c1[2]};
        for (Py_ssize_t i = 0; i < m; i++) {
            double dir[2][3];
            for (int c = 0; c < 2; c++) {
                const double *K = C + 21 * c, *T = K + 9;
                double px = uv[(c * m + i) * 2], py = uv[(c * m + i) * 2 + 1];
                double k[3];
                for (int r = 0; r < 3; r++)
                    k[r] = px * K[3 * r] + py * K[3 * r + 1] + K[3 * r + 2];
                for (int r = 0; r < 3; r++)
                    dir[c][r] = k[0] * T[4 * r] + k[1] * T[4 * r + 1] + k[2] * T[4 * r + 2];
            }
            const double *d0 = dir[0], *d1 = dir[1];
            double a = d0[0] * d0[0] + d0[1] * d0[1] + d0[2] * d0[2];
            double bb = d0[0] * d1[0] + d0[1] * d1[1] + d0[2] * d1[2];
            double cc = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2];
            double dd = d0[0] * w[0] + d0[1] * w[1] + d0[2] * w[2];
            double e = d1[0] * w[0] + d1[1] * w[1] + d1[2] * w[2];
            double den = a * cc - bb * bb;
            double s = (bb * e - cc * dd) / den, t = (a * e - bb * dd) / den;
            for (int r = 0; r < 3; r++)
                tri[3 * i + r] = 0.5 * ((c0[r] + s * d0[r]) + (c1[r] + t * d1[r]));
        }
        /* Per object: centroids of model and points, then sum (model - ca)(pts - cb)^T. */
        for (int o = 0; o < 2; o++) {
            Py_ssize_t lo = o ? split : 0, hi = o ? m : split, k = hi - lo;
            double *out = mom + 15 * o;
            for (int r = 0; r < 15; r++)
                out[r] = 0.0;
            if (k == 0)
                continue;
            for (Py_ssize_t i = lo; i < hi; i++)
                for (int r = 0; r < 3; r++) {
                    out[r] += model[3 * i + r];
                    out[3 + r] += tri[3 * i + r];
                }
            for (int r = 0; r < 6; r++)
                out[r] /= (double)k;
            for (Py_ssize_t i = lo; i < hi; i++) {
                double x[3], y[3];
                for (int r = 0; r < 3; r++) {
                    x[r] = model[3 * i + r] - out[r];
                    y[r] = tri[3 * i + r] - out[3 + r];
                }
                for (int r = 0; r < 3; r++)
                    for (int c = 0; c < 3; c++)
                        out[6 + 3 * r + c] += x[r] * y[c];
            }
        }
    }
    release_buffers(b, 5);
    Py_RETURN_NONE;
}

/* The eigenvector v (4) of the largest eigenvalue of the symmetric A (destroyed), by cyclic
 * Jacobi rotations until the off-diagonal part is negligible against the whole. */
static void top_eigenvector(double A[4][4], double v[4]) {
    double V[4][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}};
    double norm = 0.0;
    for (int r = 0; r < 4; r++)
        for (int c = 0; c < 4; c++)
            norm += A[r][c] * A[r][c];
    for (int sweep = 0; sweep < 50; sweep++) {
        double off = 0.0;
        for (int p = 0; p < 3; p++)
            for (int q = p + 1; q < 4; q++)
                off += A[p][q] * A[p][q];
        if (off <= 1e-36 * norm)
            break;
        for (int p = 0; p < 3; p++)
            for (int q = p + 1; q < 4; q++) {
                if (A[p][q] == 0.0)
                    continue;
                /* The rotation (c, s) in the (p, q) plane that zeroes A[p][q]. */
                double theta = (A[q][q] - A[p][p]) / (2.0 * A[p][q]);
                double t = 1.0 / (fabs(theta) + sqrt(theta * theta + 1.0));
                if (theta < 0.0)
                    t = -t;
                double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
                for (int k = 0; k < 4; k++) { /* A := A J */
                    double akp = A[k][p], akq = A[k][q];
                    A[k][p] = c * akp - s * akq;
                    A[k][q] = s * akp + c * akq;
                }
                for (int k = 0; k < 4; k++) { /* A := J^T A */
                    double apk = A[p][k], aqk = A[q][k];
                    A[p][k] = c * apk - s * aqk;
                    A[q][k] = s * apk + c * aqk;
                }
                for (int k = 0; k < 4; k++) { /* V := V J */
                    double vkp = V[k][p], vkq = V[k][q];
                    V[k][p] = c * vkp - s * vkq;
                    V[k][q] = s * vkp + c * vkq;
                }
            }
    }
    int best = 0;
    for (int k = 1; k < 4; k++)
        if (A[k][k] > A[best][best])
            best = k;
    for (int k = 0; k < 4; k++)
        v[k] = V[k][best];
}

static PyObject *fit(PyObject *self, PyObject *args) {
    PyObject *o_mom, *o_model, *o_tri, *o_T;
    int o;
    Py_ssize_t lo, hi;
    if (!PyArg_ParseTuple(args, "OiOOnnO", &o_mom, &o, &o_model, &o_tri, &lo, &hi, &o_T))
        return NULL;
    if (o < 0 || o > 1 || lo < 0 || hi <= lo) {
        PyErr_SetString(PyExc_ValueError, "need o in {0, 1} and 0 <= lo < hi");
        return NULL;
    }
    const BufferSpec spec[4] = {
        {o_mom, "moments", 'd', 'r', 2, {2, 15}},
        {o_model, "model", 'd', 'r', 0, {3 * hi}},
        {o_tri, "tri", 'd', 'r', 0, {3 * hi}},
        {o_T, "T", 'd', 'w', 2, {4, 4}},
    };
    Py_buffer b[4];
    if (take_buffers("fit", spec, b, 4))
        return NULL;
    PyObject *result;
    {
        const double *mom = (const double *)b[0].buf + 15 * o, *model = b[1].buf, *tri = b[2].buf;
        double *T = b[3].buf;
        const double *ca = mom, *cb = mom + 3, *H = mom + 6; /* H[3 r + c] = sum x_r y_c */
        double xx = H[0], xy = H[1], xz = H[2], yx = H[3], yy = H[4], yz = H[5];
        double zx = H[6], zy = H[7], zz = H[8];
        double N[4][4] = {
            {xx + yy + zz, yz - zy, zx - xz, xy - yx},
            {yz - zy, xx - yy - zz, xy + yx, zx + xz},
            {zx - xz, xy + yx, -xx + yy - zz, yz + zy},
            {xy - yx, zx + xz, yz + zy, -xx - yy + zz},
        };
        double q[4];
        top_eigenvector(N, q);
        double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
        double w = q[0] / n, x = q[1] / n, y = q[2] / n, z = q[3] / n;
        double R[3][3] = {
            {1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)},
            {2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)},
            {2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)},
        };
        for (int r = 0; r < 3; r++) {
            for (int c = 0; c < 3; c++)
                T[4 * r + c] = R[r][c];
            T[4 * r + 3] = cb[r] - (R[r][0] * ca[0] + R[r][1] * ca[1] + R[r][2] * ca[2]);
        }
        T[12] = T[13] = T[14] = 0.0;
        T[15] = 1.0;
        double sum = 0.0;
        for (Py_ssize_t i = lo; i < hi; i++) {
            const double *m = model + 3 * i;
            for (int r = 0; r < 3; r++) {
                const double *row = T + 4 * r;
                double e = m[0] * row[0] + m[1] * row[1] + m[2] * row[2] + row[3] - tri[3 * i + r];
                sum += e * e;
            }
        }
        result = PyFloat_FromDouble(sqrt(sum / (double)(hi - lo)));
    }
    release_buffers(b, 4);
    return result;
}

static PyMethodDef methods[] = {
    {"geometry", geometry, METH_VARARGS, "Reflectors in F_ps, pixels, visibility, lines of sight."},
    {"select", select_visible, METH_VARARGS, "The visible reflectors' noisy pixels and models."},
    {"triangulate", triangulate, METH_VARARGS, "Ray midpoints and the rigid fits' moments."},
    {"fit", fit, METH_VARARGS, "An object's rigid fit from its moments, and its RMS residual."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_measure", "The sensor's per-sample arithmetic, compiled.", -1, methods,
};

PyMODINIT_FUNC PyInit__measure(void) { return PyModule_Create(&module); }
