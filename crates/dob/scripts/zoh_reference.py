"""Reference coefficients for the ZOH unit tests in src/zoh.rs.

Run from the workspace root:  .venv/bin/python fmus/dob/scripts/zoh_reference.py
(needs `pip install scipy mpmath` in that venv).

For every case it prints
  * scipy.signal.cont2discrete((num, den), ts, method='zoh') -- numerator and
    denominator as Python reprs (full double precision);
  * a 50-digit mpmath evaluation of the same discretisation (exp of the
    augmented matrix, discrete poles exp(p ts), numerator from the Markov
    parameters), rounded to double.  scipy forms the numerator as
    poly(eig(Phi - Gamma C)) - poly(eig(Phi)), which loses everything below
    ~1e-16 of the denominator's scale; the mpmath values do not.
"""
import mpmath as mp
import numpy as np
from scipy.signal import cont2discrete

mp.mp.dps = 50

CASES = [
    ("joint", [0.1 * 100.0], [0.05, 0.02, 0.0]),
    ("k_over_s_0p01s_0p1", [2.5], [0.01, 0.1, 0.0]),
    ("double_integrator", [1.0], [1.0, 0.0, 0.0]),
    ("triple_integrator", [1.0], [1.0, 0.0, 0.0, 0.0]),
    ("third_order_with_zero", [1.0, 2.0], [1.0, 3.0, 4.0, 1.0]),
    ("triple_pole", [1.0], [1.0, 3.0, 3.0, 1.0]),
]


def exact_zoh(num, den, ts):
    num = [mp.mpf(repr(x)) for x in num]
    den = [mp.mpf(repr(x)) for x in den]
    lead = den[0]
    den = [d / lead for d in den]
    num = [x / lead for x in num]
    n = len(den) - 1
    num = [mp.mpf(0)] * (n - len(num)) + num  # pad to length n (strictly proper)
    # controllable canonical form, as scipy's tf2ss
    a = mp.zeros(n, n)
    for j in range(n):
        a[0, j] = -den[j + 1]
    for i in range(1, n):
        a[i, i - 1] = 1
    m = mp.zeros(n + 1, n + 1)
    for i in range(n):
        for j in range(n):
            m[i, j] = a[i, j] * ts
    m[0, n] = ts
    e = mp.expm(m)
    phi = e[:n, :n]
    gamma = e[:n, n]
    c = mp.matrix([num])
    poles = mp.polyroots(den, maxsteps=500, extraprec=500) if n > 0 else []
    zpoles = [mp.exp(p * ts) for p in poles]
    dd = [mp.mpc(1)]
    for z in zpoles:
        dd = [dd[k] - (z * dd[k - 1] if k > 0 else 0) for k in range(len(dd))] + [-z * dd[-1]]
    dd = [mp.re(x) for x in dd]
    h = []
    v = gamma
    for _ in range(n):
        h.append((c * v)[0, 0])
        v = phi * v
    nd = [mp.mpf(0)] + [sum(dd[j] * h[k - 1 - j] for j in range(k)) for k in range(1, n + 1)]
    return [float(x) for x in nd], [float(x) for x in dd]


for name, num, den in CASES:
    for ts in (1e-3, 1e-2):
        n, d, _ = cont2discrete((num, den), ts, method="zoh")
        en, ed = exact_zoh(num, den, ts)
        print(f"{name} ts={ts!r}")
        print("  scipy num", repr(list(map(float, np.ravel(n)))))
        print("  scipy den", repr(list(map(float, d))))
        print("  exact num", repr(en))
        print("  exact den", repr(ed))
