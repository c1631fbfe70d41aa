/* Taking the buffers of a compiled module's arguments (twin/sensing/_measure.c,
 * twin/kinematics/_rss.c, twin/kinematics/_serial.c): each a C-contiguous buffer of at least
 * so many bytes, writable where the function writes into it. */
#ifndef TWIN_BUFFERS_H
#define TWIN_BUFFERS_H

typedef struct {
    PyObject *obj;
    Py_ssize_t bytes; /* the least length [bytes] */
    int writable;
    const char *what; /* the argument's name, for the error */
} BufferSpec;

static void release_buffers(Py_buffer *b, int n) {
    for (int k = 0; k < n; k++)
        PyBuffer_Release(&b[k]);
}

/* Takes the n buffers of spec into b; on a failure releases those taken, sets the Python error
 * and returns -1 (else 0). */
static int take_buffers(const BufferSpec *spec, Py_buffer *b, int n) {
    for (int k = 0; k < n; k++) {
        int flags = PyBUF_C_CONTIGUOUS | (spec[k].writable ? PyBUF_WRITABLE : 0);
        if (PyObject_GetBuffer(spec[k].obj, &b[k], flags) != 0) {
            release_buffers(b, k);
            return -1;
        }
        if (b[k].len < spec[k].bytes) {
            PyErr_Format(PyExc_ValueError, "%s: %zd bytes, need %zd", spec[k].what, b[k].len,
                         spec[k].bytes);
            release_buffers(b, k + 1);
            return -1;
        }
    }
    return 0;
}

#endif
