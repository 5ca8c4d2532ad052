/* Shortest paths for many (source, target) pairs on one CSR graph, in one call.
 *
 * The planner's questions are many small searches: a walk through each local graph a route
 * crosses, a landmark route through the Target graph. Each costs a few microseconds of
 * search; through scipy it costs tens for the call and the sub-graph it needs, through
 * Python's heapq more. This module runs them in C over the kept CSR arrays, with no
 * sub-graph and no per-call allocation of graph size: the caller lends the scratch arrays
 * (distances all +inf, flags all 0) and gets them back as they were.
 *
 * It also finds, for many points at once, the nearest of a run of positions (the hand-over
 * poses of a route: the exit pose of one Level-0 nearest the next landmark).
 *
 * The search is A* with an optional lower bound computed on demand from anchor distances
 * (the ALT bound: max over anchors a of |D[a, v] - D[a, t]|; without anchors it is
 * Dijkstra). The heap orders entries by (f, -g, node), exactly as planner._batch.astar_lists
 * orders its tuples, so both return the same path. A node `blocked` is never passed
 * through (it may still be the source or the target).
 *
 * Every index read from the graph is checked against its bounds: a wrong array gives a
 * ValueError, never a read outside it. The GIL is held throughout (the scratch arrays are
 * shared), and the searches are short.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

typedef struct {
    double f;
    double g;
    int64_t node;
} Entry;

typedef struct {
    Entry *items;
    Py_ssize_t size, cap;
} Heap;

typedef struct {
    int64_t *items;
    Py_ssize_t size, cap;
} Touched;

static inline int entry_less(const Entry *a, const Entry *b)
{
    if (a->f != b->f) return a->f < b->f;
    if (a->g != b->g) return a->g > b->g; /* -g ascending: the deeper node first */
    return a->node < b->node;
}

static int heap_push(Heap *h, double f, double g, int64_t node)
{
    if (h->size == h->cap) {
        Py_ssize_t cap = h->cap ? 2 * h->cap : 256;
        Entry *items = realloc(h->items, (size_t)cap * sizeof(Entry));
        if (!items) return -1;
        h->items = items;
        h->cap = cap;
    }
    Py_ssize_t i = h->size++;
    Entry e = {f, g, node};
    while (i > 0) {
        Py_ssize_t up = (i - 1) / 2;
        if (!entry_less(&e, &h->items[up])) break;
        h->items[i] = h->items[up];
        i = up;
    }
    h->items[i] = e;
    return 0;
}

static Entry heap_pop(Heap *h)
{
    Entry top = h->items[0];
    Entry last = h->items[--h->size];
    Py_ssize_t i = 0, n = h->size;
    for (;;) {
        Py_ssize_t c = 2 * i + 1;
        if (c >= n) break;
        if (c + 1 < n && entry_less(&h->items[c + 1], &h->items[c])) c++;
        if (!entry_less(&h->items[c], &last)) break;
        h->items[i] = h->items[c];
        i = c;
    }
    if (n) h->items[i] = last;
    return top;
}

static int touch(Touched *t, int64_t node)
{
    if (t->size == t->cap) {
        Py_ssize_t cap = t->cap ? 2 * t->cap : 256;
        int64_t *items = realloc(t->items, (size_t)cap * sizeof(int64_t));
        if (!items) return -1;
        t->items = items;
        t->cap = cap;
    }
    t->items[t->size++] = node;
    return 0;
}

/* A C-contiguous buffer of `count` items of one kind: 'q' int64, 'i' int32, 'd' float64,
 * 'B' uint8. count < 0: any length (returned in *count). */
static int get_buffer(PyObject *obj, Py_buffer *view, char kind, int writable,
                      const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) return -1;
    const char *fmt = view->format ? view->format : "B";
    if (*fmt == '<' || *fmt == '=' || *fmt == '@') fmt++;
    char have = fmt[0];
    Py_ssize_t size = view->itemsize;
    int ok;
    switch (kind) {
    case 'q': ok = (have == 'q' || have == 'l') && size == 8; break;
    case 'i': ok = (have == 'i' || (have == 'l' && size == 4)) && size == 4; break;
    case 'd': ok = have == 'd' && size == 8; break;
    default: ok = (have == 'B' || have == '?' || have == 'b') && size == 1; break;
    }
    if (!ok || fmt[1] != '\0') {
        PyErr_Format(PyExc_TypeError, "%s: expected a contiguous array of %s, got format '%s'",
                     name,
                     kind == 'q' ? "int64" : kind == 'i' ? "int32" : kind == 'd' ? "float64"
                                                                                 : "uint8",
                     view->format ? view->format : "B");
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static inline double bound_of(const double *anchors, Py_ssize_t k, Py_ssize_t n, int64_t v,
                              int64_t t)
{
    double best = 0.0;
    for (Py_ssize_t a = 0; a < k; a++) {
        double d = fabs(anchors[a * n + v] - anchors[a * n + t]);
        if (d > best) best = d;
    }
    return best;
}

/* One search from s to t; the path (source first) and its length as a new reference, Py_None
 * when no path joins them, NULL with an exception set. The scratch arrays are restored. */
static PyObject *search_one(const int64_t *indptr, Py_ssize_t n, const int32_t *indices,
                            const double *weights, Py_ssize_t arcs, double *dist,
                            int32_t *pred, uint8_t *done, int64_t s, int64_t t,
                            int64_t blocked, const double *anchors, Py_ssize_t k,
                            int64_t shift, Heap *heap, Touched *touched)
{
    PyObject *result = NULL;
    int64_t *nodes = NULL;
    Py_ssize_t hops = 0;
    double length = 0.0;
    heap->size = 0;
    touched->size = 0;
    if (s == t) return Py_BuildValue("([L]d)", (long long)(s + shift), 0.0);
    if (touch(touched, s) < 0) goto nomem;
    dist[s] = 0.0;
    if (heap_push(heap, anchors ? bound_of(anchors, k, n, s, t) : 0.0, 0.0, s) < 0)
        goto nomem;
    while (heap->size) {
        Entry e = heap_pop(heap);
        int64_t u = e.node;
        if (u == t) break;
        if (done[u] || (u == blocked && u != s)) continue;
        done[u] = 1;
        double d = dist[u];
        int64_t a0 = indptr[u], a1 = indptr[u + 1];
        if (a0 < 0 || a1 < a0 || a1 > arcs) {
            PyErr_Format(PyExc_ValueError, "indptr: node %lld has arcs %lld to %lld of %zd",
                         (long long)u, (long long)a0, (long long)a1, arcs);
            goto cleanup;
        }
        for (int64_t a = a0; a < a1; a++) {
            int64_t v = indices[a];
            double w = weights[a];
            if (v < 0 || v >= n) {
                PyErr_Format(PyExc_ValueError, "indices: arc %lld goes to node %lld of %zd",
                             (long long)a, (long long)v, n);
                goto cleanup;
            }
            if (!(w >= 0.0)) {
                PyErr_Format(PyExc_ValueError, "weights: arc %lld has a negative or NaN length",
                             (long long)a);
                goto cleanup;
            }
            double nd = d + w;
            if (nd < dist[v]) {
                if (dist[v] == INFINITY && touch(touched, v) < 0) goto nomem;
                dist[v] = nd;
                pred[v] = (int32_t)u;
                if (heap_push(heap, anchors ? nd + bound_of(anchors, k, n, v, t) : nd, nd,
                              v) < 0)
                    goto nomem;
            }
        }
    }
    if (dist[t] == INFINITY) {
        result = Py_NewRef(Py_None);
        goto cleanup;
    }
    hops = 0;
    /* the path into C memory, the scratch given back, and only then Python objects: making
     * one may run a collection, and with it Python code that plans on the same arrays */
    for (int64_t v = t; v != s; v = pred[v]) {
        if (++hops > n) {
            PyErr_SetString(PyExc_RuntimeError, "a path longer than the graph");
            goto cleanup;
        }
    }
    nodes = malloc((size_t)(hops + 1) * sizeof(int64_t));
    if (!nodes) goto nomem;
    {
        int64_t v = t;
        for (Py_ssize_t i = hops; i >= 0; i--) {
            nodes[i] = v + shift;
            if (i) v = pred[v];
        }
    }
    length = dist[t];
    goto cleanup;
nomem:
    PyErr_NoMemory();
cleanup:
    for (Py_ssize_t i = 0; i < touched->size; i++) {
        dist[touched->items[i]] = INFINITY;
        done[touched->items[i]] = 0;
    }
    if (nodes) {
        PyObject *path = PyList_New(hops + 1);
        for (Py_ssize_t i = 0; path && i <= hops; i++) {
            PyObject *node = PyLong_FromLongLong(nodes[i]);
            if (!node) {
                Py_CLEAR(path);
                break;
            }
            PyList_SET_ITEM(path, i, node);
        }
        free(nodes);
        if (path) result = Py_BuildValue("(Nd)", path, length);
    }
    return result;
}

static int64_t node_arg(PyObject *seq, Py_ssize_t i, Py_ssize_t n, const char *name)
{
    PyObject *item = PySequence_Fast_GET_ITEM(seq, i);
    long long v = PyLong_AsLongLong(item);
    if (v == -1 && PyErr_Occurred()) return -1;
    if (v < 0 || v >= n) {
        PyErr_Format(PyExc_ValueError, "%s[%zd] = %lld is not a node of the graph (0 to %zd)",
                     name, i, v, n - 1);
        return -1;
    }
    return (int64_t)v;
}

PyDoc_STRVAR(paths_doc,
"paths(indptr, indices, weights, dist, pred, done, sources, targets, blocked=-1, anchors=None,\n"
"      shifts=None)\n"
"--\n\n"
"Shortest path (source first) and length for each (sources[k], targets[k]) pair of a CSR\n"
"graph (indptr int64, indices int32, weights float64), or None where no path joins them.\n"
"dist (float64, all +inf), pred (int32) and done (uint8, all 0) are scratch arrays of at\n"
"least the node count, given back as they came. blocked: a node never passed through.\n"
"anchors: float64 distances from k anchors (k x n, row-major) for the A* bound. shifts: a\n"
"number added to every node of pair k's path (the caller's own numbering).");

static PyObject *paths(PyObject *self, PyObject *args, PyObject *kwargs)
{
    static char *names[] = {"indptr", "indices", "weights", "dist", "pred", "done", "sources",
                            "targets", "blocked", "anchors", "shifts", NULL};
    PyObject *o_indptr, *o_indices, *o_weights, *o_dist, *o_pred, *o_done, *o_src, *o_dst;
    PyObject *o_anchors = Py_None, *o_shifts = Py_None;
    long long blocked = -1;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "OOOOOOOO|LOO", names, &o_indptr,
                                     &o_indices, &o_weights, &o_dist, &o_pred, &o_done, &o_src,
                                     &o_dst, &blocked, &o_anchors, &o_shifts))
        return NULL;
    Py_buffer b[7];
    int held = 0;
    PyObject *src = NULL, *dst = NULL, *shifts = NULL, *out = NULL;
    Heap heap = {NULL, 0, 0};
    Touched touched = {NULL, 0, 0};
    if (get_buffer(o_indptr, &b[0], 'q', 0, "indptr") < 0) goto end;
    held++;
    if (get_buffer(o_indices, &b[1], 'i', 0, "indices") < 0) goto end;
    held++;
    if (get_buffer(o_weights, &b[2], 'd', 0, "weights") < 0) goto end;
    held++;
    if (get_buffer(o_dist, &b[3], 'd', 1, "dist") < 0) goto end;
    held++;
    if (get_buffer(o_pred, &b[4], 'i', 1, "pred") < 0) goto end;
    held++;
    if (get_buffer(o_done, &b[5], 'B', 1, "done") < 0) goto end;
    held++;
    Py_ssize_t n = b[0].len / 8 - 1;
    Py_ssize_t arcs = b[1].len / 4;
    if (n < 0 || b[2].len / 8 != arcs) {
        PyErr_Format(PyExc_ValueError, "indices (%zd arcs) and weights (%zd) differ, or indptr "
                     "is empty", arcs, b[2].len / 8);
        goto end;
    }
    if (b[3].len / 8 < n || b[4].len / 4 < n || b[5].len < n) {
        PyErr_Format(PyExc_ValueError, "scratch arrays shorter than the graph's %zd nodes", n);
        goto end;
    }
    const double *anchors = NULL;
    Py_ssize_t k = 0;
    if (o_anchors != Py_None) {
        if (get_buffer(o_anchors, &b[6], 'd', 0, "anchors") < 0) goto end;
        held++;
        Py_ssize_t cells = b[6].len / 8;
        if (n == 0 || cells % n) {
            PyErr_Format(PyExc_ValueError, "anchors: %zd distances is not a whole number of "
                         "rows of %zd nodes", cells, n);
            goto end;
        }
        k = cells / n;
        anchors = b[6].buf;
    }
    src = PySequence_Fast(o_src, "sources must be a sequence of node numbers");
    if (!src) goto end;
    dst = PySequence_Fast(o_dst, "targets must be a sequence of node numbers");
    if (!dst) goto end;
    Py_ssize_t pairs = PySequence_Fast_GET_SIZE(src);
    if (PySequence_Fast_GET_SIZE(dst) != pairs) {
        PyErr_Format(PyExc_ValueError, "%zd sources but %zd targets", pairs,
                     PySequence_Fast_GET_SIZE(dst));
        goto end;
    }
    if (o_shifts != Py_None) {
        shifts = PySequence_Fast(o_shifts, "shifts must be a sequence of integers");
        if (!shifts) goto end;
        if (PySequence_Fast_GET_SIZE(shifts) != pairs) {
            PyErr_Format(PyExc_ValueError, "%zd pairs but %zd shifts", pairs,
                         PySequence_Fast_GET_SIZE(shifts));
            goto end;
        }
    }
    double *dist = b[3].buf;
    uint8_t *done = b[5].buf;
    out = PyList_New(pairs);
    if (!out) goto end;
    for (Py_ssize_t i = 0; i < pairs; i++) {
        int64_t s = node_arg(src, i, n, "sources");
        if (s < 0) goto fail;
        int64_t t = node_arg(dst, i, n, "targets");
        if (t < 0) goto fail;
        if (dist[s] != INFINITY || dist[t] != INFINITY || done[s] || done[t]) {
            PyErr_SetString(PyExc_ValueError, "dist must be all +inf and done all 0");
            goto fail;
        }
        long long shift = 0;
        if (shifts) {
            shift = PyLong_AsLongLong(PySequence_Fast_GET_ITEM(shifts, i));
            if (shift == -1 && PyErr_Occurred()) goto fail;
        }
        PyObject *found = search_one(b[0].buf, n, b[1].buf, b[2].buf, arcs, dist, b[4].buf,
                                     done, s, t, (int64_t)blocked, anchors, k, (int64_t)shift,
                                     &heap, &touched);
        if (!found) goto fail;
        PyList_SET_ITEM(out, i, found);
    }
    goto end;
fail:
    Py_CLEAR(out);
end:
    free(heap.items);
    free(touched.items);
    Py_XDECREF(src);
    Py_XDECREF(dst);
    Py_XDECREF(shifts);
    for (int i = 0; i < held; i++) PyBuffer_Release(&b[i]);
    return out;
}

/* The row of p (n x 3) nearest (x, y, z) among rows first to first + count - 1: the first of
 * equal squared distances, as numpy's argmin gives. */
static int64_t argmin_run(const double *p, int64_t first, int64_t count, double x, double y,
                          double z)
{
    double best = INFINITY;
    int64_t at = first;
    for (int64_t r = first; r < first + count; r++) {
        double dx = p[3 * r] - x, dy = p[3 * r + 1] - y, dz = p[3 * r + 2] - z;
        double d = dx * dx + dy * dy + dz * dz;
        if (d < best) {
            best = d;
            at = r;
        }
    }
    return at;
}

PyDoc_STRVAR(nearest_doc,
"nearest(positions, lo, counts, points)\n"
"--\n\n"
"For each k, the row of positions (float64, n x 3, row-major) nearest points[k] (float64,\n"
"k x 3) among rows lo[k] to lo[k] + counts[k] - 1: the first of equal squared distances,\n"
"as numpy's argmin gives.");

static PyObject *nearest(PyObject *self, PyObject *args)
{
    PyObject *o_pos, *o_lo, *o_counts, *o_points;
    if (!PyArg_ParseTuple(args, "OOOO", &o_pos, &o_lo, &o_counts, &o_points)) return NULL;
    Py_buffer pos, pts;
    PyObject *lo = NULL, *counts = NULL, *out = NULL;
    if (get_buffer(o_pos, &pos, 'd', 0, "positions") < 0) return NULL;
    if (get_buffer(o_points, &pts, 'd', 0, "points") < 0) {
        PyBuffer_Release(&pos);
        return NULL;
    }
    lo = PySequence_Fast(o_lo, "lo must be a sequence of row numbers");
    if (!lo) goto end;
    counts = PySequence_Fast(o_counts, "counts must be a sequence of row counts");
    if (!counts) goto end;
    Py_ssize_t rows = pos.len / 24, k = PySequence_Fast_GET_SIZE(lo);
    if (pos.len % 24 || PySequence_Fast_GET_SIZE(counts) != k || pts.len != 24 * k) {
        PyErr_Format(PyExc_ValueError, "positions must be n x 3, and lo, counts and points "
                     "(x 3) of one length: %zd, %zd and %zd", k,
                     PySequence_Fast_GET_SIZE(counts), pts.len / 24);
        goto end;
    }
    const double *p = pos.buf, *q = pts.buf;
    out = PyList_New(k);
    if (!out) goto end;
    for (Py_ssize_t i = 0; i < k; i++) {
        long long first = PyLong_AsLongLong(PySequence_Fast_GET_ITEM(lo, i));
        if (first == -1 && PyErr_Occurred()) goto fail;
        long long count = PyLong_AsLongLong(PySequence_Fast_GET_ITEM(counts, i));
        if (count == -1 && PyErr_Occurred()) goto fail;
        if (first < 0 || count < 1 || first + count > rows) {
            PyErr_Format(PyExc_ValueError, "rows %lld to %lld (k = %zd) are not rows of the "
                         "%zd positions", first, first + count - 1, i, rows);
            goto fail;
        }
        int64_t at = argmin_run(p, first, count, q[3 * i], q[3 * i + 1], q[3 * i + 2]);
        PyObject *row = PyLong_FromLongLong(at);
        if (!row) goto fail;
        PyList_SET_ITEM(out, i, row);
    }
    goto end;
fail:
    Py_CLEAR(out);
end:
    Py_XDECREF(lo);
    Py_XDECREF(counts);
    PyBuffer_Release(&pos);
    PyBuffer_Release(&pts);
    return out;
}

PyDoc_STRVAR(nearest_pose_doc,
"nearest_pose(positions, lo, hi, boxes, x, y, z)\n"
"--\n\n"
"The row of positions (float64, n x 3) nearest (x, y, z) among the boxes k in `boxes` (a\n"
"sequence of box numbers) of rows lo[k] to hi[k] - 1 (int64): its squared distance and row,\n"
"the lowest row of equal distances; (inf, -1) when the boxes hold no row.");

static PyObject *nearest_pose(PyObject *self, PyObject *args)
{
    PyObject *o_pos, *o_lo, *o_hi, *o_boxes;
    double x, y, z;
    if (!PyArg_ParseTuple(args, "OOOOddd", &o_pos, &o_lo, &o_hi, &o_boxes, &x, &y, &z))
        return NULL;
    Py_buffer b[3];
    int held = 0;
    PyObject *boxes = NULL, *out = NULL;
    if (get_buffer(o_pos, &b[0], 'd', 0, "positions") < 0) goto end;
    held++;
    if (get_buffer(o_lo, &b[1], 'q', 0, "lo") < 0) goto end;
    held++;
    if (get_buffer(o_hi, &b[2], 'q', 0, "hi") < 0) goto end;
    held++;
    boxes = PySequence_Fast(o_boxes, "boxes must be a sequence of box numbers");
    if (!boxes) goto end;
    Py_ssize_t rows = b[0].len / 24, count = b[1].len / 8;
    if (b[0].len % 24 || b[2].len != b[1].len) {
        PyErr_SetString(PyExc_ValueError, "positions must be n x 3, lo and hi of one length");
        goto end;
    }
    const double *p = b[0].buf;
    const int64_t *lo = b[1].buf, *hi = b[2].buf;
    double best = INFINITY;
    long long at = -1;
    for (Py_ssize_t i = 0; i < PySequence_Fast_GET_SIZE(boxes); i++) {
        long long k = PyLong_AsLongLong(PySequence_Fast_GET_ITEM(boxes, i));
        if (k == -1 && PyErr_Occurred()) goto end;
        if (k < 0 || k >= count) {
            PyErr_Format(PyExc_ValueError, "boxes[%zd] = %lld is not a box (0 to %zd)", i, k,
                         count - 1);
            goto end;
        }
        if (lo[k] < 0 || hi[k] < lo[k] || hi[k] > rows) {
            PyErr_Format(PyExc_ValueError, "box %lld holds rows %lld to %lld of %zd positions",
                         k, (long long)lo[k], (long long)hi[k] - 1, rows);
            goto end;
        }
        for (int64_t r = lo[k]; r < hi[k]; r++) {
            double dx = p[3 * r] - x, dy = p[3 * r + 1] - y, dz = p[3 * r + 2] - z;
            double d = dx * dx + dy * dy + dz * dz;
            if (d < best || (d == best && r < at)) {
                best = d;
                at = r;
            }
        }
    }
    out = Py_BuildValue("(dL)", best, at);
end:
    Py_XDECREF(boxes);
    for (int i = 0; i < held; i++) PyBuffer_Release(&b[i]);
    return out;
}

PyDoc_STRVAR(handovers_doc,
"handovers(positions, exit_lo, exit_counts, points, entry_lo, entry_counts)\n"
"--\n\n"
"For each k, the row e of positions (float64, n x 3) nearest points[k] among rows\n"
"exit_lo[k] to exit_lo[k] + exit_counts[k] - 1, and the row nearest positions[e] among rows\n"
"entry_lo[k] onwards: a list of (e, entry) pairs, the first of equal distances each time.");

static PyObject *handovers(PyObject *self, PyObject *args)
{
    PyObject *o_pos, *o_points, *seqs[4], *fast[4] = {NULL, NULL, NULL, NULL}, *out = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOO", &o_pos, &seqs[0], &seqs[1], &o_points, &seqs[2],
                          &seqs[3]))
        return NULL;
    Py_buffer pos, pts;
    if (get_buffer(o_pos, &pos, 'd', 0, "positions") < 0) return NULL;
    if (get_buffer(o_points, &pts, 'd', 0, "points") < 0) {
        PyBuffer_Release(&pos);
        return NULL;
    }
    static const char *names[] = {"exit_lo", "exit_counts", "entry_lo", "entry_counts"};
    for (int j = 0; j < 4; j++) {
        fast[j] = PySequence_Fast(seqs[j], "runs must be sequences of integers");
        if (!fast[j]) goto end;
    }
    Py_ssize_t rows = pos.len / 24, k = PySequence_Fast_GET_SIZE(fast[0]);
    for (int j = 1; j < 4; j++) {
        if (PySequence_Fast_GET_SIZE(fast[j]) != k) {
            PyErr_Format(PyExc_ValueError, "%s has %zd entries, exit_lo %zd", names[j],
                         PySequence_Fast_GET_SIZE(fast[j]), k);
            goto end;
        }
    }
    if (pos.len % 24 || pts.len != 24 * k) {
        PyErr_Format(PyExc_ValueError, "positions must be n x 3 and points %zd x 3", k);
        goto end;
    }
    const double *p = pos.buf, *q = pts.buf;
    out = PyList_New(k);
    if (!out) goto end;
    for (Py_ssize_t i = 0; i < k; i++) {
        long long v[4];
        for (int j = 0; j < 4; j++) {
            v[j] = PyLong_AsLongLong(PySequence_Fast_GET_ITEM(fast[j], i));
            if (v[j] == -1 && PyErr_Occurred()) goto fail;
        }
        for (int j = 0; j < 4; j += 2) {
            if (v[j] < 0 || v[j + 1] < 1 || v[j] + v[j + 1] > rows) {
                PyErr_Format(PyExc_ValueError, "%s[%zd]: rows %lld to %lld are not rows of the "
                             "%zd positions", names[j], i, v[j], v[j] + v[j + 1] - 1, rows);
                goto fail;
            }
        }
        int64_t e = argmin_run(p, v[0], v[1], q[3 * i], q[3 * i + 1], q[3 * i + 2]);
        int64_t m = argmin_run(p, v[2], v[3], p[3 * e], p[3 * e + 1], p[3 * e + 2]);
        PyObject *pair = Py_BuildValue("(LL)", (long long)e, (long long)m);
        if (!pair) goto fail;
        PyList_SET_ITEM(out, i, pair);
    }
    goto end;
fail:
    Py_CLEAR(out);
end:
    for (int j = 0; j < 4; j++) Py_XDECREF(fast[j]);
    PyBuffer_Release(&pos);
    PyBuffer_Release(&pts);
    return out;
}

static PyMethodDef methods[] = {
    {"handovers", handovers, METH_VARARGS, handovers_doc},
    {"nearest_pose", nearest_pose, METH_VARARGS, nearest_pose_doc},
    {"paths", (PyCFunction)(void (*)(void))paths, METH_VARARGS | METH_KEYWORDS, paths_doc},
    {"nearest", nearest, METH_VARARGS, nearest_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_csearch",
    "Shortest paths for many pairs on one CSR graph, in C (see planner/_csearch.c).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__csearch(void) { return PyModule_Create(&module); }
