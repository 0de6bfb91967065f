/*
 * plant_sim._puma_rk4: the two-link PUMA 560's held RK4 period (eq. 4.1), compiled.
 *
 * It is a transliteration of Puma560TwoLink.held_step_function and of the acceleration
 * of _acceleration_function in plant_sim/model.py, and returns the same doubles, bit for
 * bit (test_dynamics.py compares them on random states):
 *
 * - every expression keeps Python's order of operations (left to right, no
 *   reassociation) and is built with -ffp-contract=off, so no fused multiply-add;
 * - x ** 2 calls libm's pow, and math.sin / math.cos call libm's sin and cos, as CPython
 *   does (-fno-builtin keeps the compiler from replacing them with x * x or sincos);
 * - where CPython raises, this raises the same exception type: OverflowError when a
 *   square overflows, ValueError for the sine or cosine of an infinity,
 *   ZeroDivisionError for a zero determinant.
 *
 * It is optional: without a C compiler the package falls back to the Python step.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

typedef struct {
  double neg_l1, neg_l2, l1, l2;
  double a1, a2, half_a2, neg_a2, a3, a4, a5;
  double v1, v2, v3, v4, gravity;
  double m, scale;
} Constants;

/* Called through pointers so that no compiler folds them into other operations. */
static double (*volatile libm_pow)(double, double) = pow;
static double (*volatile libm_sin)(double) = sin;
static double (*volatile libm_cos)(double) = cos;

/* CPython's float ** 2 (float_pow in Objects/floatobject.c), for a finite exponent 2. */
static int py_square(double v, double *out) {
  if (isnan(v)) {
    *out = v;
    return 0;
  }
  if (isinf(v)) {
    *out = fabs(v);
    return 0;
  }
  if (v == 0.0) {
    *out = 0.0;
    return 0;
  }
  v = fabs(v);
  if (v == 1.0) {
    *out = 1.0;
    return 0;
  }
  *out = libm_pow(v, 2.0);
  if (isinf(*out)) {
    PyErr_SetString(PyExc_OverflowError, "(34, 'Numerical result out of range')");
    return -1;
  }
  return 0;
}

/* CPython's math.sin / math.cos: a domain error for an infinite argument. */
static int py_trig(double (*f)(double), double x, double *out) {
  *out = f(x);
  if (isnan(*out) && !isnan(x)) {
    PyErr_SetString(PyExc_ValueError, "math domain error");
    return -1;
  }
  return 0;
}

static int py_divide(double a, double b, double *out) {
  if (b == 0.0) {
    PyErr_SetString(PyExc_ZeroDivisionError, "float division by zero");
    return -1;
  }
  *out = a / b;
  return 0;
}

static double sign(double w) { return w > 0.0 ? 1.0 : (w < 0.0 ? -1.0 : 0.0); }

static int acceleration(const Constants *k, double q1, double q2, double w1, double w2,
                        double tau1, double tau2, double *qdd1, double *qdd2) {
  double s1, c1, s12, c12, s2, c2, sq_a, sq_b, sq_c, sq_d;
  if (py_trig(libm_sin, q1, &s1) || py_trig(libm_cos, q1, &c1) ||
      py_trig(libm_sin, q1 + q2, &s12) || py_trig(libm_cos, q1 + q2, &c12) ||
      py_trig(libm_sin, q2, &s2) || py_trig(libm_cos, q2, &c2)) {
    return -1;
  }
  const double m = k->m, scale = k->scale;
  const double j11 = k->neg_l1 * s1 - k->l2 * s12;
  const double j12 = k->neg_l2 * s12;
  const double j21 = k->l1 * c1 + k->l2 * c12;
  const double j22 = k->l2 * c12;
  if (py_square(j11, &sq_a) || py_square(j21, &sq_b) || py_square(j12, &sq_c) ||
      py_square(j22, &sq_d)) {
    return -1;
  }
  const double m11 = k->a1 + k->a2 * c2 + m * (sq_a + sq_b);
  const double m12 = k->a3 + k->half_a2 * c2 + m * (j11 * j12 + j21 * j22);
  const double m22 = k->a3 + m * (sq_c + sq_d);
  double vel1 = k->neg_a2 * s2 * (w1 * w2 + 0.5 * w2 * w2);
  double vel2 = k->half_a2 * s2 * w1 * w1;
  if (m != 0.0) {
    const double w12 = w1 + w2;
    const double acc_x =
        (k->neg_l1 * w1 * c1 - k->l2 * w12 * c12) * w1 + (k->neg_l2 * w12 * c12) * w2;
    const double acc_y =
        (k->neg_l1 * w1 * s1 - k->l2 * w12 * s12) * w1 + (k->neg_l2 * w12 * s12) * w2;
    vel1 = vel1 + m * (j11 * acc_x + j21 * acc_y);
    vel2 = vel2 + m * (j12 * acc_x + j22 * acc_y);
  }
  const double weight = m * k->gravity * scale;
  const double grav1 = scale * (k->a4 * c1 + k->a5 * c12) + weight * j21;
  const double grav2 = scale * k->a5 * c12 + weight * j22;
  const double fric1 = k->v1 * w1 + k->v2 * sign(w1);
  const double fric2 = k->v3 * w2 + k->v4 * sign(w2);
  const double rhs1 = tau1 - (vel1 + grav1 + fric1);
  const double rhs2 = tau2 - (vel2 + grav2 + fric2);
  const double det = m11 * m22 - m12 * m12;
  if (py_divide(m22 * rhs1 - m12 * rhs2, det, qdd1) ||
      py_divide(m11 * rhs2 - m12 * rhs1, det, qdd2)) {
    return -1;
  }
  return 0;
}

PyDoc_STRVAR(held_step_doc,
             "held_step(constants, x, u, period, substeps) -> (q1, q2, qd1, qd2)\n\n"
             "One control period of ``substeps`` RK4 steps with ``u`` held. ``constants``\n"
             "is the 18-tuple built by plant_sim.model; the caller checks ``period`` and\n"
             "``substeps``.");

static PyObject *held_step(PyObject *self, PyObject *args) {
  Constants k;
  double q1, q2, w1, w2, tau1, tau2, period;
  int substeps;
  (void)self;
  if (!PyArg_ParseTuple(args, "(dddddddddddddddddd)(dddd)(dd)di", &k.neg_l1, &k.neg_l2,
                        &k.l1, &k.l2, &k.a1, &k.a2, &k.half_a2, &k.neg_a2, &k.a3, &k.a4,
                        &k.a5, &k.v1, &k.v2, &k.v3, &k.v4, &k.gravity, &k.m, &k.scale, &q1,
                        &q2, &w1, &w2, &tau1, &tau2, &period, &substeps)) {
    return NULL;
  }
  const double h = period / substeps;
  const double half = 0.5 * h;
  const double sixth = h / 6.0;
  for (int i = 0; i < substeps; ++i) {
    double a1, b1, a2, b2, a3, b3, a4, b4;
    if (acceleration(&k, q1, q2, w1, w2, tau1, tau2, &a1, &b1)) return NULL;
    const double w1b = w1 + half * a1;
    const double w2b = w2 + half * b1;
    if (acceleration(&k, q1 + half * w1, q2 + half * w2, w1b, w2b, tau1, tau2, &a2, &b2)) {
      return NULL;
    }
    const double w1c = w1 + half * a2;
    const double w2c = w2 + half * b2;
    if (acceleration(&k, q1 + half * w1b, q2 + half * w2b, w1c, w2c, tau1, tau2, &a3,
                     &b3)) {
      return NULL;
    }
    const double w1d = w1 + h * a3;
    const double w2d = w2 + h * b3;
    if (acceleration(&k, q1 + h * w1c, q2 + h * w2c, w1d, w2d, tau1, tau2, &a4, &b4)) {
      return NULL;
    }
    q1 = q1 + sixth * (w1 + 2.0 * w1b + 2.0 * w1c + w1d);
    q2 = q2 + sixth * (w2 + 2.0 * w2b + 2.0 * w2c + w2d);
    w1 = w1 + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
    w2 = w2 + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
  }
  return Py_BuildValue("(dddd)", q1, q2, w1, w2);
}

static PyMethodDef methods[] = {
    {"held_step", held_step, METH_VARARGS, held_step_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_puma_rk4",
    "The two-link PUMA 560's held RK4 period, compiled (see plant_sim/model.py).", -1,
    methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__puma_rk4(void) { return PyModule_Create(&module); }
