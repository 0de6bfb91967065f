"""Independent closed loop of thesis figure 5.1 (chapter 5, estimated inertia, p = 1 s).

Written from the thesis text (eqs. 4.1, 4.3, 3.19, 3.28, 5.1, 5.2 and the section 5.1
values) and our reading notes only; it imports nothing from the package, so that
``test_independent_fig51.py`` checks the package's closed loop against a second,
separately written one. Pure Python (``math`` only).

Plant   eq. 4.1: tau = M0 qdd + N0 + G0 + H + m_l J^T (J qdd + Jdot qd + g),
        RK4 with the torque held over the control period (zero-order hold).
Ref.    eq. 4.3 cycloid, held at the goal after t = p.
Law     per joint: r = p2 e + p3 edot,
        K_i = C0 I(m r) + k0 m |r| r,  K_p = C1 I(m r e),  K_d = C2 I(m r edot),
        K_f = C3 I(m r a_r) + k3 m r a_r,  tau = K_i + K_p e + K_d edot + K_f a_r,
        m = eq. 5.1 estimate from the previous sample's elbow angle.
Rules   forward  : gains use I_{k-1}; the sample k is added after the effort.
        backward : I_k = I_{k-1} + dt g_k used at step k.
        trapezoid: I_k = I_{k-1} + dt (g_k + g_{k-1}) / 2 used at step k.

By hand: ``python test/independent_fig51.py [--rule forward] [--dt 0.001]``.
"""
import argparse
import json
import math

# --- plant constants (section 4) ---
A1, A2, A3, A4, A5 = 3.82, 2.12, 0.71, 81.82, 24.06
L1 = L2 = 0.432
V1 = V2 = 1.0
V3 = V4 = 0.5
GRAV = 9.81


def sgn(x):
    return (x > 0.0) - (x < 0.0)


def accel(q, qd, tau, ml):
    """Joint accelerations of eq. 4.1 for torque tau (length-2 lists)."""
    q1, q2 = q
    w1, w2 = qd
    c1, s1 = math.cos(q1), math.sin(q1)
    c2, s2 = math.cos(q2), math.sin(q2)
    c12, s12 = math.cos(q1 + q2), math.sin(q1 + q2)
    # M0
    m11 = A1 + A2 * c2
    m12 = A3 + 0.5 * A2 * c2
    m22 = A3
    # Jacobian and its derivative (as printed)
    j11 = -L1 * s1 - L2 * s12
    j12 = -L2 * s12
    j21 = L1 * c1 + L2 * c12
    j22 = L2 * c12
    w12 = w1 + w2
    jd11 = -L1 * w1 * c1 - L2 * w12 * c12
    jd12 = -L2 * w12 * c12
    jd21 = -L1 * w1 * s1 - L2 * w12 * s12
    jd22 = -L2 * w12 * s12
    # total inertia M0 + m_l J^T J
    M11 = m11 + ml * (j11 * j11 + j21 * j21)
    M12 = m12 + ml * (j11 * j12 + j21 * j22)
    M22 = m22 + ml * (j12 * j12 + j22 * j22)
    # velocity-product, gravity, friction
    n1 = -A2 * s2 * (w1 * w2 + 0.5 * w2 * w2)
    n2 = 0.5 * A2 * s2 * w1 * w1
    g1 = A4 * c1 + A5 * c12
    g2 = A5 * c12
    h1 = V1 * w1 + V2 * sgn(w1)
    h2 = V3 * w2 + V4 * sgn(w2)
    # payload: m_l J^T (Jdot qd + g), g = [0, 9.81]
    v1 = jd11 * w1 + jd12 * w2
    v2 = jd21 * w1 + jd22 * w2 + GRAV
    p1 = ml * (j11 * v1 + j21 * v2)
    p2 = ml * (j12 * v1 + j22 * v2)
    b1 = tau[0] - n1 - g1 - h1 - p1
    b2 = tau[1] - n2 - g2 - h2 - p2
    det = M11 * M22 - M12 * M12
    return ((M22 * b1 - M12 * b2) / det, (M11 * b2 - M12 * b1) / det)


def rk4_held(x, tau, h_total, substeps, ml):
    """Advance x = (q1, q2, qd1, qd2) over h_total with tau held, RK4 substeps."""
    h = h_total / substeps

    def f(s):
        a = accel((s[0], s[1]), (s[2], s[3]), tau, ml)
        return (s[2], s[3], a[0], a[1])

    for _ in range(substeps):
        k1 = f(x)
        k2 = f(tuple(xi + 0.5 * h * ki for xi, ki in zip(x, k1)))
        k3 = f(tuple(xi + 0.5 * h * ki for xi, ki in zip(x, k2)))
        k4 = f(tuple(xi + h * ki for xi, ki in zip(x, k3)))
        x = tuple(xi + h / 6.0 * (a + 2 * b + 2 * c + d)
                  for xi, a, b, c, d in zip(x, k1, k2, k3, k4))
    return x


def cycloid(t, th0, thf, p):
    """Eq. 4.3: position, velocity, acceleration; held at thf after p."""
    if t >= p:
        return thf, 0.0, 0.0
    W = 2.0 * math.pi / p
    d = thf - th0
    return (th0 + d / (2 * math.pi) * (W * t - math.sin(W * t)),
            d / p * (1.0 - math.cos(W * t)),
            d / p * W * math.sin(W * t))


# Section 5.1 values per joint: C0, C1, C2, C3, k0, k3
GAINS_CH5 = ((1.0, 1.0, 1.0, 0.1, 0.002, 0.002),
             (4.0, 4.0, 4.0, 0.4, 0.002, 0.002))
P2, P3 = 8000.0, 800.0


def simulate(rule="forward", dt=1e-3, substeps=4, p=1.0, duration=3.0, ml=10.0,
             gains=GAINS_CH5, use_estimate=True, l_est=0.432):
    refs = ((-math.pi / 2, 0.0), (0.0, math.pi / 2))
    n = int(round(duration / dt))
    x = (refs[0][0], refs[1][0], 0.0, 0.0)
    integ = [[0.0] * 4, [0.0] * 4]
    last_g = [[0.0] * 4, [0.0] * 4]
    q2_prev = None
    log = {"t": [], "e": ([], []), "tau": ([], [])}
    diverged = None
    for k in range(n):
        t = k * dt
        q = (x[0], x[1])
        qd = (x[2], x[3])
        q2_src = q2_prev if q2_prev is not None else q[1]
        if use_estimate:
            mhat = (A1 + A2 * math.cos(q2_src) + 2 * ml * l_est ** 2 * (1 + math.cos(q2_src)),
                    A3 + ml * l_est ** 2)
        else:
            mhat = (1.0, 1.0)
        tau = [0.0, 0.0]
        for j in range(2):
            th_r, thd_r, a_r = cycloid(t, refs[j][0], refs[j][1], p)
            e = th_r - q[j]
            ed = thd_r - qd[j]
            r = P2 * e + P3 * ed
            m = mhat[j]
            c0, c1, c2, c3, k0, k3 = gains[j]
            g = (m * r, m * r * e, m * r * ed, m * r * a_r)
            old = integ[j]
            if rule == "forward":
                used = list(old)
                integ[j] = [old[i] + dt * g[i] for i in range(4)]
            elif rule == "backward":
                integ[j] = [old[i] + dt * g[i] for i in range(4)]
                used = integ[j]
            elif rule == "trapezoid":
                integ[j] = [old[i] + 0.5 * dt * (g[i] + last_g[j][i]) for i in range(4)]
                used = integ[j]
            else:
                raise ValueError(rule)
            last_g[j] = g
            Ki = c0 * used[0] + k0 * m * abs(r) * r
            Kp = c1 * used[1]
            Kd = c2 * used[2]
            Kf = c3 * used[3] + k3 * m * r * a_r
            tau[j] = Ki + Kp * e + Kd * ed + Kf * a_r
            log["e"][j].append(e)
            log["tau"][j].append(tau[j])
        log["t"].append(t)
        q2_prev = q[1]
        try:
            x = rk4_held(x, tau, dt, substeps, ml)
        except (OverflowError, ValueError, ZeroDivisionError):
            diverged = t + dt
            break
        if not all(math.isfinite(v) for v in x) or max(abs(x[2]), abs(x[3])) >= 1e3:
            diverged = t + dt
            break
    return log, diverged


def metrics(log):
    out = {}
    for j, name in enumerate(("joint1", "joint2")):
        e = log["e"][j]
        tau = log["tau"][j]
        out[name] = {
            "max_abs_error_mrad": 1e3 * max(abs(v) for v in e),
            "rms_error_mrad": 1e3 * math.sqrt(sum(v * v for v in e) / len(e)),
            "final_abs_error_mrad": 1e3 * abs(e[-1]),
            "max_abs_effort_Nm": max(abs(v) for v in tau),
            "effort_tv_Nm": sum(abs(b - a) for a, b in zip(tau, tau[1:])),
        }
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rule", default="forward")
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--substeps", type=int, default=4)
    ap.add_argument("--p", type=float, default=1.0)
    ap.add_argument("--duration", type=float, default=3.0)
    a = ap.parse_args()
    log, div = simulate(a.rule, a.dt, a.substeps, a.p, a.duration)
    print(json.dumps({"rule": a.rule, "dt": a.dt, "substeps": a.substeps,
                      "diverged_at_s": div, "metrics": metrics(log)}, indent=1))


if __name__ == "__main__":
    main()
