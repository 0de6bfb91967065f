/*
 * adaptive_joint_ctrl.core._adaptive_law: one step of the thesis law, compiled.
 *
 * A transliteration of AdaptiveJointLaw.update and _advance in core/law.py (eqs. 3.1,
 * 3.19, 3.28), for the controller node's step (docs/performance.md). It returns the
 * same doubles, bit for bit (test_law.py compares them on random inputs, for every
 * integration rule and shaping), because:
 *
 * - every expression keeps Python's order of operations (left to right, no
 *   reassociation) and is built with -ffp-contract=off, so no fused multiply-add;
 * - abs() is fabs(), and clamp() compares as Python does (a NaN effort clamps to -limit).
 *
 * It holds no validation: CompiledAdaptiveJointLaw hands it an AdaptiveLawConfig that
 * validated itself. It is optional: without a C compiler the node uses the Python law.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

enum { EULER_BACKWARD = 0, EULER_FORWARD = 1, TRAPEZOIDAL = 2 };

typedef struct {
  double value;
  int times_abs_r; /* GainShaping "abs_r": value |r|; else the constant value */
} Shaping;

typedef struct {
  PyObject_HEAD
  double p2, p3, c0, c1, c2, c3, k0;
  Shaping f1, f2, f3;
  int accelerator_ki, accelerator_kf, rule, limited;
  double limit;
  double integrals[4], last_integrands[4];
  PyObject *output_type; /* LawOutput, a tuple subclass */
} Law;

static double shaping(const Shaping *f, double r) {
  return f->times_abs_r ? f->value * fabs(r) : f->value;
}

/* _advance: update the integrals, write the values the gains use into used[4]. */
static void advance(Law *law, const double g[4], double dt, double used[4]) {
  double old[4], half_dt = 0.5 * dt;
  int i;
  for (i = 0; i < 4; i++) {
    old[i] = law->integrals[i];
    if (law->rule == TRAPEZOIDAL) {
      law->integrals[i] = old[i] + half_dt * (g[i] + law->last_integrands[i]);
    } else {
      law->integrals[i] = old[i] + dt * g[i];
    }
    law->last_integrands[i] = g[i];
    used[i] = law->rule == EULER_FORWARD ? old[i] : law->integrals[i];
  }
}

/* A LawOutput (a tuple subclass) holding values and saturated. Up to CPython 3.13 this is
 * what tuple.__new__(LawOutput, ...) does itself (tuple_subtype_new: tp_alloc, then the
 * items). Later versions may add fields to tuples (3.14 caches the hash), which only
 * tuple.__new__ knows how to initialise, so they take that way. */
static PyObject *output(Law *law, const double values[6], int saturated) {
  PyTypeObject *type = (PyTypeObject *)law->output_type;
  PyObject *out;
  int i;
#if PY_VERSION_HEX < 0x030E0000
  out = type->tp_alloc(type, 7);
#else
  out = PyTuple_New(7);
#endif
  if (out == NULL) {
    return NULL;
  }
  for (i = 0; i < 6; i++) {
    PyObject *item = PyFloat_FromDouble(values[i]);
    if (item == NULL) {
      Py_DECREF(out);
      return NULL;
    }
    PyTuple_SET_ITEM(out, i, item);
  }
  PyTuple_SET_ITEM(out, 6, PyBool_FromLong(saturated));
#if PY_VERSION_HEX >= 0x030E0000
  {
    PyObject *args = PyTuple_Pack(1, out);
    Py_DECREF(out);
    if (args == NULL) {
      return NULL;
    }
    out = PyTuple_Type.tp_new(type, args, NULL);
    Py_DECREF(args);
  }
#endif
  return out;
}

static PyObject *step(Law *law, double e, double edot, double acc_ref, double dt,
                      double inertia) {
  double r = law->p2 * e + law->p3 * edot;
  double mr = inertia * r;
  double g[4] = {mr, mr * e, mr * edot, mr * acc_ref};
  double used[4], k_i, k_p, k_d, k_f, effort;
  int saturated = 0;
  advance(law, g, dt, used);
  k_i = law->c0 * used[0];
  if (law->accelerator_ki) {
    k_i += law->k0 * fabs(r) * mr;
  }
  k_p = law->c1 * used[1] + shaping(&law->f1, r) * mr * e;
  k_d = law->c2 * used[2] + shaping(&law->f2, r) * mr * edot;
  k_f = law->c3 * used[3];
  if (law->accelerator_kf) {
    k_f += shaping(&law->f3, r) * mr * acc_ref;
  }
  effort = k_i + k_p * e + k_d * edot + k_f * acc_ref;
  if (law->limited && !(-law->limit <= effort && effort <= law->limit)) {
    effort = effort > 0.0 ? law->limit : -law->limit;
    saturated = 1;
  }
  {
    const double values[6] = {effort, r, k_i, k_p, k_d, k_f};
    return output(law, values, saturated);
  }
}

static int doubles_from(PyObject *const *args, Py_ssize_t n, double *out) {
  Py_ssize_t i;
  for (i = 0; i < n; i++) {
    out[i] = PyFloat_AsDouble(args[i]);
    if (out[i] == -1.0 && PyErr_Occurred()) {
      return -1;
    }
  }
  return 0;
}

/* update(e, edot, acc_ref, dt, inertia=1.0) -> LawOutput */
static PyObject *Law_update(Law *self, PyObject *const *args, Py_ssize_t nargs) {
  double v[5] = {0.0, 0.0, 0.0, 0.0, 1.0};
  if (nargs != 4 && nargs != 5) {
    PyErr_SetString(PyExc_TypeError, "update takes (e, edot, acc_ref, dt[, inertia])");
    return NULL;
  }
  if (doubles_from(args, nargs, v) < 0) {
    return NULL;
  }
  return step(self, v[0], v[1], v[2], v[3], v[4]);
}

/* compute(sample, dt) -> LawOutput, sample a JointSample (position, velocity,
 * ref_position, ref_velocity, ref_acceleration, inertia). */
static PyObject *Law_compute(Law *self, PyObject *const *args, Py_ssize_t nargs) {
  double s[6], dt;
  PyObject *sample;
  Py_ssize_t i;
  if (nargs != 2 || !PyTuple_Check(args[0]) || PyTuple_GET_SIZE(args[0]) != 6) {
    PyErr_SetString(PyExc_TypeError, "compute takes (JointSample, dt)");
    return NULL;
  }
  sample = args[0];
  for (i = 0; i < 6; i++) {
    s[i] = PyFloat_AsDouble(PyTuple_GET_ITEM(sample, i));
    if (s[i] == -1.0 && PyErr_Occurred()) {
      return NULL;
    }
  }
  dt = PyFloat_AsDouble(args[1]);
  if (dt == -1.0 && PyErr_Occurred()) {
    return NULL;
  }
  return step(self, s[2] - s[0], s[3] - s[1], s[4], dt, s[5]);
}

/* configure(p2, p3, c0, c1, c2, c3, k0, f1_abs_r, f1, f2_abs_r, f2, f3_abs_r, f3,
 *           accelerator_ki, accelerator_kf, rule, limit): limit <= 0 for none. */
static PyObject *Law_configure(Law *self, PyObject *args) {
  double p2, p3, c0, c1, c2, c3, k0, f1, f2, f3, limit;
  int a1, a2, a3, acc_ki, acc_kf, rule;
  if (!PyArg_ParseTuple(args, "dddddddpdpdpdppid", &p2, &p3, &c0, &c1, &c2, &c3, &k0, &a1,
                        &f1, &a2, &f2, &a3, &f3, &acc_ki, &acc_kf, &rule, &limit)) {
    return NULL;
  }
  if (rule < EULER_BACKWARD || rule > TRAPEZOIDAL) {
    PyErr_SetString(PyExc_ValueError, "rule must be 0, 1 or 2");
    return NULL;
  }
  self->p2 = p2;
  self->p3 = p3;
  self->c0 = c0;
  self->c1 = c1;
  self->c2 = c2;
  self->c3 = c3;
  self->k0 = k0;
  self->f1 = (Shaping){f1, a1};
  self->f2 = (Shaping){f2, a2};
  self->f3 = (Shaping){f3, a3};
  self->accelerator_ki = acc_ki;
  self->accelerator_kf = acc_kf;
  self->rule = rule;
  self->limited = limit > 0.0;
  self->limit = limit;
  Py_RETURN_NONE;
}

static PyObject *Law_reset(Law *self, PyObject *Py_UNUSED(ignored)) {
  int i;
  for (i = 0; i < 4; i++) {
    self->integrals[i] = 0.0;
    self->last_integrands[i] = 0.0;
  }
  Py_RETURN_NONE;
}

static PyObject *Law_integrals(Law *self, void *Py_UNUSED(closure)) {
  return Py_BuildValue("(dddd)", self->integrals[0], self->integrals[1], self->integrals[2],
                       self->integrals[3]);
}

static int Law_init(Law *self, PyObject *args, PyObject *kwds) {
  PyObject *output_type;
  static char *keywords[] = {"output_type", NULL};
  if (!PyArg_ParseTupleAndKeywords(args, kwds, "O!", keywords, &PyType_Type, &output_type)) {
    return -1;
  }
  if (!PyType_IsSubtype((PyTypeObject *)output_type, &PyTuple_Type)) {
    PyErr_SetString(PyExc_TypeError, "output_type must be a tuple subclass (LawOutput)");
    return -1;
  }
  Py_INCREF(output_type);
  Py_XSETREF(self->output_type, output_type);
  Law_reset(self, NULL);
  return 0;
}

static void Law_dealloc(Law *self) {
  Py_XDECREF(self->output_type);
  Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyMethodDef Law_methods[] = {
    {"update", (PyCFunction)(void (*)(void))Law_update, METH_FASTCALL,
     "update(e, edot, acc_ref, dt, inertia=1.0) -> LawOutput: one step (AdaptiveJointLaw)"},
    {"compute", (PyCFunction)(void (*)(void))Law_compute, METH_FASTCALL,
     "compute(sample, dt) -> LawOutput: update from a JointSample"},
    {"configure", (PyCFunction)Law_configure, METH_VARARGS,
     "configure(...): new parameters, keeping the integrals"},
    {"reset", (PyCFunction)Law_reset, METH_NOARGS, "zero the integrals"},
    {NULL, NULL, 0, NULL}};

static PyGetSetDef Law_getset[] = {
    {"integrals", (getter)Law_integrals, NULL, "the four adaptation integrals", NULL},
    {NULL, NULL, NULL, NULL, NULL}};

static PyTypeObject LawType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "adaptive_joint_ctrl.core._adaptive_law.Law",
    .tp_basicsize = sizeof(Law),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "The thesis law's state and step (see core/law.py).",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Law_init,
    .tp_dealloc = (destructor)Law_dealloc,
    .tp_methods = Law_methods,
    .tp_getset = Law_getset,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "_adaptive_law",
    .m_doc = "The thesis law's step, compiled.",
    .m_size = -1,
};

PyMODINIT_FUNC PyInit__adaptive_law(void) {
  PyObject *m;
  if (PyType_Ready(&LawType) < 0) {
    return NULL;
  }
  m = PyModule_Create(&module);
  if (m == NULL) {
    return NULL;
  }
  Py_INCREF(&LawType);
  if (PyModule_AddObject(m, "Law", (PyObject *)&LawType) < 0) {
    Py_DECREF(&LawType);
    Py_DECREF(m);
    return NULL;
  }
  return m;
}
