/*
 * care_ext.c -- CPython extension: the per-call fast path of
 * flmgen.control.riccati.CareSolver.solve (built on first use by flmgen.model.cbuild, with
 * -DCARE_NMAX=<riccati.NMAX>, against the running interpreter's and NumPy's
 * headers).
 *
 * It embeds a private copy of care.c (CARE_API static, CARE_MINIMAL) and
 * operates on the caller's care_workspace (same care.h, same CARE_NMAX, same
 * compiler as the ctypes library, hence the same layout).
 *
 * solve(ws_address, A, B, Q, R, P0, want_info) accepts ONLY operands that are
 * already exactly right -- float64, C-contiguous, aligned, native byte order
 * arrays of valid shapes (R may also be a Python float or int when m == 1, P0
 * may be None) -- and passes their memory to care_solve without a copy.  For
 * anything else it returns NotImplemented, and the caller validates and
 * converts in Python (flmgen.control.riccati._check_shapes, the one place where shapes
 * are validated) and calls again.  Values (finiteness, symmetry, definiteness)
 * are checked by care_solve itself.
 *
 * Returns (status, P or None, info tuple or None); P is a new (n, n) array,
 * written only when the status is CARE_OK or CARE_INACCURATE.
 *
 * Private: the workspace address is trusted (flmgen.control.riccati owns it).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>

#define CARE_API static
#define CARE_MINIMAL
#include "care.c"

/* a float64, C-contiguous, aligned, native-order ndarray, else NULL */
static PyArrayObject *exact_array(PyObject *o)
{
    PyArrayObject *a;
    if (!PyArray_Check(o))
        return NULL;
    a = (PyArrayObject *)o;
    if (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_ISCARRAY_RO(a))
        return NULL;
    return a;
}

static int square(PyArrayObject *a, npy_intp n)
{
    return a && PyArray_NDIM(a) == 2 && PyArray_DIM(a, 0) == n && PyArray_DIM(a, 1) == n;
}

static PyObject *care_ext_solve(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    PyArrayObject *A, *B, *Q, *R = NULL, *P0 = NULL, *Pout;
    void *wsp;
    npy_intp n, m, dims[2];
    double rscalar = 0.0;
    const double *rp;
    care_info info;
    int st;
    (void)self;
    if (nargs != 7) {
        PyErr_SetString(PyExc_TypeError, "solve() takes 7 arguments");
        return NULL;
    }
    wsp = PyLong_AsVoidPtr(args[0]);
    if (!wsp) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "null workspace");
        return NULL;
    }
    A = exact_array(args[1]);
    B = exact_array(args[2]);
    Q = exact_array(args[3]);
    if (!A || !B || !Q || PyArray_NDIM(A) != 2)
        Py_RETURN_NOTIMPLEMENTED;
    n = PyArray_DIM(A, 0);
    if (n < 1 || n > CARE_NMAX || !square(A, n) || !square(Q, n))
        Py_RETURN_NOTIMPLEMENTED;
    if (PyArray_NDIM(B) == 1 && PyArray_DIM(B, 0) == n)
        m = 1;
    else if (PyArray_NDIM(B) == 2 && PyArray_DIM(B, 0) == n)
        m = PyArray_DIM(B, 1);
    else
        Py_RETURN_NOTIMPLEMENTED;
    if (m < 1 || m > n)
        Py_RETURN_NOTIMPLEMENTED;
    if (m == 1 && (PyFloat_CheckExact(args[4]) || PyLong_CheckExact(args[4]))) {
        rscalar = PyFloat_AsDouble(args[4]);
        if (rscalar == -1.0 && PyErr_Occurred()) {
            PyErr_Clear(); /* e.g. an int too large for a double: let Python decide */
            Py_RETURN_NOTIMPLEMENTED;
        }
        rp = &rscalar;
    } else {
        R = exact_array(args[4]);
        if (!R)
            Py_RETURN_NOTIMPLEMENTED;
        if (!((m == 1 && PyArray_SIZE(R) == 1) || square(R, m)))
            Py_RETURN_NOTIMPLEMENTED;
        rp = (const double *)PyArray_DATA(R);
    }
    if (args[5] != Py_None) {
        P0 = exact_array(args[5]);
        if (!square(P0, n))
            Py_RETURN_NOTIMPLEMENTED;
    }
    dims[0] = dims[1] = n;
    Pout = (PyArrayObject *)PyArray_SimpleNew(2, dims, NPY_DOUBLE);
    if (!Pout)
        return NULL;
    {
        const double *a = (const double *)PyArray_DATA(A), *b = (const double *)PyArray_DATA(B);
        const double *q = (const double *)PyArray_DATA(Q);
        const double *p0 = P0 ? (const double *)PyArray_DATA(P0) : NULL;
        double *p = (double *)PyArray_DATA(Pout);
        if (n > 8) { /* long solves let other threads run (the caller holds the solver's lock) */
            Py_BEGIN_ALLOW_THREADS
            st = care_solve((int)n, (int)m, a, b, q, rp, p0, p, (care_workspace *)wsp, &info);
            Py_END_ALLOW_THREADS
        } else {
            st = care_solve((int)n, (int)m, a, b, q, rp, p0, p, (care_workspace *)wsp, &info);
        }
    }
    if (st != CARE_OK && st != CARE_INACCURATE) {
        Py_DECREF(Pout);
        Pout = NULL;
    }
    if (PyObject_IsTrue(args[6])) {
        return Py_BuildValue("(iN(iiiiiidd))", st, Pout ? (PyObject *)Pout : Py_NewRef(Py_None),
                             info.status, info.method, info.warm_status, info.iterations,
                             info.factorizations, info.sign_iterations, info.residual,
                             info.balanced_residual);
    }
    {
        PyObject *t = PyTuple_New(3), *code = PyLong_FromLong(st);
        if (!t || !code) {
            Py_XDECREF(t);
            Py_XDECREF(code);
            Py_XDECREF(Pout);
            return NULL;
        }
        PyTuple_SET_ITEM(t, 0, code);
        PyTuple_SET_ITEM(t, 1, Pout ? (PyObject *)Pout : Py_NewRef(Py_None));
        PyTuple_SET_ITEM(t, 2, Py_NewRef(Py_None));
        return t;
    }
}

static PyObject *care_ext_nmax(PyObject *self, PyObject *unused)
{
    (void)self;
    (void)unused;
    return PyLong_FromLong(CARE_NMAX);
}

static PyObject *care_ext_ws_bytes(PyObject *self, PyObject *unused)
{
    (void)self;
    (void)unused;
    return PyLong_FromSize_t(sizeof(care_workspace));
}

static PyMethodDef care_ext_methods[] = {
    {"solve", (PyCFunction)(void (*)(void))care_ext_solve, METH_FASTCALL,
     "solve(ws_address, A, B, Q, R, P0, want_info) -> (status, P, info) or NotImplemented"},
    {"nmax", care_ext_nmax, METH_NOARGS, "CARE_NMAX of this build"},
    {"workspace_bytes", care_ext_ws_bytes, METH_NOARGS, "sizeof(care_workspace)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef care_ext_module = {
    PyModuleDef_HEAD_INIT, "_care_ext", "Fast per-call path of flmgen.control.riccati (private).", -1,
    care_ext_methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__care_ext(void)
{
    import_array();
    return PyModule_Create(&care_ext_module);
}
