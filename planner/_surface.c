/* The nearest point of a triangle mesh to each query point, compiled (planner/surface.py,
 * ``Surface.closest``).
 *
 * surface.py holds the numpy reference (a k-d tree of face centroids bounds the candidates);
 * tests/planner/test_surface.py checks that both give the same distances, points and faces to
 * rounding. Here the candidates come from a uniform grid of cells instead, which surface.py
 * builds once per surface: each face is listed in every cell its bounding box touches.
 *
 *   closest(points, n, nf, tri, box, normals, grid, dims, start, n_cells, cell_faces, n_listed,
 *           tie, stamp, out_points, out_distance, out_face)
 *       points (n x 3) [m]; tri (nf x 9): each face's corners a, b, c; box (nf x 6): its bounding
 *       box, lower corner then upper; normals (nf x 3); grid (4): the origin and the cell size
 *       [m]; dims (3, int64): cells per axis; start (n_cells + 1, int64) and cell_faces
 *       (n_listed, int64): the faces of cell (x dims[1] + y) dims[2] + z are cell_faces[start[c]
 *       : start[c + 1]], in increasing order; tie [m]: distances within it of the least count as
 *       tied; stamp (nf, int64): scratch, all -1 on entry. Writes per point the nearest point,
 *       the signed distance and the face (the least index among exactly equal distances):
 *       out_points (n x 3), out_distance (n), out_face (n, int64). Every array is C-contiguous
 *       and of exactly these shapes (twin/_buffers.h checks them: TypeError otherwise).
 *
 * Per point the cells are visited in rings of growing Chebyshev distance around the point's
 * cell. A face not listed in the rings visited so far has its box outside them, so it lies at
 * least as far as the rings' nearest wall: the search stops when that wall is farther than the
 * best distance plus the tie. The sign is the one the faces within the tie agree on by the sum
 * of their sides, as in the reference (a corner or edge is shared by several faces).
 *
 * The closest point on a triangle is C. Ericson's Voronoi-region test, in the reference's order
 * of regions and with its operations. Plain IEEE double arithmetic; the build turns
 * floating-point contraction off.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#include "../twin/_buffers.h"

typedef long long i64;

static double dot3(const double *u, const double *v) { return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]; }

/* q := the point of triangle (a, b, c) nearest to p. */
static void closest_on_triangle(const double *p, const double *a, const double *b, const double *c,
                                double *q) {
    double ab[3], ac[3], ap[3], bp[3], cp[3];
    for (int j = 0; j < 3; j++) {
        ab[j] = b[j] - a[j];
        ac[j] = c[j] - a[j];
        ap[j] = p[j] - a[j];
        bp[j] = p[j] - b[j];
        cp[j] = p[j] - c[j];
    }
    double d1 = dot3(ab, ap), d2 = dot3(ac, ap), d3 = dot3(ab, bp), d4 = dot3(ac, bp);
    double d5 = dot3(ab, cp), d6 = dot3(ac, cp);
    double va = d3 * d6 - d5 * d4, vb = d5 * d2 - d1 * d6, vc = d1 * d4 - d3 * d2;
    if (d1 <= 0 && d2 <= 0) { /* corner a */
        for (int j = 0; j < 3; j++) q[j] = a[j];
    } else if (d3 >= 0 && d4 <= d3) { /* corner b */
        for (int j = 0; j < 3; j++) q[j] = b[j];
    } else if (d6 >= 0 && d5 <= d6) { /* corner c */
        for (int j = 0; j < 3; j++) q[j] = c[j];
    } else if (vc <= 0 && d1 >= 0 && d3 <= 0) { /* edge ab */
        double v = d1 / (d1 - d3);
        for (int j = 0; j < 3; j++) q[j] = a[j] + v * ab[j];
    } else if (vb <= 0 && d2 >= 0 && d6 <= 0) { /* edge ac */
        double w = d2 / (d2 - d6);
        for (int j = 0; j < 3; j++) q[j] = a[j] + w * ac[j];
    } else if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) { /* edge bc */
        double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        for (int j = 0; j < 3; j++) q[j] = b[j] + w * (c[j] - b[j]);
    } else { /* the face itself */
        double denom = 1.0 / (va + vb + vc);
        double v = vb * denom, w = vc * denom;
        for (int j = 0; j < 3; j++) q[j] = a[j] + v * ab[j] + w * ac[j];
    }
}

typedef struct {
    double d, side;
} Tied;

typedef struct {
    const double *tri, *box, *normals;
    const i64 *start, *cell_faces;
    i64 *stamp;
    double tie;
    Tied *tied; /* the candidates within the tie of the best so far, for the sign */
    i64 n_tied;
    double best, q[3];
    i64 face;
} Search;

/* Every face of one cell not yet seen for point k: its exact distance where its box allows. */
static void visit(Search *s, i64 cell, const double *p, i64 k) {
    for (i64 e = s->start[cell]; e < s->start[cell + 1]; e++) {
        i64 f = s->cell_faces[e];
        if (s->stamp[f] == k)
            continue;
        s->stamp[f] = k;
        const double *lo = s->box + 6 * f, *hi = lo + 3;
        double out2 = 0.0;
        for (int j = 0; j < 3; j++) {
            double below = lo[j] - p[j], above = p[j] - hi[j];
            double o = (below > 0.0 ? below : 0.0) + (above > 0.0 ? above : 0.0);
            out2 += o * o;
        }
        double lim = s->best + s->tie;
        if (out2 > lim * lim)
            continue;
        const double *t = s->tri + 9 * f;
        double q[3], diff[3];
        closest_on_triangle(p, t, t + 3, t + 6, q);
        for (int j = 0; j < 3; j++) diff[j] = p[j] - q[j];
        double d = sqrt(diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]);
        if (d <= lim) {
            s->tied[s->n_tied].d = d;
            s->tied[s->n_tied].side = dot3(diff, s->normals + 3 * f);
            s->n_tied++;
        }
        if (d < s->best || (d == s->best && f < s->face)) {
            s->best = d;
            s->face = f;
            for (int j = 0; j < 3; j++) s->q[j] = q[j];
        }
    }
}

static i64 cell_of(double x, double origin, double h, i64 n) {
    double c = floor((x - origin) / h);
    if (!(c > 0.0))
        return 0;
    return c >= (double)(n - 1) ? n - 1 : (i64)c;
}

static PyObject *closest(PyObject *self, PyObject *args) {
    PyObject *o[12];
    Py_ssize_t n, nf, n_cells, n_listed;
    double tie;
    if (!PyArg_ParseTuple(args, "OnnOOOOOOnOndOOOO", &o[0], &n, &nf, &o[1], &o[2], &o[3], &o[4],
                          &o[5], &o[6], &n_cells, &o[7], &n_listed, &tie, &o[8], &o[9], &o[10],
                          &o[11]))
        return NULL;
    const BufferSpec spec[12] = {
        {o[0], "points", 'd', 'r', 2, {n, 3}},
        {o[1], "tri", 'd', 'r', 2, {nf, 9}},
        {o[2], "box", 'd', 'r', 2, {nf, 6}},
        {o[3], "normals", 'd', 'r', 2, {nf, 3}},
        {o[4], "grid", 'd', 'r', 1, {4}},
        {o[5], "dims", 'q', 'r', 1, {3}},
        {o[6], "start", 'q', 'r', 1, {n_cells + 1}},
        {o[7], "cell_faces", 'q', 'r', 1, {n_listed}},
        {o[8], "stamp", 'q', 'w', 1, {nf}},
        {o[9], "out_points", 'd', 'w', 2, {n, 3}},
        {o[10], "out_distance", 'd', 'w', 1, {n}},
        {o[11], "out_face", 'q', 'w', 1, {n}},
    };
    Py_buffer b[12];
    if (take_buffers("closest", spec, b, 12))
        return NULL;
    const double *grid = b[4].buf;
    const i64 *dims = b[5].buf;
    if (dims[0] * dims[1] * dims[2] != n_cells || nf == 0) {
        release_buffers(b, 12);
        PyErr_SetString(PyExc_ValueError, "closest: the grid's dims do not match its cells");
        return NULL;
    }
    Search s = {b[1].buf, b[2].buf, b[3].buf, b[6].buf, b[7].buf, b[8].buf, tie, NULL, 0, 0.0,
                {0.0, 0.0, 0.0}, -1};
    s.tied = PyMem_Malloc((size_t)nf * sizeof(Tied));
    if (s.tied == NULL) {
        release_buffers(b, 12);
        return PyErr_NoMemory();
    }
    const double *points = b[0].buf, h = grid[3];
    double *out_q = b[9].buf, *out_d = b[10].buf;
    i64 *out_f = b[11].buf;
    Py_BEGIN_ALLOW_THREADS;
    for (i64 k = 0; k < n; k++) {
        const double *p = points + 3 * k;
        i64 c[3];
        for (int j = 0; j < 3; j++) c[j] = cell_of(p[j], grid[j], h, dims[j]);
        s.best = INFINITY;
        s.face = -1;
        s.n_tied = 0;
        for (i64 r = 0;; r++) {
            i64 lo[3], hi[3];
            for (int j = 0; j < 3; j++) {
                lo[j] = c[j] - r > 0 ? c[j] - r : 0;
                hi[j] = c[j] + r < dims[j] - 1 ? c[j] + r : dims[j] - 1;
            }
            /* the cells of ring r: those at Chebyshev distance r from c */
            for (i64 x = lo[0]; x <= hi[0]; x++) {
                int x_wall = (x == c[0] - r || x == c[0] + r);
                for (i64 y = lo[1]; y <= hi[1]; y++) {
                    int wall = x_wall || y == c[1] - r || y == c[1] + r;
                    i64 row = (x * dims[1] + y) * dims[2];
                    if (wall) {
                        for (i64 z = lo[2]; z <= hi[2]; z++) visit(&s, row + z, p, k);
                    } else {
                        if (c[2] - r >= 0)
                            visit(&s, row + c[2] - r, p, k);
                        if (r > 0 && c[2] + r <= dims[2] - 1)
                            visit(&s, row + c[2] + r, p, k);
                    }
                }
            }
            /* the nearest wall of the rings beyond which faces are still unseen */
            double wall = INFINITY;
            for (int j = 0; j < 3; j++) {
                if (c[j] - r > 0) {
                    double g = p[j] - (grid[j] + (double)(c[j] - r) * h);
                    if (g < wall) wall = g;
                }
                if (c[j] + r < dims[j] - 1) {
                    double g = grid[j] + (double)(c[j] + r + 1) * h - p[j];
                    if (g < wall) wall = g;
                }
            }
            if (wall == INFINITY || wall > s.best + tie)
                break;
        }
        double sides = 0.0;
        for (i64 t = 0; t < s.n_tied; t++)
            if (s.tied[t].d <= s.best + tie)
                sides += s.tied[t].side;
        for (int j = 0; j < 3; j++) out_q[3 * k + j] = s.q[j];
        out_d[k] = sides < 0 ? -s.best : s.best;
        out_f[k] = s.face;
    }
    Py_END_ALLOW_THREADS;
    PyMem_Free(s.tied);
    release_buffers(b, 12);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"closest", closest, METH_VARARGS, "Nearest mesh points, signed distances and faces."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_surface", "The mandrel surface's closest-point search, compiled.", -1,
    methods,
};

PyMODINIT_FUNC PyInit__surface(void) { return PyModule_Create(&module); }
