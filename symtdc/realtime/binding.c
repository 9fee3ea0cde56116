/* binding.c: a CPython extension around one controller's codegen C API.
 *
 * Compiled once per controller (symtdc/realtime/build.py) with rt_config.h, which
 * names the controller's C API (prefix P: P_state, P_params, P_step, ...) and the
 * module. The kernel and the API are compiled apart with codegen's own flags, so the
 * arithmetic is the object code of `symtdc codegen --target host`; this file only moves
 * pointers. One Core holds K controllers: K states and K gain vectors, in C.
 *
 * step(y, r, out=None): one controller (K == 1), y and r 1-D of NY and NR reals.
 * step_batch(Y, R, out=None): K controllers, Y (K, NY) and R (K, NR).
 * A C-contiguous array of the real type is read in place; anything else is converted.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>

#include "rt_config.h"

#if RT_IS_FLOAT
#define RT_NPY NPY_FLOAT32
#else
#define RT_NPY NPY_FLOAT64
#endif

/* exception classes, set from Python by set_errors() */
static PyObject* rt_input_error = NULL;
static PyObject* rt_step_error = NULL;

typedef struct {
  PyObject_HEAD
  Py_ssize_t K;
  int nan_on_error; /* batch: a failed row gets NaN torques instead of an exception */
  rt_state* st;
  rt_params* prm;
  int* codes; /* last return code of each row */
} Core;

static void core_dealloc(Core* self) {
  PyMem_Free(self->st);
  PyMem_Free(self->prm);
  PyMem_Free(self->codes);
  Py_TYPE(self)->tp_free((PyObject*)self);
}

static int core_init(Core* self, PyObject* args, PyObject* kwds) {
  Py_ssize_t K = 1, k;
  int nan_on_error = 0;
  static char* kwlist[] = {"K", "nan_on_error", NULL};
  if (!PyArg_ParseTupleAndKeywords(args, kwds, "|np", kwlist, &K, &nan_on_error)) return -1;
  if (K < 1) {
    PyErr_SetString(PyExc_ValueError, "K: expected at least one controller");
    return -1;
  }
  PyMem_Free(self->st);
  PyMem_Free(self->prm);
  PyMem_Free(self->codes);
  self->st = PyMem_Calloc((size_t)K, sizeof(rt_state));
  self->prm = PyMem_Calloc((size_t)K, sizeof(rt_params));
  self->codes = PyMem_Calloc((size_t)K, sizeof(int));
  if (!self->st || !self->prm || !self->codes) {
    PyErr_NoMemory();
    return -1;
  }
  self->K = K;
  self->nan_on_error = nan_on_error;
  for (k = 0; k < K; ++k) {
    rt_init(&self->st[k]);
    rt_params_default(&self->prm[k]);
  }
  return 0;
}

/* The data of `obj` as `n` contiguous reals in `rows` rows (rows == 0: 1-D), in place
 * when it already is such an array, else converted into *tmp (a new reference). */
static const rt_real* as_input(PyObject* obj, Py_ssize_t rows, Py_ssize_t cols,
                               const char* what, PyObject** tmp) {
  PyArrayObject* a;
  int ndim = rows ? 2 : 1;
  *tmp = NULL;
  if (PyArray_CheckExact(obj)) {
    a = (PyArrayObject*)obj;
    if (PyArray_TYPE(a) == RT_NPY && PyArray_IS_C_CONTIGUOUS(a) && PyArray_NDIM(a) == ndim &&
        PyArray_DIM(a, ndim - 1) == cols && (!rows || PyArray_DIM(a, 0) == rows)) {
      return (const rt_real*)PyArray_DATA(a);
    }
  }
  *tmp = PyArray_FROMANY(obj, RT_NPY, 0, 0, NPY_ARRAY_IN_ARRAY | NPY_ARRAY_FORCECAST);
  if (!*tmp) return NULL;
  a = (PyArrayObject*)*tmp;
  if (PyArray_NDIM(a) != ndim || PyArray_DIM(a, ndim - 1) != cols ||
      (rows && PyArray_DIM(a, 0) != rows)) {
    PyObject* shape = PyObject_GetAttrString(*tmp, "shape");
    if (rows) {
      PyErr_Format(rt_input_error, "%s: expected shape (%zd, %zd), got %R", what, rows, cols,
                   shape);
    } else {
      PyErr_Format(rt_input_error, "%s: expected shape (%zd,), got %R", what, cols, shape);
    }
    Py_XDECREF(shape);
    Py_CLEAR(*tmp);
    return NULL;
  }
  return (const rt_real*)PyArray_DATA(a);
}

/* The output array: `out` if given (checked, a new reference), else a new one. */
static PyArrayObject* as_output(PyObject* out, Py_ssize_t rows) {
  npy_intp dims[2];
  int ndim = rows ? 2 : 1;
  PyArrayObject* a;
  if (rows) {
    dims[0] = rows;
    dims[1] = RT_NTAU;
  } else {
    dims[0] = RT_NTAU;
  }
  if (out == NULL || out == Py_None) {
    return (PyArrayObject*)PyArray_SimpleNew(ndim, dims, RT_NPY);
  }
  if (!PyArray_Check(out)) {
    PyErr_SetString(rt_input_error, "out: expected a numpy array");
    return NULL;
  }
  a = (PyArrayObject*)out;
  if (PyArray_TYPE(a) != RT_NPY || !PyArray_IS_C_CONTIGUOUS(a) || !PyArray_ISWRITEABLE(a) ||
      PyArray_NDIM(a) != ndim || PyArray_DIM(a, ndim - 1) != RT_NTAU ||
      (rows && PyArray_DIM(a, 0) != rows)) {
    PyErr_Format(rt_input_error,
                 "out: expected a writable C-contiguous %s array of shape %s(%d,)",
                 RT_IS_FLOAT ? "float32" : "float64", rows ? "(K, NTAU) = " : "", RT_NTAU);
    return NULL;
  }
  Py_INCREF(out);
  return a;
}

static int parse_args(PyObject* const* args, Py_ssize_t nargs, PyObject* kwnames,
                      PyObject** y, PyObject** r, PyObject** out, const char* name) {
  Py_ssize_t nkw = kwnames ? PyTuple_GET_SIZE(kwnames) : 0;
  *out = NULL;
  if (nargs == 2 && nkw == 0) {
    *y = args[0];
    *r = args[1];
    return 0;
  }
  if (nargs == 3 && nkw == 0) {
    *y = args[0];
    *r = args[1];
    *out = args[2];
    return 0;
  }
  if (nargs == 2 && nkw == 1 &&
      PyUnicode_CompareWithASCIIString(PyTuple_GET_ITEM(kwnames, 0), "out") == 0) {
    *y = args[0];
    *r = args[1];
    *out = args[2];
    return 0;
  }
  PyErr_Format(PyExc_TypeError, "%s(y, r, out=None): two arrays and an optional out", name);
  return -1;
}

static PyObject* step_error(int code, Py_ssize_t row) {
  PyObject* exc = PyObject_CallFunction(rt_step_error, "in", code, row);
  if (exc) {
    PyErr_SetObject(rt_step_error, exc);
    Py_DECREF(exc);
  }
  return NULL;
}

static PyObject* core_step(Core* self, PyObject* const* args, Py_ssize_t nargs,
                           PyObject* kwnames) {
  PyObject *y, *r, *out, *ty, *tr;
  const rt_real *yd, *rd;
  PyArrayObject* o;
  int code;
  if (parse_args(args, nargs, kwnames, &y, &r, &out, "step") < 0) return NULL;
  if (self->K != 1) {
    PyErr_SetString(PyExc_TypeError, "step: this holds a batch; use step_batch(Y, R)");
    return NULL;
  }
  yd = as_input(y, 0, RT_NY, "y", &ty);
  if (!yd) return NULL;
  rd = as_input(r, 0, RT_NR, "r", &tr);
  if (!rd) {
    Py_XDECREF(ty);
    return NULL;
  }
  o = as_output(out, 0);
  if (o) {
    code = rt_step(&self->st[0], &self->prm[0], (const rt_meas*)yd, (const rt_ref*)rd,
                   (rt_out*)PyArray_DATA(o));
    self->codes[0] = code;
    if (code != 0) {
      Py_CLEAR(o);
      step_error(code, -1);
    }
  }
  Py_XDECREF(ty);
  Py_XDECREF(tr);
  return (PyObject*)o;
}

static PyObject* core_step_batch(Core* self, PyObject* const* args, Py_ssize_t nargs,
                                 PyObject* kwnames) {
  PyObject *y, *r, *out, *ty, *tr;
  const rt_real *yd, *rd;
  PyArrayObject* o;
  rt_real* tau;
  Py_ssize_t k, bad = -1;
  int i, code, bad_code = 0;
  if (parse_args(args, nargs, kwnames, &y, &r, &out, "step_batch") < 0) return NULL;
  yd = as_input(y, self->K, RT_NY, "Y", &ty);
  if (!yd) return NULL;
  rd = as_input(r, self->K, RT_NR, "R", &tr);
  if (!rd) {
    Py_XDECREF(ty);
    return NULL;
  }
  o = as_output(out, self->K);
  if (o) {
    tau = (rt_real*)PyArray_DATA(o);
    for (k = 0; k < self->K; ++k) {
      code = rt_step(&self->st[k], &self->prm[k], (const rt_meas*)(yd + k * RT_NY),
                     (const rt_ref*)(rd + k * RT_NR), (rt_out*)(tau + k * RT_NTAU));
      self->codes[k] = code;
      if (code != 0) {
        for (i = 0; i < RT_NTAU; ++i) tau[k * RT_NTAU + i] = (rt_real)Py_NAN;
        if (bad < 0) {
          bad = k;
          bad_code = code;
        }
      }
    }
    if (bad >= 0 && !self->nan_on_error) {
      Py_CLEAR(o);
      step_error(bad_code, bad);
    }
  }
  Py_XDECREF(ty);
  Py_XDECREF(tr);
  return (PyObject*)o;
}

static PyObject* core_reset(Core* self, PyObject* Py_UNUSED(ignored)) {
  Py_ssize_t k;
  for (k = 0; k < self->K; ++k) {
    rt_init(&self->st[k]);
    self->codes[k] = 0;
  }
  Py_RETURN_NONE;
}

/* copy K rows of n reals between the C structs (stride bytes apart) and a (K, n) array */
static PyObject* get_rows(Core* self, const char* base, size_t stride, Py_ssize_t n) {
  npy_intp dims[2] = {self->K, n};
  PyArrayObject* a = (PyArrayObject*)PyArray_SimpleNew(2, dims, RT_NPY);
  Py_ssize_t k;
  if (!a) return NULL;
  for (k = 0; k < self->K; ++k) {
    memcpy((rt_real*)PyArray_DATA(a) + k * n, base + (size_t)k * stride,
           (size_t)n * sizeof(rt_real));
  }
  return (PyObject*)a;
}

static int set_rows(Core* self, PyObject* value, char* base, size_t stride, Py_ssize_t n,
                    const char* what) {
  PyObject* tmp;
  const rt_real* d = as_input(value, self->K, n, what, &tmp);
  Py_ssize_t k;
  if (!d) return -1;
  for (k = 0; k < self->K; ++k) {
    memcpy(base + (size_t)k * stride, d + k * n, (size_t)n * sizeof(rt_real));
  }
  Py_XDECREF(tmp);
  return 0;
}

static PyObject* core_get_state(Core* self, PyObject* Py_UNUSED(ignored)) {
  return get_rows(self, (const char*)self->st[0].z.flat, sizeof(rt_state), RT_NZ);
}

static PyObject* core_set_state(Core* self, PyObject* value) {
  if (set_rows(self, value, (char*)self->st[0].z.flat, sizeof(rt_state), RT_NZ, "state") < 0)
    return NULL;
  Py_RETURN_NONE;
}

static PyObject* core_get_params(Core* self, PyObject* Py_UNUSED(ignored)) {
  return get_rows(self, (const char*)self->prm[0].flat, sizeof(rt_params), RT_NP);
}

static PyObject* core_set_params(Core* self, PyObject* value) {
  if (set_rows(self, value, (char*)self->prm[0].flat, sizeof(rt_params), RT_NP, "p") < 0)
    return NULL;
  Py_RETURN_NONE;
}

static PyObject* core_get_codes(Core* self, PyObject* Py_UNUSED(ignored)) {
  npy_intp dims[1] = {self->K};
  PyArrayObject* a = (PyArrayObject*)PyArray_SimpleNew(1, dims, NPY_INT32);
  Py_ssize_t k;
  if (!a) return NULL;
  for (k = 0; k < self->K; ++k) ((npy_int32*)PyArray_DATA(a))[k] = self->codes[k];
  return (PyObject*)a;
}

static PyMethodDef core_methods[] = {
    {"step", (PyCFunction)(void (*)(void))core_step, METH_FASTCALL | METH_KEYWORDS,
     "step(y, r, out=None) -> tau"},
    {"step_batch", (PyCFunction)(void (*)(void))core_step_batch, METH_FASTCALL | METH_KEYWORDS,
     "step_batch(Y, R, out=None) -> tau (K, NTAU)"},
    {"reset", (PyCFunction)core_reset, METH_NOARGS, "every state to z0"},
    {"get_state", (PyCFunction)core_get_state, METH_NOARGS, "states (K, NZ)"},
    {"set_state", (PyCFunction)core_set_state, METH_O, "set the states (K, NZ)"},
    {"get_params", (PyCFunction)core_get_params, METH_NOARGS, "gains (K, NP)"},
    {"set_params", (PyCFunction)core_set_params, METH_O, "set the gains (K, NP)"},
    {"get_codes", (PyCFunction)core_get_codes, METH_NOARGS, "last return codes (K,)"},
    {NULL, NULL, 0, NULL}};

static PyTypeObject CoreType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = RT_MODULE_NAME ".Core",
    .tp_basicsize = sizeof(Core),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)core_init,
    .tp_dealloc = (destructor)core_dealloc,
    .tp_methods = core_methods,
};

static PyObject* set_errors(PyObject* Py_UNUSED(module), PyObject* args) {
  PyObject *input, *step;
  if (!PyArg_ParseTuple(args, "OO", &input, &step)) return NULL;
  Py_XSETREF(rt_input_error, Py_NewRef(input));
  Py_XSETREF(rt_step_error, Py_NewRef(step));
  Py_RETURN_NONE;
}

static PyObject* sizes(PyObject* Py_UNUSED(module), PyObject* Py_UNUSED(ignored)) {
  return Py_BuildValue("{s:i,s:i,s:i,s:i,s:i,s:i}", "z", RT_NZ, "p", RT_NP, "y", RT_NY, "r",
                       RT_NR, "tau", RT_NTAU, "float", RT_IS_FLOAT);
}

static PyMethodDef module_methods[] = {
    {"set_errors", set_errors, METH_VARARGS, "set_errors(input_error, step_error)"},
    {"sizes", sizes, METH_NOARGS, "the layout sizes the C was built with"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, RT_MODULE_NAME, NULL, -1, module_methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC RT_INIT(void) {
  PyObject* m;
  import_array();
  if (PyType_Ready(&CoreType) < 0) return NULL;
  m = PyModule_Create(&module_def);
  if (!m) return NULL;
  Py_INCREF(&CoreType);
  if (PyModule_AddObject(m, "Core", (PyObject*)&CoreType) < 0) {
    Py_DECREF(&CoreType);
    Py_DECREF(m);
    return NULL;
  }
  rt_input_error = Py_NewRef(PyExc_ValueError);
  rt_step_error = Py_NewRef(PyExc_ArithmeticError);
  return m;
}
