/* hybridgen.runtime fast call path (see runtime/fastcall.py): the base class of
 * GeneratedFunction, whose tp_call turns keyword arguments into the output dict without
 * ctypes and numpy's Python layer.
 *
 * FastCall._bind_fast(eval, in, out, work, inputs, outputs) stores the typed entry point
 * int eval(const in*, out*, work*), the buffers laid out as its _in/_out structs (owned by
 * the Python object) and the ports as tuples of (name, shape, offset in doubles). A call
 * fn(**inputs) then
 *   - copies exactly the manifest's float64 numpy arrays into the _in struct (column-major,
 *     any strides), calls eval and returns {name: new column-major array} for a status >= 0
 *     (0 OK, positive: degraded, the outputs kept), or
 *   - for anything else (positional arguments, other types, shapes or names, a negative
 *     status) calls fn._call(**inputs), the Python path, which validates, evaluates again
 *     and raises the error that names the input.
 * Either way fn.last_status (a slot of this type, get/set from Python) holds the status eval
 * returned last.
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
  Port* ports; /* n_in inputs, then n_out outputs; NULL until _bind_fast */
  int last_status; /* what eval returned last (also set by the Python path) */
} FastCall;

static void FastCall_dealloc(FastCall* self) {
  Py_ssize_t k;
  if (self->ports)
    for (k = 0; k < self->n_in + self->n_out; ++k) Py_XDECREF(self->ports[k].name);
  PyMem_Free(self->ports);
  Py_TYPE(self)->tp_free((PyObject*)self);
}

/* Copy one input array into the _in struct; 0 if it does not match the port. */
static int copy_in(const Port* p, PyObject* value, double* dst) {
  PyArrayObject* a;
  const char* data;
  npy_intp i, j;
  if (!PyArray_CheckExact(value)) return 0;
  a = (PyArrayObject*)value;
  if (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_ISNOTSWAPPED(a) || PyArray_NDIM(a) != p->ndim)
    return 0;
  for (i = 0; i < p->ndim; ++i)
    if (PyArray_DIMS(a)[i] != p->dims[i]) return 0;
  data = PyArray_BYTES(a);
  if (PyArray_IS_F_CONTIGUOUS(a)) { /* vectors, column-major matrices: the _in layout */
    memcpy(dst, data, (size_t)p->size * sizeof(double));
  } else { /* any strides, numpy's default row-major included */
    const npy_intp* strides = PyArray_STRIDES(a);
    npy_intp cols = p->ndim == 2 ? p->dims[1] : 1, col_stride = p->ndim == 2 ? strides[1] : 0;
    for (j = 0; j < cols; ++j)
      for (i = 0; i < p->dims[0]; ++i)
        memcpy(&dst[i + p->dims[0] * j], data + i * strides[0] + j * col_stride, sizeof(double));
  }
  return 1;
}

/* The output dict, or NULL with no exception set where the Python path must take over. */
static PyObject* fast_call(FastCall* self, PyObject* args, PyObject* kwargs) {
  PyObject* result;
  Py_ssize_t k;
  if (!self->ports || PyTuple_GET_SIZE(args) != 0 || !kwargs ||
      PyDict_GET_SIZE(kwargs) != self->n_in)
    return NULL;
  for (k = 0; k < self->n_in; ++k) {
    const Port* p = &self->ports[k];
    PyObject* value = PyDict_GetItemWithError(kwargs, p->name);
    if (!value || !copy_in(p, value, self->in + p->offset)) return NULL;
  }
  self->last_status = self->eval(self->in, self->out, self->work);
  if (self->last_status < 0) return NULL;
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

static PyObject* FastCall_call(FastCall* self, PyObject* args, PyObject* kwargs) {
  PyObject *result = fast_call(self, args, kwargs), *slow;
  if (result || PyErr_Occurred()) return result;
  slow = PyObject_GetAttrString((PyObject*)self, "_call");
  if (!slow) return NULL;
  result = PyObject_Call(slow, args, kwargs);
  Py_DECREF(slow);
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

static PyObject* FastCall_bind(FastCall* self, PyObject* args) {
  unsigned long long eval, in, out, work;
  PyObject *inputs, *outputs;
  Port* ports;
  if (!PyArg_ParseTuple(args, "KKKKO!O!", &eval, &in, &out, &work, &PyTuple_Type, &inputs,
                        &PyTuple_Type, &outputs))
    return NULL;
  if (self->ports) {
    PyErr_SetString(PyExc_RuntimeError, "_bind_fast: already bound");
    return NULL;
  }
  self->n_in = PyTuple_GET_SIZE(inputs);
  self->n_out = PyTuple_GET_SIZE(outputs);
  ports = (Port*)PyMem_Calloc((size_t)(self->n_in + self->n_out), sizeof(Port));
  if (!ports) return PyErr_NoMemory();
  self->ports = ports; /* dealloc releases the names parsed so far, even on error */
  if (!parse_ports(inputs, ports) || !parse_ports(outputs, ports + self->n_in)) return NULL;
  self->eval = (eval_fn)(uintptr_t)eval;
  self->in = (double*)(uintptr_t)in;
  self->out = (double*)(uintptr_t)out;
  self->work = (void*)(uintptr_t)work;
  Py_RETURN_NONE;
}

static PyObject* FastCall_get_last_status(FastCall* self, void* closure) {
  (void)closure;
  return PyLong_FromLong(self->last_status);
}

static int FastCall_set_last_status(FastCall* self, PyObject* value, void* closure) {
  long status;
  (void)closure;
  if (!value) {
    PyErr_SetString(PyExc_AttributeError, "last_status cannot be deleted");
    return -1;
  }
  status = PyLong_AsLong(value);
  if (status == -1 && PyErr_Occurred()) return -1;
  self->last_status = (int)status;
  return 0;
}

static PyGetSetDef FastCall_getset[] = {
    {"last_status", (getter)FastCall_get_last_status, (setter)FastCall_set_last_status,
     "the status the typed entry point returned on the latest call", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyMethodDef FastCall_methods[] = {
    {"_bind_fast", (PyCFunction)FastCall_bind, METH_VARARGS,
     "_bind_fast(eval, in, out, work, inputs, outputs): see runtime/_fastcall.c"},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject FastCallType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "hybridgen_fastcall.FastCall",
    .tp_basicsize = sizeof(FastCall),
    .tp_dealloc = (destructor)FastCall_dealloc,
    .tp_call = (ternaryfunc)FastCall_call,
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE,
    .tp_doc = "Base class of GeneratedFunction: the compiled call path (runtime/_fastcall.c)",
    .tp_methods = FastCall_methods,
    .tp_getset = FastCall_getset,
    .tp_new = PyType_GenericNew,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "hybridgen_fastcall", "hybridgen's fast single-call path", -1,
    NULL, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit_hybridgen_fastcall(void) {
  PyObject* m;
  import_array();
  if (PyType_Ready(&FastCallType) < 0) return NULL;
  m = PyModule_Create(&module);
  if (!m) return NULL;
  Py_INCREF(&FastCallType);
  if (PyModule_AddObject(m, "FastCall", (PyObject*)&FastCallType) < 0) {
    Py_DECREF(&FastCallType);
    Py_DECREF(m);
    return NULL;
  }
  return m;
}
