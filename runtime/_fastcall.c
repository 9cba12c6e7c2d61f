/* hybridgen.runtime fast call path (see runtime/fastcall.py): one generated function's
 * single call, keyword arguments to output dict, without ctypes and numpy's Python layer.
 *
 * Caller(eval, in, out, work, inputs, outputs, owner) wraps the typed entry point
 * int eval(const in*, out*, work*) and the buffers laid out as its _in/_out structs;
 * inputs/outputs are tuples of (name, shape, offset in doubles). caller(dict) then
 *   - returns None if the dict is not exactly a set of float64 numpy arrays of the manifest's
 *     shapes (the Python path then validates and raises the error that names the input),
 *   - copies them into the _in struct (column-major, any strides), calls eval,
 *   - returns the status (an int < 0) on error, else {name: new column-major array}.
 * owner is kept alive as long as the caller (it owns the buffers and the library).
 * Hand-written because ctypes and numpy's Python API cost 0.1-0.3 us per step, about 3 us a
 * call (docs/performance.md). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>

#include <string.h>

typedef int (*eval_fn)(const void*, void*, void*);

typedef struct {
  PyObject* name;
  int ndim;
  npy_intp dims[2];
  Py_ssize_t offset, size;
} Port;

typedef struct {
  PyObject_HEAD
  eval_fn eval;
  double* in;
  double* out;
  void* work;
  Py_ssize_t n_in, n_out;
  Port* ports; /* n_in inputs, then n_out outputs */
  PyObject* owner;
} Caller;

static void Caller_dealloc(Caller* self) {
  Py_ssize_t k;
  if (self->ports)
    for (k = 0; k < self->n_in + self->n_out; ++k) Py_XDECREF(self->ports[k].name);
  PyMem_Free(self->ports);
  Py_XDECREF(self->owner);
  Py_TYPE(self)->tp_free((PyObject*)self);
}

/* Copy one input array into the _in struct; 0 if it does not match the port. */
static int copy_in(const Port* p, PyObject* value, double* dst) {
  PyArrayObject* a;
  const char* data;
  const npy_intp* strides;
  npy_intp i, j;
  if (!PyArray_CheckExact(value)) return 0;
  a = (PyArrayObject*)value;
  if (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_ISNOTSWAPPED(a) || PyArray_NDIM(a) != p->ndim)
    return 0;
  for (i = 0; i < p->ndim; ++i)
    if (PyArray_DIMS(a)[i] != p->dims[i]) return 0;
  data = PyArray_BYTES(a);
  strides = PyArray_STRIDES(a);
  if (p->ndim == 1) {
    for (i = 0; i < p->dims[0]; ++i) memcpy(&dst[i], data + i * strides[0], sizeof(double));
  } else {
    for (j = 0; j < p->dims[1]; ++j)
      for (i = 0; i < p->dims[0]; ++i)
        memcpy(&dst[i + p->dims[0] * j], data + i * strides[0] + j * strides[1], sizeof(double));
  }
  return 1;
}

static PyObject* Caller_call(Caller* self, PyObject* args, PyObject* kwargs) {
  PyObject *inputs, *result;
  Py_ssize_t k;
  int status;
  if (kwargs || PyTuple_GET_SIZE(args) != 1 || !PyDict_Check(PyTuple_GET_ITEM(args, 0))) {
    PyErr_SetString(PyExc_TypeError, "Caller takes one dict");
    return NULL;
  }
  inputs = PyTuple_GET_ITEM(args, 0);
  if (PyDict_GET_SIZE(inputs) != self->n_in) Py_RETURN_NONE;
  for (k = 0; k < self->n_in; ++k) {
    const Port* p = &self->ports[k];
    PyObject* value = PyDict_GetItemWithError(inputs, p->name);
    if (!value) {
      if (PyErr_Occurred()) return NULL;
      Py_RETURN_NONE;
    }
    if (!copy_in(p, value, self->in + p->offset)) Py_RETURN_NONE;
  }
  status = self->eval(self->in, self->out, self->work);
  if (status < 0) return PyLong_FromLong(status);
  result = PyDict_New();
  if (!result) return NULL;
  for (k = self->n_in; k < self->n_in + self->n_out; ++k) {
    const Port* p = &self->ports[k];
    PyObject* array = PyArray_New(&PyArray_Type, p->ndim, (npy_intp*)p->dims, NPY_DOUBLE, NULL,
                                  NULL, 0, NPY_ARRAY_F_CONTIGUOUS, NULL);
    if (!array) { Py_DECREF(result); return NULL; }
    memcpy(PyArray_DATA((PyArrayObject*)array), self->out + p->offset,
           (size_t)p->size * sizeof(double));
    if (PyDict_SetItem(result, p->name, array) < 0) {
      Py_DECREF(array);
      Py_DECREF(result);
      return NULL;
    }
    Py_DECREF(array);
  }
  return result;
}

/* Parse a tuple of (name, shape, offset) into ports; 0 on error (exception set). */
static int parse_ports(PyObject* specs, Port* ports) {
  Py_ssize_t k, n = PyTuple_GET_SIZE(specs);
  for (k = 0; k < n; ++k) {
    PyObject *name, *shape;
    Py_ssize_t offset, d;
    Port* p = &ports[k];
    if (!PyArg_ParseTuple(PyTuple_GET_ITEM(specs, k), "UO!n", &name, &PyTuple_Type, &shape,
                          &offset))
      return 0;
    p->ndim = (int)PyTuple_GET_SIZE(shape);
    if (p->ndim < 1 || p->ndim > 2) {
      PyErr_SetString(PyExc_ValueError, "ports are vectors or matrices");
      return 0;
    }
    p->size = 1;
    for (d = 0; d < p->ndim; ++d) {
      p->dims[d] = PyLong_AsSsize_t(PyTuple_GET_ITEM(shape, d));
      if (p->dims[d] < 0) return 0;
      p->size *= p->dims[d];
    }
    p->offset = offset;
    Py_INCREF(name);
    PyUnicode_InternInPlace(&name);
    p->name = name;
  }
  return 1;
}

static PyObject* Caller_new(PyTypeObject* type, PyObject* args, PyObject* kwargs) {
  unsigned long long eval, in, out, work;
  PyObject *inputs, *outputs, *owner;
  Caller* self;
  (void)kwargs;
  if (!PyArg_ParseTuple(args, "KKKKO!O!O", &eval, &in, &out, &work, &PyTuple_Type, &inputs,
                        &PyTuple_Type, &outputs, &owner))
    return NULL;
  self = (Caller*)type->tp_alloc(type, 0);
  if (!self) return NULL;
  self->eval = (eval_fn)(uintptr_t)eval;
  self->in = (double*)(uintptr_t)in;
  self->out = (double*)(uintptr_t)out;
  self->work = (void*)(uintptr_t)work;
  self->n_in = PyTuple_GET_SIZE(inputs);
  self->n_out = PyTuple_GET_SIZE(outputs);
  self->ports = (Port*)PyMem_Calloc((size_t)(self->n_in + self->n_out), sizeof(Port));
  Py_INCREF(owner);
  self->owner = owner;
  if (!self->ports) { Py_DECREF(self); return PyErr_NoMemory(); }
  if (!parse_ports(inputs, self->ports) || !parse_ports(outputs, self->ports + self->n_in)) {
    Py_DECREF(self);
    return NULL;
  }
  return (PyObject*)self;
}

static PyTypeObject CallerType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "hybridgen_fastcall.Caller",
    .tp_basicsize = sizeof(Caller),
    .tp_dealloc = (destructor)Caller_dealloc,
    .tp_call = (ternaryfunc)Caller_call,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Caller(eval, in, out, work, inputs, outputs, owner): see the module source",
    .tp_new = Caller_new,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "hybridgen_fastcall", "hybridgen's fast single-call path", -1,
    NULL, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit_hybridgen_fastcall(void) {
  PyObject* m;
  import_array();
  if (PyType_Ready(&CallerType) < 0) return NULL;
  m = PyModule_Create(&module);
  if (!m) return NULL;
  Py_INCREF(&CallerType);
  if (PyModule_AddObject(m, "Caller", (PyObject*)&CallerType) < 0) {
    Py_DECREF(&CallerType);
    Py_DECREF(m);
    return NULL;
  }
  return m;
}
