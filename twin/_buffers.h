/* Taking the array arguments of a compiled module (twin/native/registry.py lists the modules).
 *
 * Every array a kernel reads or writes is checked here before its first element is touched: its
 * element type (the buffer's format and item size), its shape (ndim and each length, or for a
 * scratch buffer reused across calls at least so many elements) and that it is C-contiguous, and
 * writable where the kernel writes into it. A wrong one raises TypeError naming the function, the
 * argument, what it needs and what it got, e.g.
 *
 *     drive_step: target needs a C-contiguous float64 array of shape (13,); got int64 of shape (13,)
 *
 * rather than being read as other numbers (an int64 array read as doubles gives 5e-324).
 * The exporter (numpy) checks contiguity and writability as it hands the buffer over; the type
 * and shape are a few comparisons more. All told some 15 ns an argument (design.md, "Compiled
 * arithmetic", has the measurement).
 */
#ifndef TWIN_BUFFERS_H
#define TWIN_BUFFERS_H

#include <stdio.h>
#include <string.h>

#define ANY ((Py_ssize_t)-1) /* a dimension of any length */

typedef struct {
    PyObject *obj;
    const char *what;    /* the argument's name, for the error */
    char type;           /* 'd': float64; 'q': int64; '?': one byte per flag (numpy bool, uint8) */
    char access;         /* 'r': read only; 'w': written into */
    int ndim;            /* > 0: exactly this shape; 0: any shape, at least shape[0] elements */
    Py_ssize_t shape[3]; /* the lengths (ANY: any length) or, with ndim 0, the least count */
} BufferSpec;

/* The element type a format string and item size stand for ('d', 'q', '?', 'B'), or 0. */
static char buffer_type(const Py_buffer *v) {
    const char *f = v->format ? v->format : "B";
    if (*f == '@' || *f == '=')
        f++;
#if PY_LITTLE_ENDIAN
    else if (*f == '<')
        f++;
#else
    else if (*f == '>' || *f == '!')
        f++;
#endif
    if (f[0] == '\0' || f[1] != '\0')
        return 0;
    switch (f[0]) {
    case 'd':
        return v->itemsize == 8 ? 'd' : 0;
    case 'q':
    case 'l':
        return v->itemsize == 8 ? 'q' : 0;
    case '?':
        return v->itemsize == 1 ? '?' : 0;
    case 'B':
        return v->itemsize == 1 ? 'B' : 0;
    default:
        return 0;
    }
}

static const char *type_name(char t) {
    return t == 'd' ? "float64" : t == 'q' ? "int64" : "bool or uint8";
}

/* What a buffer holds, in words: "int64 of shape (13,)", "format 'f' (4 bytes) of shape (2, 3)". */
static void describe(const Py_buffer *v, char *out, size_t size) {
    static const struct {
        const char *fmt;
        const char *name;
    } names[] = {{"d", "float64"}, {"f", "float32"}, {"e", "float16"}, {"q", "int64"},
                 {"l", "int64"},   {"i", "int32"},   {"h", "int16"},   {"b", "int8"},
                 {"Q", "uint64"},  {"L", "uint64"},  {"I", "uint32"},  {"H", "uint16"},
                 {"B", "uint8"},   {"?", "bool"},    {"Zd", "complex128"}};
    const char *f = v->format ? v->format : "B";
    const char *bare = (*f == '@' || *f == '=' || *f == '<') ? f + 1 : f;
    const char *name = NULL;
    for (size_t k = 0; k < sizeof(names) / sizeof(names[0]); k++)
        if (strcmp(bare, names[k].fmt) == 0 && (v->itemsize == 8 || strcmp(bare, "l") != 0))
            name = names[k].name;
    int w = name ? snprintf(out, size, "%s", name)
                 : snprintf(out, size, "format '%s' (%zd bytes)", f, v->itemsize);
    if (w < 0 || (size_t)w >= size)
        return;
    w += snprintf(out + w, size - w, " of shape (");
    for (int k = 0; k < v->ndim && (size_t)w < size; k++)
        w += snprintf(out + w, size - w, k + 1 < v->ndim ? "%zd, " : v->ndim == 1 ? "%zd," : "%zd",
                      v->shape ? v->shape[k] : v->len / v->itemsize);
    if ((size_t)w < size)
        snprintf(out + w, size - w, ")");
}

/* What the spec needs, in words: "a C-contiguous writable float64 array of shape (2, ANY)". */
static void needs(const BufferSpec *s, char *out, size_t size) {
    int w = snprintf(out, size, "a C-contiguous %s%s ", s->access == 'w' ? "writable " : "",
                     type_name(s->type));
    if (w < 0 || (size_t)w >= size)
        return;
    if (s->ndim == 0) {
        snprintf(out + w, size - w, "array of at least %zd elements", s->shape[0]);
        return;
    }
    w += snprintf(out + w, size - w, "array of shape (");
    for (int k = 0; k < s->ndim && (size_t)w < size; k++) {
        const char *sep = k + 1 < s->ndim ? ", " : s->ndim == 1 ? "," : "";
        w += s->shape[k] == ANY ? snprintf(out + w, size - w, "any%s", sep)
                                : snprintf(out + w, size - w, "%zd%s", s->shape[k], sep);
    }
    if ((size_t)w < size)
        snprintf(out + w, size - w, ")");
}

/* Whether a taken buffer has the spec's element type and shape. */
static int fits(const BufferSpec *s, const Py_buffer *v) {
    char t = buffer_type(v);
    if (!(t == s->type || (s->type == '?' && t == 'B')))
        return 0;
    if (s->ndim == 0)
        return v->len / v->itemsize >= s->shape[0];
    if (v->ndim != s->ndim)
        return 0;
    for (int k = 0; k < s->ndim; k++)
        if (s->shape[k] != ANY && v->shape[k] != s->shape[k])
            return 0;
    return 1;
}

static void release_buffers(Py_buffer *b, int n) {
    for (int k = 0; k < n; k++)
        PyBuffer_Release(&b[k]);
}

/* Raises the TypeError for the taken buffer v that does not fit the spec s of the function fn. */
static void refuse(const char *fn, const BufferSpec *s, const Py_buffer *v) {
    char need[160], got[160];
    const char *why = !fits(s, v)                       ? ""
                      : !PyBuffer_IsContiguous(v, 'C')  ? ", not C-contiguous"
                      : s->access == 'w' && v->readonly ? ", read-only"
                                                        : ", refused by its exporter";
    needs(s, need, sizeof(need));
    describe(v, got, sizeof(got));
    PyErr_Format(PyExc_TypeError, "%s: %s needs %s; got %s%s", fn, s->what, need, got, why);
}

/* Takes the n buffers of spec into b for the function fn; on a misfit releases those taken,
 * raises TypeError and returns -1 (else 0). */
static int take_buffers(const char *fn, const BufferSpec *spec, Py_buffer *b, int n) {
    for (int k = 0; k < n; k++) {
        const BufferSpec *s = &spec[k];
        /* The exporter checks contiguity and writability itself; where it refuses, the buffer is
         * taken again as it is, to say what is wrong with it. */
        int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (s->access == 'w' ? PyBUF_WRITABLE : 0);
        if (PyObject_GetBuffer(s->obj, &b[k], flags) == 0 && fits(s, &b[k]))
            continue;
        if (PyErr_Occurred())
            PyErr_Clear();
        else
            PyBuffer_Release(&b[k]);
        if (PyObject_GetBuffer(s->obj, &b[k], PyBUF_RECORDS_RO) != 0) {
            char need[160];
            PyErr_Clear();
            needs(s, need, sizeof(need));
            PyErr_Format(PyExc_TypeError, "%s: %s needs %s; got %.80s, which is not an array",
                         fn, s->what, need, Py_TYPE(s->obj)->tp_name);
            release_buffers(b, k);
            return -1;
        }
        refuse(fn, s, &b[k]);
        release_buffers(b, k + 1);
        return -1;
    }
    return 0;
}

#endif
