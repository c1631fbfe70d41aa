/* Lines of sight decided from the cell's convex pieces where the geometry is certain, compiled
 * (twin/plant/sight.py, ``Plant.lines_blocked``).
 *
 * pybullet's ray test casts every segment against every body whose bounding box it crosses, by
 * GJK against the links' convex hulls: most of its cost, and most segments pass a link's box
 * without coming near the link. Here each segment is clipped against each piece's face planes,
 * once pushed out by eps and once pulled in by eps: a segment outside every pushed-out piece is
 * clear, one that enters a pulled-in solid piece is blocked, and only the rest (within eps of a
 * surface, or near a piece that is only a bound, such as a concave mandrel's box) are left for
 * pybullet. tests/plant/test_sight.py holds the answers to pybullet's on many segments.
 *
 *   classify(planes, pieces, frames, a, b, n, eps, blocked, undecided, ua, ub) -> u
 *       planes: (m, 4) doubles, a face plane n.x <= d each, in its piece's frame;
 *       pieces: (p, 8) doubles: frame index, first plane, plane count, solid (1: the planes are
 *       the body's exact convex shape; 0: a bound around it), then a bounding sphere in the
 *       piece's frame (centre 3, radius); p is taken from the buffer's length;
 *       frames: (f, 12) the top three rows of T_pb_frame;
 *       a, b: (n, 3) the segments' ends in F_pb. Writes blocked: (at least n) bools, 1 where
 *       the pieces decide that the segment is blocked, else 0; and the u segments they leave
 *       undecided: their indices into undecided ((at least n) int64) and their ends into ua, ub
 *       ((at least n, 3) doubles, the first u rows), for pybullet to decide.
 *   turned(origins, q, k, c, out)
 *       out[i] := origins[i] Rot(e_k, q[i]) for the c angles q, (c, 12) rows each: a revolute
 *       joint's child frame.
 *   posed(pq, c, out)
 *       out[i] := the rows of the pose (position 3, quaternion x y z w) pq[i], (c, 7) -> (c, 12).
 *
 * Every array is C-contiguous, float64 but where said, of the shapes above (twin/_buffers.h checks
 * them and raises TypeError for a wrong one). Plain IEEE double arithmetic; the build turns
 * floating-point contraction off.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>

#include "../_buffers.h"

#define PIECE_LEN 8

/* Clips the segment la + t (lb - la), t in [0, 1], to the planes n.x <= d + grow; returns whether
 * anything of it is left. */
static int clipped(const double *planes, int count, const double la[3], const double lb[3],
                   double grow) {
    double t0 = 0.0, t1 = 1.0;
    for (int k = 0; k < count; k++) {
        const double *pl = planes + 4 * k;
        double fa = pl[0] * la[0] + pl[1] * la[1] + pl[2] * la[2] - pl[3] - grow;
        double fb = pl[0] * lb[0] + pl[1] * lb[1] + pl[2] * lb[2] - pl[3] - grow;
        if (fa > 0.0 && fb > 0.0)
            return 0;
        if (fa > 0.0) {
            double t = fa / (fa - fb);
            if (t > t0)
                t0 = t;
        } else if (fb > 0.0) {
            double t = fa / (fa - fb);
            if (t < t1)
                t1 = t;
        }
        if (t0 > t1)
            return 0;
    }
    return 1;
}

/* 0: the segment a -> b misses the piece grown by eps; 1: it enters the solid piece shrunk by
 * eps; 2: neither. c: the piece's bounding sphere's centre in F_pb. */
static int against(const double *planes, const double *piece, const double *T, const double c[3],
                   const double a[3], const double b[3], double eps) {
    /* The segment's closest approach to the sphere's centre first. */
    double dx = b[0] - a[0], dy = b[1] - a[1], dz = b[2] - a[2];
    double ex = c[0] - a[0], ey = c[1] - a[1], ez = c[2] - a[2];
    double dd = dx * dx + dy * dy + dz * dz;
    double t = dd > 0.0 ? (ex * dx + ey * dy + ez * dz) / dd : 0.0;
    t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
    double px = ex - t * dx, py = ey - t * dy, pz = ez - t * dz;
    double r = piece[7] + eps;
    if (px * px + py * py + pz * pz > r * r)
        return 0;
    /* The ends in the piece's frame: R^T (x - p). */
    double la[3], lb[3];
    for (int j = 0; j < 3; j++) {
        la[j] = T[j] * (a[0] - T[3]) + T[4 + j] * (a[1] - T[7]) + T[8 + j] * (a[2] - T[11]);
        lb[j] = T[j] * (b[0] - T[3]) + T[4 + j] * (b[1] - T[7]) + T[8 + j] * (b[2] - T[11]);
    }
    const double *pl = planes + 4 * (Py_ssize_t)piece[1];
    int count = (int)piece[2];
    if (!clipped(pl, count, la, lb, eps))
        return 0;
    if (piece[3] != 0.0 && clipped(pl, count, la, lb, -eps))
        return 1;
    return 2;
}

#define MAX_PIECES 256

static PyObject *classify(PyObject *self, PyObject *args) {
    PyObject *o[9];
    Py_ssize_t n;
    double eps;
    if (!PyArg_ParseTuple(args, "OOOOOndOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &n, &eps, &o[5],
                          &o[6], &o[7], &o[8]))
        return NULL;
    if (n < 0) {
        PyErr_SetString(PyExc_ValueError, "n: not negative");
        return NULL;
    }
    /* blocked, undecided, ua and ub are reused buffers with a capacity: at least n rows. */
    const BufferSpec spec[9] = {
        {o[0], "planes", 'd', 'r', 2, {ANY, 4}},
        {o[1], "pieces", 'd', 'r', 2, {ANY, PIECE_LEN}},
        {o[2], "frames", 'd', 'r', 2, {ANY, 12}},
        {o[3], "a", 'd', 'r', 2, {n, 3}},
        {o[4], "b", 'd', 'r', 2, {n, 3}},
        {o[5], "blocked", '?', 'w', 0, {n}},
        {o[6], "undecided", 'q', 'w', 0, {n}},
        {o[7], "ua", 'd', 'w', 0, {3 * n}},
        {o[8], "ub", 'd', 'w', 0, {3 * n}},
    };
    Py_buffer buf[9];
    if (take_buffers("classify", spec, buf, 9))
        return NULL;
    const double *planes = buf[0].buf, *pieces = buf[1].buf, *frames = buf[2].buf;
    const double *a = buf[3].buf, *b = buf[4].buf;
    char *blocked = buf[5].buf;
    int64_t *undecided_at = buf[6].buf;
    double *ua = buf[7].buf, *ub = buf[8].buf;
    Py_ssize_t n_planes = buf[0].shape[0], n_pieces = buf[1].shape[0];
    Py_ssize_t n_frames = buf[2].shape[0];
    if (n_pieces > MAX_PIECES) {
        release_buffers(buf, 9);
        PyErr_Format(PyExc_ValueError, "%zd pieces: at most %d", n_pieces, MAX_PIECES);
        return NULL;
    }
    double centres[MAX_PIECES][3]; /* the bounding spheres' centres in F_pb */
    for (Py_ssize_t k = 0; k < n_pieces; k++) {
        const double *pc = pieces + PIECE_LEN * k;
        if (pc[0] < 0 || pc[0] >= n_frames || pc[1] < 0 || pc[2] < 0 || pc[1] + pc[2] > n_planes) {
            release_buffers(buf, 9);
            PyErr_Format(PyExc_ValueError, "piece %zd: frame or planes out of range", k);
            return NULL;
        }
        const double *T = frames + 12 * (Py_ssize_t)pc[0], *c = pc + 4;
        for (int r = 0; r < 3; r++)
            centres[k][r] = T[4 * r] * c[0] + T[4 * r + 1] * c[1] + T[4 * r + 2] * c[2] + T[4 * r + 3];
    }
    Py_ssize_t undecided = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        int verdict = 0;
        for (Py_ssize_t k = 0; k < n_pieces && verdict != 1; k++) {
            const double *pc = pieces + PIECE_LEN * k;
            int v = against(planes, pc, frames + 12 * (Py_ssize_t)pc[0], centres[k], a + 3 * i,
                            b + 3 * i, eps);
            if (v > verdict)
                verdict = v;
            if (v == 1)
                verdict = 1;
        }
        blocked[i] = verdict == 1;
        if (verdict == 2) {
            undecided_at[undecided] = (int64_t)i;
            for (int j = 0; j < 3; j++) {
                ua[3 * undecided + j] = a[3 * i + j];
                ub[3 * undecided + j] = b[3 * i + j];
            }
            undecided++;
        }
    }
    release_buffers(buf, 9);
    return PyLong_FromSsize_t(undecided);
}

static PyObject *turned(PyObject *self, PyObject *args) {
    PyObject *o[3];
    int k;
    Py_ssize_t c;
    if (!PyArg_ParseTuple(args, "OOinO", &o[0], &o[1], &k, &c, &o[2]))
        return NULL;
    if (k < 0 || k > 2 || c < 0) {
        PyErr_SetString(PyExc_ValueError, "k: 0, 1 or 2; c: not negative");
        return NULL;
    }
    const BufferSpec spec[3] = {
        {o[0], "origins", 'd', 'r', 2, {c, 12}},
        {o[1], "q", 'd', 'r', 1, {c}},
        {o[2], "out", 'd', 'w', 2, {c, 12}},
    };
    Py_buffer buf[3];
    if (take_buffers("turned", spec, buf, 3))
        return NULL;
    const double *origins = buf[0].buf, *angles = buf[1].buf;
    double *out = buf[2].buf;
    /* Rot(e_k) mixes the columns i, j that follow k cyclically: i' = c i + s j, j' = c j - s i. */
    int ci = (k + 1) % 3, cj = (k + 2) % 3;
    for (Py_ssize_t m = 0; m < c; m++) {
        const double *O = origins + 12 * m;
        double *T = out + 12 * m, cs = cos(angles[m]), sn = sin(angles[m]);
        for (int r = 0; r < 3; r++) {
            const double *row = O + 4 * r;
            T[4 * r + k] = row[k];
            T[4 * r + ci] = cs * row[ci] + sn * row[cj];
            T[4 * r + cj] = cs * row[cj] - sn * row[ci];
            T[4 * r + 3] = row[3];
        }
    }
    release_buffers(buf, 3);
    Py_RETURN_NONE;
}

static PyObject *posed(PyObject *self, PyObject *args) {
    PyObject *o[2];
    Py_ssize_t c;
    if (!PyArg_ParseTuple(args, "OnO", &o[0], &c, &o[1]))
        return NULL;
    if (c < 0) {
        PyErr_SetString(PyExc_ValueError, "c: not negative");
        return NULL;
    }
    const BufferSpec spec[2] = {
        {o[0], "pq", 'd', 'r', 2, {c, 7}},
        {o[1], "out", 'd', 'w', 2, {c, 12}},
    };
    Py_buffer buf[2];
    if (take_buffers("posed", spec, buf, 2))
        return NULL;
    const double *src = buf[0].buf;
    double *dst = buf[1].buf;
    for (Py_ssize_t m = 0; m < c; m++) {
        const double *p = src + 7 * m;
        double x = p[3], y = p[4], z = p[5], w = p[6];
        double s = x * x + y * y + z * z + w * w;
        s = s > 0.0 ? 2.0 / s : 0.0;
        double *T = dst + 12 * m;
        T[0] = 1.0 - s * (y * y + z * z);
        T[1] = s * (x * y - z * w);
        T[2] = s * (x * z + y * w);
        T[3] = p[0];
        T[4] = s * (x * y + z * w);
        T[5] = 1.0 - s * (x * x + z * z);
        T[6] = s * (y * z - x * w);
        T[7] = p[1];
        T[8] = s * (x * z - y * w);
        T[9] = s * (y * z + x * w);
        T[10] = 1.0 - s * (x * x + y * y);
        T[11] = p[2];
    }
    release_buffers(buf, 2);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"classify", classify, METH_VARARGS, "Segments clear, blocked or undecided by the pieces."},
    {"turned", turned, METH_VARARGS, "Frames turned about one of their axes."},
    {"posed", posed, METH_VARARGS, "Frames' rows from positions and quaternions."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_sight", "Lines of sight from the convex pieces, compiled.", -1, methods,
};

PyMODINIT_FUNC PyInit__sight(void) { return PyModule_Create(&module); }
