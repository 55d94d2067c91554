"""The `joint_dob` FMU (DESIGN.md section 5, the paper's section IV, (45)-(57)) and its design
crate `dob`, each checked against something independent of the Rust code:

- the design (through the `dob_probe` binary, which prints the crate's polynomials) against
  scipy's ZOH discretisation and closed forms, numpy's roots of the pole-placement product,
  and the frequency responses of the observer filters evaluated here;
- the packaged FMU (driven step by step through the raw FMI 2.0 functions) in closed loop
  with a joint simulated here (RK4 with Coulomb friction, or an exact matrix-exponential
  discretisation for the linear sweeps), against linear predictions built here from the
  probe's polynomials, against a numpy re-implementation of the controller, and against
  itself (channel independence, refused parameters and inputs).

Polynomial convention of the crate (and of scipy.signal.lfilter / freqz): a list ``c`` is
``c[0] + c[1] z^-1 + ... + c[n] z^-n``. Multiplying by ``z^n`` gives the z-polynomial with
the same list highest power first, so ``numpy.roots(c)`` are its roots in z. Products are
convolutions (``zmul``: numpy.convolve, not numpy.polymul, which strips B's leading zero);
sums are aligned at ``z^0`` (index 0), so padded on the right (``zsum``), never with
numpy.polyadd, which aligns the last coefficients.
"""

from __future__ import annotations

import ctypes as C
import functools
import json
import math
import sys
import subprocess
import tomllib
from pathlib import Path

import fmpy
import fmpy.validation
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from support.bounded import run_bounded
from support.fmi import extract, Dut, ERROR, ExtractedFmu, instances, OK, WARNING
from support.paths import HOST_BIN as BIN, packaged_fmu

ROOT = Path(__file__).resolve().parent.parent
CHANNELS = 9
TS = 1e-3
EPS = np.finfo(float).eps
V_COULOMB = 0.01  # rad/s, the tanh regularisation of the simulated Coulomb friction
INERTIA_ERROR = 1.3  # J_true = 1.3 J_n

LAB9 = tomllib.loads((ROOT / "crates" / "arm" / "arms" / "lab9.toml").read_text())
DRIVES = [b["drive"] for b in LAB9["bodies"]]
# Joint 1 of lab9 (shoulder): reflected inertia N^2 J_rotor, reflected viscous N^2 b_motor.
J1 = DRIVES[0]["gear_ratio"] ** 2 * DRIVES[0]["rotor_inertia"]
B1 = DRIVES[0]["gear_ratio"] ** 2 * DRIVES[0]["viscous_friction"]
KT1, N1 = DRIVES[0]["torque_constant"], DRIVES[0]["gear_ratio"]


# --------------------------------------------------------------------------------------
# Polynomials in z^-1


def zsum(*polys) -> np.ndarray:
    """Sum of z^-1 coefficient lists (aligned at z^0)."""
    n = max(len(p) for p in polys)
    out = np.zeros(n)
    for p in polys:
        out[: len(p)] += p
    return out


def zmul(*polys) -> np.ndarray:
    """Product of z^-1 coefficient lists (np.convolve: numpy.polymul would strip the
    leading zero of B = [0, b1, b2], which in z^-1 is a delay, not a lower degree)."""
    out = np.array([1.0])
    for p in polys:
        out = np.convolve(out, np.asarray(p, dtype=float))
    return out


def zeval(p, z) -> complex:
    """p(z^-1) at the point z."""
    return np.polyval(np.asarray(p, dtype=float)[::-1], 1.0 / z)


def freq(num, den, f_hz, ts=TS) -> complex:
    """num/den on the unit circle at f_hz (scipy.signal.freqz, which uses the z^-1 lists)."""
    _, h = scipy.signal.freqz(num, den, worN=[2 * np.pi * f_hz * ts])
    return complex(h[0])


def pad_to(p, n) -> np.ndarray:
    out = np.zeros(n)
    out[: len(p)] = p
    return out


# --------------------------------------------------------------------------------------
# The design probe


def probe_binary() -> Path:
    path = BIN / "dob_probe"
    assert path.is_file(), f"{path} missing: cargo build --release -p dob --bins"
    return path


@functools.lru_cache(maxsize=None)
def _probe(request: str):
    out = subprocess.run(
        [str(probe_binary())], input=request, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)["channels"]


def probe(*channels: dict) -> list[dict]:
    """The crate's design of each channel (missing fields: ChannelParams::default())."""
    answers = _probe(json.dumps({"channels": list(channels)}, sort_keys=True))
    return [{k: (np.array(v) if isinstance(v, list) else v) for k, v in a.items()} for a in answers]


# The design the runtime tests below close around their simulated joints: a 20 Hz Q-filter
# and a 4 Hz servo (damping 0.9, 20 Hz observer poles). They check that the FMU's channels
# run the design they were given (the responses, the anti-windup, the load rejection), for
# which a fast observer gives short runs; the shipped tuning and its margins on the arm's
# flexible joints are tests/test_joint_margins.py's.
MECHANICS_QF_CUTOFF = 20.0
MECHANICS_SERVO = dict(servo_bandwidth_hz=4.0, servo_damping=0.9, observer_pole_hz=20.0)


def mechanics_parameters() -> dict:
    """MECHANICS_QF_CUTOFF and MECHANICS_SERVO as the FMU's parameters of every channel."""
    params = {}
    for name, value in [("qf_cutoff", MECHANICS_QF_CUTOFF), ("servo_bandwidth", MECHANICS_SERVO["servo_bandwidth_hz"]),
                        ("servo_damping", MECHANICS_SERVO["servo_damping"]),
                        ("observer_pole", MECHANICS_SERVO["observer_pole_hz"])]:
        params.update(per_channel(name, [value] * CHANNELS))
    return params


def design(**fields) -> dict:
    (d,) = probe(fields)
    assert "error" not in d, d
    return d


def joint(inertia=J1, viscous=B1, torque_constant=KT1, gear_ratio=N1) -> dict:
    return {"joint": dict(inertia=inertia, viscous=viscous, torque_constant=torque_constant, gear_ratio=gear_ratio)}


def continuous(num, den) -> dict:
    return {"continuous": {"num": list(map(float, num)), "den": list(map(float, den))}}


# --------------------------------------------------------------------------------------
# 1. ZOH discretisation


def _series(term) -> float:
    return math.fsum(term(k) for k in range(2, 60))


def joint_zoh_closed_form(inertia, viscous, kt_n, ts):
    """Exact ZOH of kt_n / (s (J s + b)) = K/(s (s + a)), K = kt_n/J, a = b/J:
    K T^2 (g1 z^-1 + g2 z^-2) / ((1 - z^-1)(1 - e^-aT z^-1)) with
    g1 = (aT - 1 + e^-aT)/(aT)^2 and g2 = (1 - e^-aT - aT e^-aT)/(aT)^2, both summed as
    series (no cancellation, exact also for a = 0)."""
    k, x = kt_n / inertia, viscous / inertia * ts
    g1 = _series(lambda n: (-x) ** (n - 2) / math.factorial(n))
    g2 = _series(lambda n: (-1) ** n * (n - 1) * x ** (n - 2) / math.factorial(n))
    e = math.exp(-x)
    return np.array([0.0, k * ts**2 * g1, k * ts**2 * g2]), np.array([1.0, -(1.0 + e), e])


ZOH_CASES = [
    # name, num, den, closed form (num, den) or None
    ("lab9 joint 1", [KT1 * N1], [J1, B1, 0.0], lambda ts: joint_zoh_closed_form(J1, B1, KT1 * N1, ts)),
    (
        "lab9 wrist",
        [0.03 * 100],
        [100**2 * 5e-6, 100**2 * 3e-6, 0.0],
        lambda ts: joint_zoh_closed_form(100**2 * 5e-6, 100**2 * 3e-6, 3.0, ts),
    ),
    ("joint, b = 0", [16.0], [0.8, 0.0, 0.0], lambda ts: joint_zoh_closed_form(0.8, 0.0, 16.0, ts)),
    ("1/s^2", [1.0], [1.0, 0.0, 0.0], lambda ts: (ts**2 / 2 * np.array([0, 1, 1.0]), np.array([1, -2, 1.0]))),
    (
        "1/s^3",
        [1.0],
        [1.0, 0.0, 0.0, 0.0],
        lambda ts: (ts**3 / 6 * np.array([0, 1, 4, 1.0]), np.array([1, -3, 3, -1.0])),
    ),
    ("(s+2)/(s^3+3s^2+4s+1)", [1.0, 2.0], [1.0, 3.0, 4.0, 1.0], None),
    ("(2-s)/((s+3)(s+5))", [-1.0, 2.0], [1.0, 8.0, 15.0], None),
]


@pytest.mark.parametrize("ts", [1e-3, 1e-2])
@pytest.mark.parametrize("case", ZOH_CASES, ids=[c[0] for c in ZOH_CASES])
def test_zoh_equals_scipy_cont2discrete(case, ts):
    name, num, den, closed = case
    plant = continuous(num, den)
    (d,) = probe({"plant": plant, "sample_time": ts, "q_filter_cutoff_hz": 0.1 / ts})
    assert "plant_num" in d, d  # (the servo design may refuse a plant; the ZOH must not)
    ours_num, ours_den = d["plant_num"], d["plant_den"]
    # scipy: num(z)/den(z), highest power first, deg num = deg den = n (num[0] ~ 0);
    # divided by z^n these are the z^-1 lists.
    s_num, s_den, _ = scipy.signal.cont2discrete((num, den), ts, method="zoh")
    s_num = np.ravel(s_num)
    assert len(ours_num) == len(ours_den) == len(s_num) == len(s_den)
    assert ours_num[0] == 0.0 and ours_den[0] == 1.0
    # to 1e-12 of the largest coefficient of the transfer function (the monic denominator's;
    # scipy's numerator, from poly(eig(Phi - Gamma C)) - poly(eig(Phi)), is only that exact)
    scale = max(np.max(np.abs(s_den)), np.max(np.abs(s_num)))
    diff = max(np.max(np.abs(ours_num - s_num)), np.max(np.abs(ours_den - s_den)))
    assert diff <= 1e-12 * scale, (
        f"{name} at Ts={ts}: |ours - scipy| = {diff:.3e} > 1e-12 * {scale:.3e}\n"
        f"ours num {ours_num.tolist()} den {ours_den.tolist()}\nscipy num {s_num.tolist()} den {s_den.tolist()}"
    )
    print(f"{name}, Ts={ts}: max |ours - scipy| = {diff:.1e} (scale {scale:.1f})")
    if closed is not None:
        # and to 1e-12 relative to each polynomial's own largest coefficient against the
        # closed form (the numerator of 1/s^3 at 1 ms is ~1.7e-10: scipy cannot resolve that)
        c_num, c_den = closed(ts)
        for what, ours, exact in [("num", ours_num, c_num), ("den", ours_den, c_den)]:
            err = np.max(np.abs(ours - exact)) / np.max(np.abs(exact))
            assert err <= 1e-12, f"{name} {what} at Ts={ts}: relative error {err:.3e}\n{ours} vs {exact}"
            print(f"  {what} vs closed form: {err:.1e} relative")
    if name == "1/s^3":
        zeros = np.sort(np.roots(ours_num[1:]).real)
        expected = np.array([-2 - math.sqrt(3), -2 + math.sqrt(3)])
        assert np.max(np.abs(zeros - expected)) < 1e-9, f"ZOH zeros of 1/s^3: {zeros} vs {expected}"


# --------------------------------------------------------------------------------------
# 2. Pole placement


def requested_poles(f, zeta, f_o, n_observer, ts):
    w = 2 * np.pi * f
    if zeta < 1:
        s = [w * complex(-zeta, math.sqrt(1 - zeta**2)), w * complex(-zeta, -math.sqrt(1 - zeta**2))]
    else:
        r = math.sqrt(zeta**2 - 1)
        s = [complex(-w * (zeta - r)), complex(-w * (zeta + r))]
    controller = [complex(np.exp(p * ts)) for p in s]
    observer = [complex(math.exp(-2 * np.pi * f_o * ts))] * n_observer
    return controller, observer


SERVO_CASES = [
    # plant, Ts, bandwidth, damping, observer pole
    ("lab9 joint 1 default", joint(), 1e-3, 4.0, 0.9, 20.0),
    ("lab9 joint 1 slow", joint(), 1e-3, 2.0, 0.7, 10.0),
    ("lab9 wrist fast", joint(100**2 * 5e-6, 100**2 * 3e-6, 0.03, 100), 1e-3, 8.0, 0.5, 40.0),
    ("critically damped", joint(), 1e-3, 5.0, 1.0, 30.0),
    ("overdamped", joint(0.5, 1.0, 0.2, 120), 1e-3, 1.0, 1.5, 8.0),
    ("joint at 10 ms", joint(), 1e-2, 3.0, 0.8, 12.0),
    ("1/s^3 at 10 ms", continuous([1.0], [1, 0, 0, 0]), 1e-2, 2.0, 0.7, 10.0),
    # S ~ 1e8 here (poles and zero within 2 rad/s of each other, a 2 Hz servo at 10 ms):
    # A R + B S carries the round-off of those products, ~1e-11, and its roots ~1e-9
    ("(s+2)/(s^3+3s^2+4s+1)", continuous([1, 2], [1, 3, 4, 1]), 1e-2, 2.0, 0.7, 10.0),
]
ROOT_TOLERANCE = {"(s+2)/(s^3+3s^2+4s+1)": 1e-8}


@pytest.mark.parametrize("case", SERVO_CASES, ids=[c[0] for c in SERVO_CASES])
def test_pole_placement_roots_are_the_requested_poles(case):
    name, plant, ts, f, zeta, f_o = case
    d = design(
        plant=plant,
        sample_time=ts,
        servo_bandwidth_hz=f,
        servo_damping=zeta,
        observer_pole_hz=f_o,
        q_filter_cutoff_hz=0.05 / ts,
    )
    a, b, r, s = d["a"], d["b"], d["r"], d["s"]
    deg = lambda p: int(np.max(np.nonzero(p)[0]))  # noqa: E731
    # A_o has deg A + 1 + deg B - 3 poles (servo.rs: the minimal degrees of (57))
    n_observer = deg(a) + 1 + deg(b) - 3
    controller, observer = requested_poles(f, zeta, f_o, n_observer, ts)
    requested = controller + observer
    achieved = zsum(zmul(a, r), zmul(b, s))
    achieved = achieved[: deg(achieved) + 1]
    # the characteristic polynomial itself: A R + B S = prod(1 - p z^-1) to 1e-12
    expected = np.real(np.poly(requested))
    assert len(achieved) == len(expected), f"{name}: degree {len(achieved) - 1} vs {len(expected) - 1}"
    # (to 1e-12 of the largest coefficient, or to the round-off of forming the products,
    # 64 eps (|A| |R| + |B| |S|), where S is large: (s+2)/(s^3+3s^2+4s+1) has |S| ~ 1e8)
    roundoff = 64 * EPS * np.max(zsum(zmul(np.abs(a), np.abs(r)), zmul(np.abs(b), np.abs(s))))
    tol = max(1e-12 * np.max(np.abs(expected)), roundoff)
    coeff_err = np.max(np.abs(achieved - expected))
    assert coeff_err <= tol, f"{name}: |A R + B S - A_c A_o| = {coeff_err:.2e} > {tol:.2e}"
    assert np.max(np.abs(d["closed_loop"] - expected)) < 1e-12 * np.max(np.abs(expected))
    # its roots: each simple pole to 1e-9; a cluster of m equal poles by its centroid
    roots = np.roots(achieved)
    root_tol = ROOT_TOLERANCE.get(name, 1e-9)
    report = []
    for p in dict.fromkeys(requested):
        m = requested.count(p)
        nearest = roots[np.argsort(np.abs(roots - p))[:m]]
        err = abs(np.mean(nearest) - p)
        report.append((p, m, err))
        assert err < root_tol, f"{name}: requested pole {p} (x{m}): nearest roots {nearest}, error {err:.2e}\n{report}"
        # the members of a cluster only to ~eps^(1/m) (a multiple root's sensitivity)
        assert np.max(np.abs(nearest - p)) < root_tol ** (1 / m), f"{name}: {p} x{m}: {nearest}"
    print(f"{name}: coefficients {coeff_err:.1e} (allowed {tol:.1e}); pole errors "
          + ", ".join(f"{p.real:.6f}{p.imag:+.6f}j x{m}: {err:.1e}" for p, m, err in report))
    # integral action: R(1) = 0 (R = (1 - z^-1) R'), and T(1) = S(1) (unit DC gain r -> y)
    assert r[0] == 1.0
    assert abs(math.fsum(r)) <= 1e-15 * np.max(np.abs(r)), f"{name}: R(1) = {math.fsum(r):.3e}"
    t_dc, s_dc = math.fsum(d["t"]), math.fsum(s)
    assert abs(t_dc - s_dc) <= 1e-12 * math.fsum(np.abs(s)), f"{name}: T(1) = {t_dc} vs S(1) = {s_dc}"


# --------------------------------------------------------------------------------------
# 3. The observer filters B_n Q_d


def butterworth_qf(order, cutoff_hz, ts):
    """Q_f as DESIGN.md describes it, built from scipy: analog Butterworth poles mapped by
    exp(p Ts), all zeros at z = -1, unit DC gain."""
    _, p, _ = scipy.signal.butter(order, 2 * np.pi * cutoff_hz, analog=True, output="zpk")
    poles = np.exp(p * ts)
    den = np.real(np.poly(poles))
    num = np.real(np.poly(-np.ones(order)))
    return num * (np.sum(den) / np.sum(num)), den


def dc_tolerance(num, den):
    """Round-off of num(1)/den(1) from stored coefficients (den(1) is a cancelling sum)."""
    rel = lambda p: math.fsum(np.abs(p)) / abs(math.fsum(p))  # noqa: E731
    return max(1e-12, 8 * EPS * (rel(num) + rel(den)))


@pytest.fixture(scope="module")
def joint_dob_md():
    return fmpy.read_model_description(str(joint_dob_path()))


def test_q_filter_and_f_u_of_the_fmu_default(joint_dob_md):
    var = {v.name: v for v in joint_dob_md.modelVariables}
    order = int(var["qf_order[1]"].start)
    cutoff = float(var["qf_cutoff[1]"].start)
    d = design(plant=joint(), q_filter_order=order, q_filter_cutoff_hz=cutoff)
    # Q_f is the matched-pole Butterworth (built independently with scipy)
    q_num, q_den = butterworth_qf(order, cutoff, TS)
    for f in [0.0, 0.3 * cutoff, cutoff, 3 * cutoff, 10 * cutoff]:
        ours, ref = freq(d["q_f_num"], d["q_f_den"], f), freq(q_num, q_den, f)
        assert abs(ours - ref) < 1e-9, f"Q_f at {f} Hz: {ours} vs scipy Butterworth {ref}"
    # F_u = B_n Q_d: unit DC gain, <= 0.1 (-20 dB) at 3x the cut-off, -3 dB near the cut-off
    f_u_num, f_u_den = d["f_u_num"], d["f_u_den"]
    # (num(1)/den(1) from the stored coefficients: den(1) ~ (2 pi f_c Ts)^3 is a sum of O(1)
    # terms that cancel, so the stored coefficients' rounding, eps * sum |den_k| each, is
    # amplified by sum |den_k| / |den(1)|: 3.5e-11 off at 2 Hz, against a bound of 1e-9)
    dc = math.fsum(f_u_num) / math.fsum(f_u_den)
    rounding = 16 * sys.float_info.epsilon * sum(abs(c) for c in f_u_den) / abs(math.fsum(f_u_den))
    assert abs(dc - 1) <= max(1e-12, rounding), f"F_u(1) = {dc!r} (|F_u(1) - 1| = {abs(dc - 1):.2e})"
    at3 = abs(freq(f_u_num, f_u_den, 3 * cutoff))
    assert at3 <= 0.1, f"|F_u| at 3 x {cutoff} Hz = {at3:.4f} ({20 * np.log10(at3):.1f} dB) > 0.1"
    at_fc = abs(freq(f_u_num, f_u_den, cutoff))
    assert abs(at_fc - 2**-0.5) < 0.01, f"|F_u({cutoff} Hz)| = {at_fc}"
    # F_u = Q_d B_n and F_y = Q_d A_n (cross-multiplied)
    for what, f_num, f_den, plant_poly in [("F_u", f_u_num, f_u_den, d["b"]), ("F_y", d["f_y_num"], d["f_y_den"], d["a"])]:
        lhs = zmul(f_num, d["q_d_den"])
        rhs = zmul(d["q_d_num"], plant_poly, f_den)
        n = max(len(lhs), len(rhs))
        err = np.max(np.abs(pad_to(lhs, n) - pad_to(rhs, n))) / np.max(np.abs(rhs))
        assert err < 1e-10, f"{what} != Q_d x plant polynomial: {err:.2e}"
    # F_u keeps the plant's delay (no algebraic loop)
    assert f_u_num[0] == 0.0
    print(f"default Q_f order {order}, cut-off {cutoff} Hz: |F_u| at {3 * cutoff} Hz = {at3:.4f} "
          f"({20 * np.log10(at3):.1f} dB), F_u(1) - 1 = {dc - 1:.1e}")


STABILITY_CASES = [
    ("lab9 joint 1", joint(), 1e-3),
    ("lab9 wrist", joint(100**2 * 5e-6, 100**2 * 3e-6, 0.03, 100), 1e-3),
    ("1/s^3", continuous([1.0], [1, 0, 0, 0]), 1e-3),
    ("cancelable zero (s+50)/(s(s+1)(s+10))", continuous([1, 50], [1, 11, 10, 0]), 1e-2),
    ("(2-s)/((s+3)(s+5))", continuous([-1, 2], [1, 8, 15]), 1e-2),
]


@pytest.mark.parametrize("case", STABILITY_CASES, ids=[c[0] for c in STABILITY_CASES])
@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_observer_filters_are_stable_with_unit_dc_gain(case, order):
    name, plant, ts = case
    for cutoff in [0.02 / ts, 0.2 / ts]:
        d = design(plant=plant, sample_time=ts, q_filter_order=order, q_filter_cutoff_hz=cutoff)
        for what in ["f_y", "f_u", "q_d"]:
            den = d[f"{what}_den"]
            assert den[0] == 1.0, f"{name}: {what} is not causal"
            radius = np.max(np.abs(np.roots(den)))
            assert radius < 1.0, f"{name}, order {order}, {cutoff} Hz: {what} has a pole of modulus {radius}"
        dc = math.fsum(d["f_u_num"]) / math.fsum(d["f_u_den"])
        tol = dc_tolerance(d["f_u_num"], d["f_u_den"])
        assert abs(dc - 1) <= tol, f"{name}, order {order}, {cutoff} Hz: F_u(1) = {dc!r}, allowed {tol:.1e}"


def test_non_minimum_phase_zero_gives_an_all_pass():
    """|F_u| = |Q_f| on the unit circle where B_n's only non-cancelable zero is outside it
    (B_n Q_d = z^-d (B-/B-*) Q_f, (53)); for 1/s^3 the second ZOH zero, -0.268, is
    non-cancelable (on the negative real axis) but inside, so the design replaces it by its
    DC gain and |F_u| = |Q_f| |1 + 0.268 z^-1| / 1.268, the all-pass being the rest.
    Q_f here is the scipy-built Butterworth, the zeros numpy's roots of the ZOH numerator."""
    freqs = np.linspace(0.5, 400.0, 37)
    # (2 - s)/((s+3)(s+5)) at 10 ms: one ZOH zero, at ~exp(0.02) > 1
    d = design(plant=continuous([-1, 2], [1, 8, 15]), sample_time=1e-2, q_filter_order=2, q_filter_cutoff_hz=3.0)
    zeros = np.roots(d["plant_num"][1:])
    assert len(zeros) == 1 and zeros[0].real > 1.0, zeros
    worst = 0.0
    for f in freqs * 0.1:
        fu, qf = abs(freq(d["f_u_num"], d["f_u_den"], f, 1e-2)), abs(freq(*butterworth_qf(2, 3.0, 1e-2), f, 1e-2))
        worst = max(worst, abs(fu - qf) / qf)
    assert worst < 1e-9, f"(2-s)/((s+3)(s+5)): max | |F_u| - |Q_f| | / |Q_f| = {worst:.2e}"
    # 1/s^3 at 1 ms
    d = design(plant=continuous([1.0], [1, 0, 0, 0]), sample_time=1e-3, q_filter_order=3, q_filter_cutoff_hz=20.0)
    zeros = np.roots(d["plant_num"][1:])
    outside, inside = [z for z in zeros if abs(z) > 1], [z for z in zeros if abs(z) < 1]
    assert len(outside) == len(inside) == 1 and abs(outside[0].real + 2 + math.sqrt(3)) < 1e-6, zeros
    zin = inside[0].real
    worst = 0.0
    for f in freqs:
        z = np.exp(2j * np.pi * f * TS)
        fu = abs(freq(d["f_u_num"], d["f_u_den"], f))
        expected = abs(freq(*butterworth_qf(3, 20.0, TS), f)) * abs(1 - zin / z) / (1 - zin)
        worst = max(worst, abs(fu - expected) / expected)
    assert worst < 1e-9, f"1/s^3: |F_u| vs |Q_f| |1 - z_in z^-1| / (1 - z_in): relative error {worst:.2e}"


# --------------------------------------------------------------------------------------
# The FMU: files, instances, and one-sample-per-step driving


def joint_dob_path() -> Path:
    return packaged_fmu("joint_dob.fmu")


class JointDobFmu(ExtractedFmu):
    """An extracted joint_dob.fmu (enough of support.fmi.Fmu's interface for support.fmi.Dut)."""

    def __init__(self, unzipdir, md):
        super().__init__(unzipdir, md)
        self.inputs = [self.vr[f"{n}[{i}]"] for n in ["q_ref", "dq_ref", "tau_ff", "q_meas"] for i in range(1, 10)]
        self.outputs = [self.vr[f"{n}[{i}]"] for n in ["i_cmd", "d_hat", "servo_u"] for i in range(1, 10)]

    def start(self, name: str) -> float:
        return float(self.var[name].start)


@pytest.fixture(scope="module")
def jd(tmp_path_factory) -> JointDobFmu:
    return extract(joint_dob_path(), tmp_path_factory.mktemp("joint_dob"), JointDobFmu)


@pytest.fixture(scope="module")
def jd_slave(jd):
    return jd.slave()


@pytest.fixture
def make_jd(jd, jd_slave):
    yield from instances(jd, jd_slave)


def set_parameters(dut: Dut, params: dict) -> list[int]:
    """Sets name -> value by the variable's type; returns the statuses."""
    return [dut.set_value(name, value) for name, value in params.items()]


def per_channel(name: str, values) -> dict:
    return {f"{name}[{i + 1}]": v for i, v in enumerate(values)}


class Instance:
    """An initialised joint_dob instance, stepped with all nine channels' inputs."""

    def __init__(self, dut: Dut, params: dict, q_meas0=None):
        self.dut, self.fmu = dut, dut.fmu
        for name, s in zip(params, set_parameters(dut, params)):
            dut.must(s, f"setting {name}")
        dut.must(dut.setup(0.0), "fmi2SetupExperiment")
        dut.must(dut.enter_init(), "fmi2EnterInitializationMode")
        if q_meas0 is not None:
            dut.must(dut.set_real(self.fmu.inputs[27:], list(map(float, q_meas0))), "initial q_meas")
        dut.must(dut.exit_init(), "fmi2ExitInitializationMode")
        self.t = 0.0
        self._in_vr = (C.c_uint * 36)(*self.fmu.inputs)
        self._out_vr = (C.c_uint * 27)(*self.fmu.outputs)
        self._out = (C.c_double * 27)()
        self._zero = np.zeros(CHANNELS)
        self.f = dut.f

    def step(self, q_meas, q_ref=None, tau_ff=None, dq_ref=None, h=TS) -> np.ndarray:
        """Sets the inputs, makes one step; returns [i_cmd, d_hat, servo_u] (3 x 9)."""
        z = self._zero
        values = np.concatenate([
            z if q_ref is None else np.broadcast_to(q_ref, (CHANNELS,)),
            z if dq_ref is None else np.broadcast_to(dq_ref, (CHANNELS,)),
            z if tau_ff is None else np.broadcast_to(tau_ff, (CHANNELS,)),
            np.broadcast_to(q_meas, (CHANNELS,)),
        ])
        c = self.dut.c
        s = self.f["fmi2SetReal"](c, self._in_vr, 36, (C.c_double * 36)(*values))
        assert s == OK, self.dut.messages()
        s = self.f["fmi2DoStep"](c, self.t, h, 1)
        assert s == OK, f"fmi2DoStep at {self.t}: {s}\n{self.dut.messages()}"
        self.t += h
        s = self.f["fmi2GetReal"](c, self._out_vr, 27, self._out)
        assert s == OK
        return np.frombuffer(bytes(self._out), dtype=float).reshape(3, CHANNELS).copy()


# --------------------------------------------------------------------------------------
# The simulated joint (motor side, reflected to joint units, as the FMU's q_meas)


class SimulatedJoint:
    """J theta'' = K_t N i - b theta' - tau_c tanh(theta'/0.01) - tau_load(t), vectorised
    over channels, RK4 at 1e-4 s inside each 1 ms step with the current held (ZOH)."""

    def __init__(self, inertia, viscous, kt_n, coulomb, theta0=0.0):
        self.j = np.asarray(inertia, dtype=float)
        self.b = np.asarray(viscous, dtype=float)
        self.k = np.asarray(kt_n, dtype=float)
        self.c = np.asarray(coulomb, dtype=float)
        self.theta = np.zeros_like(self.j) + theta0
        self.omega = np.zeros_like(self.j)

    def _acc(self, omega, current, load):
        return (self.k * current - self.b * omega - self.c * np.tanh(omega / V_COULOMB) - load) / self.j

    def advance(self, current, t0, load=None, h=TS, substeps=10):
        dt = h / substeps
        th, om = self.theta, self.omega
        no_load = np.zeros_like(self.j)
        for n in range(substeps):
            t = t0 + n * dt
            l0 = no_load if load is None else load(t)
            lm = no_load if load is None else load(t + dt / 2)
            l1 = no_load if load is None else load(t + dt)
            k1x, k1v = om, self._acc(om, current, l0)
            k2x, k2v = om + dt / 2 * k1v, self._acc(om + dt / 2 * k1v, current, lm)
            k3x, k3v = om + dt / 2 * k2v, self._acc(om + dt / 2 * k2v, current, lm)
            k4x, k4v = om + dt * k3v, self._acc(om + dt * k3v, current, l1)
            th = th + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
            om = om + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        self.theta, self.omega = th, om


def lab9_channels():
    """Nominal J_n, b_n, K_t N, i_max of the nine channels (the FMU's start values, which
    come from lab9's drives) and the joint-side Coulomb torque N tau_c,motor."""
    inertia = np.array([d["gear_ratio"] ** 2 * d["rotor_inertia"] for d in DRIVES])
    viscous = np.array([d["gear_ratio"] ** 2 * d["viscous_friction"] for d in DRIVES])
    kt_n = np.array([d["torque_constant"] * d["gear_ratio"] for d in DRIVES])
    i_max = np.array([d["max_current"] for d in DRIVES])
    coulomb = np.array([d["gear_ratio"] * d["coulomb_friction"] for d in DRIVES])
    return inertia, viscous, kt_n, i_max, coulomb


# --------------------------------------------------------------------------------------
# 4. Disturbance rejection in closed loop with the simulated joint

LOAD_STEP_TIME = 0.5
LOAD_FRACTION = 0.1  # of each joint's peak torque K_t N i_max
# Q_f cut-offs of the nine channels in the load-step runs: each lab9 drive (joints 1-3,
# 4-6, 7-9 share one) at the default 20 Hz and at 40 and 60 Hz
STEP_CUTOFFS = [20.0, 40.0, 60.0] * 3


def load_step_run(make_jd, enable_dob: bool, seconds=3.0):
    """The nine lab9 channels (nominal models from the arm), each closed around its joint
    with J_true = 1.3 J_n and Coulomb friction, q_ref = q(0) = 0.2 rad, and a load step of
    10 % of the joint's peak torque at 0.5 s. Returns (t, error, i_cmd, d_hat, load)."""
    inertia, viscous, kt_n, i_max, coulomb = lab9_channels()
    load = LOAD_FRACTION * kt_n * i_max
    q0 = 0.2
    plant = SimulatedJoint(INERTIA_ERROR * inertia, viscous, kt_n, coulomb, theta0=q0)
    # (the rigid simulated joint is not the arm's flexible one, whose margins
    # tests/test_joint_margins.py checks; nor are these cut-offs the shipped ones)
    params = {"enable_dob": enable_dob, "enforce_margins": False, **mechanics_parameters(),
              **per_channel("qf_cutoff", STEP_CUTOFFS)}
    inst = Instance(make_jd(), params, q_meas0=np.full(CHANNELS, q0))
    steps = int(round(seconds / TS))
    error = np.empty((steps, CHANNELS))
    current = np.empty((steps, CHANNELS))
    estimate = np.empty((steps, CHANNELS))
    on = lambda t: load * (t >= LOAD_STEP_TIME)  # noqa: E731
    for k in range(steps):
        t = k * TS
        error[k] = plant.theta - q0
        out = inst.step(q_meas=plant.theta, q_ref=q0)
        current[k], estimate[k] = out[0], out[1]
        plant.advance(out[0], t, on)
    return np.arange(steps) * TS, error, current, estimate, load


def slowest_pole_at_rest(ch: int, cutoff: float, enable_dob: bool) -> float:
    """Largest closed-loop pole modulus of channel ch's loop linearised at rest, where the
    friction tanh(w/0.01) acts as the viscous coefficient tau_c/0.01 (for the wrist 500 times
    b_n): (Dq - Nq B) R Ap + (Dq S + Nq A R) Bp with the DOB (Q_d = Nq/Dq), R Ap + S Bp
    without, Bp/Ap the ZOH of K_t N / (s (1.3 J_n s + b_n + tau_c/0.01)) from scipy."""
    inertia, viscous, kt_n, _, coulomb = lab9_channels()
    n = DRIVES[ch]["gear_ratio"]
    d = design(plant=joint(inertia[ch], viscous[ch], kt_n[ch] / n, n), q_filter_cutoff_hz=cutoff)
    bp, ap, _ = scipy.signal.cont2discrete(
        ([kt_n[ch]], [INERTIA_ERROR * inertia[ch], viscous[ch] + coulomb[ch] / V_COULOMB, 0.0]), TS, method="zoh"
    )
    bp = np.ravel(bp)
    a, b, r, s, nq, dq = d["a"], d["b"], d["r"], d["s"], d["q_d_num"], d["q_d_den"]
    if enable_dob:
        char = zsum(zmul(zsum(dq, -zmul(nq, b)), r, ap), zmul(zsum(zmul(dq, s), zmul(nq, a, r)), bp))
    else:
        char = zsum(zmul(r, ap), zmul(s, bp))
    return float(np.max(np.abs(np.roots(char))))


def test_load_step_is_rejected_and_faster_with_the_dob(make_jd):
    t, e_dob, i_dob, d_dob, load = load_step_run(make_jd, True)
    _, e_servo, i_servo, _, _ = load_step_run(make_jd, False)
    _, _, kt_n, _, _ = lab9_channels()
    after = t >= LOAD_STEP_TIME
    tail = t >= t[-1] - 0.2
    lines, failures = [], []
    ratios = {}
    for ch in range(CHANNELS):
        cutoff = STEP_CUTOFFS[ch]
        row = f"ch {ch + 1} ({cutoff:.0f} Hz, load {load[ch]:.2f} N m):"
        for label, e, dob in [("DOB", e_dob, True), ("servo only", e_servo, False)]:
            peak_at = int(np.argmax(np.abs(e[:, ch])))
            peak = abs(e[peak_at, ch])
            end = np.max(np.abs(e[tail, ch]))
            # (a) the error goes to zero: below 1e-4 rad per N m of load, and at least as fast
            # as the slowest pole of the loop linearised at rest allows (10 x its decay since
            # the peak: the linear modes excited by the transient decay no slower than that)
            rho = slowest_pole_at_rest(ch, cutoff, dob)
            # (not below the round-off floor of a 0.2 rad angle, 1e-12 rad)
            decay_bound = max(10 * peak * rho ** (np.argmax(tail) - peak_at), 1e-12)
            row += f" {label}: peak {peak:.3e} rad, last 0.2 s {end:.2e} rad (bound {min(1e-4 * load[ch], decay_bound):.1e});"
            if not (end < 1e-4 * load[ch] and end < decay_bound):
                failures.append(f"ch {ch + 1} {label}: |e| = {end:.3e} in the last 0.2 s")
        peak_dob = np.max(np.abs(e_dob[after, ch]))
        peak_servo = np.max(np.abs(e_servo[after, ch]))
        ratios[ch] = peak_servo / peak_dob
        row += f" peak ratio {ratios[ch]:.2f}"
        lines.append(row)
        # the applied current carries the load, and d_hat (N m) has estimated it: -load
        # (to 1 %: the wrist's slow mode at 20 Hz, tau = 0.63 s, still leaves 0.3 %)
        for label, i in [("DOB", i_dob), ("servo only", i_servo)]:
            if abs(i[-1, ch] * kt_n[ch] - load[ch]) > 1e-2 * load[ch]:
                failures.append(f"ch {ch + 1} {label}: final torque {i[-1, ch] * kt_n[ch]} vs load {load[ch]}")
        if abs(d_dob[-1, ch] + load[ch]) > 1e-2 * load[ch]:
            failures.append(f"ch {ch + 1}: final d_hat {d_dob[-1, ch]} vs -load {-load[ch]}")
    report = "\n".join(lines)
    print(report)
    assert not failures, "\n".join(failures) + "\n" + report
    # (b) the peak error after the step: 2x smaller with the default 20 Hz Q_f, 3.4x with
    # 40 Hz, 4.6x with 60 Hz (measured, the same for the three drives)
    minimum = {20.0: 1.8, 40.0: 3.0, 60.0: 4.0}
    for ch in range(CHANNELS):
        assert ratios[ch] >= minimum[STEP_CUTOFFS[ch]], f"ch {ch + 1}: peak ratio {ratios[ch]:.2f}\n{report}"
    for group in range(3):
        r = [ratios[3 * group + k] for k in range(3)]
        assert r[0] < r[1] < r[2], f"peak ratio not increasing with the cut-off: {r}\n{report}"


SWEEP_FACTORS = [1 / 40, 1 / 20, 1 / 10, 1 / 5, 1 / 3, 1 / 2, 1.0, 2.0, 3.0]  # x the Q_f cut-off
SWEEP_LOAD = 5.0  # N m amplitude (0.31 A of the 6 A limit at joint 1)


def joint1_everywhere() -> dict:
    """All nine channels with lab9 joint 1's nominal model and the mechanics design. Channels
    2-9 then drive joints whose rotors and gears are not joint 1's, so the margins on the
    arm's real joints (tests/test_joint_margins.py) are not asked of them."""
    params = {"enforce_margins": False, **mechanics_parameters()}
    for name, value in [("J_n", J1), ("b_n", B1), ("K_t", KT1), ("N", N1), ("i_max", DRIVES[0]["max_current"])]:
        params.update(per_channel(name, [value] * CHANNELS))
    return params


def sine_load_run(make_jd, enable_dob: bool, freqs, seconds=3.0):
    """Channel k closed around the linear joint (J_true = 1.3 J_n, no Coulomb term: a gain
    needs a linear plant) with a load torque 5 sin(2 pi f_k t). Exact integration: the load
    generator (c, s) = (cos, sin)(W t) is part of the state, and [theta, w, c, s] over one
    1 ms step with the current held is exp of the augmented matrix (scipy.linalg.expm)."""
    kt_n = KT1 * N1
    j, b = INERTIA_ERROR * J1, B1
    phi, gamma = [], []
    for f in freqs:
        w = 2 * np.pi * f
        m = np.zeros((5, 5))
        m[0, 1] = 1.0
        m[1, 1], m[1, 3], m[1, 4] = -b / j, -SWEEP_LOAD / j, kt_n / j
        m[2, 3], m[3, 2] = -w, w
        e = scipy.linalg.expm(m * TS)
        phi.append(e[:4, :4])
        gamma.append(e[:4, 4])
    phi, gamma = np.array(phi), np.array(gamma)
    x = np.zeros((CHANNELS, 4))
    x[:, 2] = 1.0
    inst = Instance(make_jd(), {**joint1_everywhere(), "enable_dob": enable_dob})
    steps = int(round(seconds / TS))
    theta = np.empty((steps, CHANNELS))
    for k in range(steps):
        theta[k] = x[:, 0]
        out = inst.step(q_meas=x[:, 0], q_ref=0.0)
        assert np.all(np.abs(out[0]) < DRIVES[0]["max_current"]), "the sweep must stay linear"
        x = np.einsum("kij,kj->ki", phi, x) + gamma * out[0][:, None]
    return np.arange(steps) * TS, theta


def fitted_amplitude(t, y, f) -> float:
    w = 2 * np.pi * f
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return float(np.hypot(coef[0], coef[1]))


def predicted_load_gain(d: dict, f: float, enable_dob: bool) -> float:
    """|angle / load torque| at f of the sampled loop: the load's sampled steady-state
    response P(jW) = 1/(J_true (jW)^2 + b jW) divided by the sensitivity 1 + G_p C, with G_p
    the ZOH of the true joint (scipy) and C = S/R, or with the DOB
    (S/R + F_y)/(1 - F_u) (from u = S/R (-y) - d_hat, d_hat = F_y y - F_u u)."""
    j, b = INERTIA_ERROR * J1, B1
    bp, ap, _ = scipy.signal.cont2discrete(([KT1 * N1], [j, b, 0.0]), TS, method="zoh")
    z = np.exp(2j * np.pi * f * TS)
    gp = zeval(np.ravel(bp), z) / zeval(ap, z)
    c = zeval(d["s"], z) / zeval(d["r"], z)
    if enable_dob:
        fy = zeval(d["f_y_num"], z) / zeval(d["f_y_den"], z)
        fu = zeval(d["f_u_num"], z) / zeval(d["f_u_den"], z)
        c = (c + fy) / (1 - fu)
    w = 2 * np.pi * f
    return abs(1 / (j * (1j * w) ** 2 + b * 1j * w)) / abs(1 + gp * c)


def test_sine_sweep_of_the_load_to_angle_gain(make_jd, jd):
    cutoff = MECHANICS_QF_CUTOFF
    freqs = [cutoff * k for k in SWEEP_FACTORS]
    d = design(plant=joint(), q_filter_cutoff_hz=cutoff, q_filter_order=int(jd.start("qf_order[1]")), **MECHANICS_SERVO)
    gains = {}
    lines = []
    worst = 0.0
    for dob in [True, False]:
        t, theta = sine_load_run(make_jd, dob, freqs)
        window = t >= 1.0  # the slowest closed-loop pole (0.98) has decayed by e^-20
        for ch, f in enumerate(freqs):
            measured = fitted_amplitude(t[window], theta[window, ch], f) / SWEEP_LOAD
            predicted = predicted_load_gain(d, f, dob)
            gains[dob, f] = measured
            worst = max(worst, abs(measured - predicted) / predicted)
            # (exact integration and a linear loop: equal to the fit's round-off, 1e-10)
            assert abs(measured - predicted) <= 1e-6 * predicted, (
                f"DOB {dob}, {f} Hz: measured |angle/load| {measured:.6e} vs predicted {predicted:.6e}"
            )
    for f in freqs:
        lines.append(
            f"{f:6.2f} Hz: {gains[True, f]:.3e} (DOB) vs {gains[False, f]:.3e} rad/(N m): "
            f"{20 * np.log10(gains[True, f] / gains[False, f]):+6.1f} dB"
        )
    lines.append(f"largest relative difference to the linear prediction: {worst:.1e}")
    report = "\n".join(lines)
    print(report)
    improvement = {k: -20 * np.log10(gains[True, f] / gains[False, f]) for k, f in zip(SWEEP_FACTORS, freqs)}
    # At f_c/10 a Butterworth Q_f of order 3 leaves |1 - B_n Q_d| ~ 2 f/f_c = 0.2 (-14 dB),
    # which bounds what the DOB can add to the servo: 13.3 dB measured and predicted; 20 dB
    # take f_c/20 (19.2 dB) or less (25.2 dB at f_c/40), as 1 - Q_f grows as f.
    assert improvement[1 / 10] >= 12.0, report
    assert improvement[1 / 20] >= 18.0 and improvement[1 / 40] >= 20.0, report
    # the improvement grows toward DC (by ~6 dB per octave)
    assert improvement[1 / 40] > improvement[1 / 20] > improvement[1 / 10] > improvement[1 / 5], report


# --------------------------------------------------------------------------------------
# 5. Measurement noise to current command (open loop: inputs driven by the test)

NOISE_FACTORS = [3, 4, 5, 6, 8, 10, 12, 15, 20]  # x the Q_f cut-off, one per channel
NOISE_AMPLITUDE = 1e-4  # rad


def predicted_noise_filter(d: dict, enable_dob: bool, enable_servo: bool):
    """(num, den) of i_cmd / q_meas with q_ref = 0 and no saturation, in z^-1:
    servo v = -S/R y; observer d_hat = F_y y - F_u i (F_y = Ny/Dy, F_u = Nu/Du);
    i = v - d_hat, so i (1 - F_u) = -(S/R + F_y) y."""
    s, r = d["s"], d["r"]
    ny, dy, nu, du = d["f_y_num"], d["f_y_den"], d["f_u_num"], d["f_u_den"]
    if enable_dob and enable_servo:
        return -zmul(zsum(zmul(s, dy), zmul(ny, r)), du), zmul(r, dy, zsum(du, -nu))
    if enable_dob:
        return -zmul(ny, du), zmul(dy, zsum(du, -nu))
    return -np.asarray(s), np.asarray(r)


@pytest.mark.parametrize("flags", [(True, True), (True, False), (False, True)], ids=["dob+servo", "dob", "servo"])
def test_noise_to_current_gain_is_the_designed_one(make_jd, jd, flags):
    enable_dob, enable_servo = flags
    cutoff = MECHANICS_QF_CUTOFF
    freqs = np.array([cutoff * k for k in NOISE_FACTORS])
    d = design(plant=joint(), q_filter_cutoff_hz=cutoff, q_filter_order=int(jd.start("qf_order[1]")), **MECHANICS_SERVO)
    inst = Instance(make_jd(), {**joint1_everywhere(), "enable_dob": enable_dob, "enable_servo": enable_servo})
    steps = 1000
    t = np.arange(steps) * TS
    y = NOISE_AMPLITUDE * np.sin(2 * np.pi * freqs[None, :] * t[:, None])
    i_cmd = np.array([inst.step(q_meas=y[k], q_ref=0.0)[0] for k in range(steps)])
    assert np.max(np.abs(i_cmd)) < DRIVES[0]["max_current"], "must stay linear"
    num, den = predicted_noise_filter(d, enable_dob, enable_servo)
    # the whole trace (transient included) against the design's filters, cascaded as in the
    # derivation (the expanded num/den of order 11 in direct form loses ~1e-5 to round-off)
    lf = lambda b, a, x: scipy.signal.lfilter(b, a, x, axis=0)  # noqa: E731
    w = np.zeros_like(y)
    if enable_servo:
        w -= lf(d["s"], d["r"], y)
    if enable_dob:
        w -= lf(d["f_y_num"], d["f_y_den"], y)
        w = lf(d["f_u_den"], zsum(d["f_u_den"], -d["f_u_num"]), w)
    expected = w
    trace_err = np.max(np.abs(i_cmd - expected)) / np.max(np.abs(expected))
    lines = [f"dob={enable_dob} servo={enable_servo}: i_cmd trace vs the design's filters: {trace_err:.1e} (relative)"]
    # and the steady-state gain at each frequency (fit over the last half second, with a
    # quadratic for the integrators' drift) against |H(e^jwTs)|
    window = t >= 0.5
    tw = t[window] - t[window][0]
    for ch, f in enumerate(freqs):
        omega = 2 * np.pi * f
        basis = np.column_stack([np.sin(omega * t[window]), np.cos(omega * t[window]), np.ones_like(tw), tw, tw**2])
        coef, *_ = np.linalg.lstsq(basis, i_cmd[window, ch], rcond=None)
        measured = np.hypot(coef[0], coef[1]) / NOISE_AMPLITUDE
        predicted = abs(freq(num, den, f))
        lines.append(
            f"  {f:5.0f} Hz: |i_cmd/q_meas| = {measured:9.3f} A/rad, design {predicted:9.3f} A/rad "
            f"({measured / predicted - 1:+.1e})"
        )
        assert abs(measured - predicted) <= 1e-6 * predicted, "\n".join(lines)
    print("\n".join(lines))
    assert trace_err < 1e-8, "\n".join(lines)


# --------------------------------------------------------------------------------------
# 6. Channel independence

# nine different channels: (J_n, b_n, K_t, N, i_max, qf_order, qf_cutoff, servo_bandwidth,
# servo_damping, observer_pole)
NINE = [
    (0.8448, 0.256, 0.1, 160, 6.0, 3, 20.0, 4.0, 0.9, 20.0),
    (0.05, 0.02, 0.1, 100, 5.0, 1, 10.0, 2.0, 0.7, 12.0),
    (2.0, 0.3, 0.08, 160, 4.0, 2, 35.0, 6.0, 1.0, 30.0),
    (0.2592, 0.0864, 0.06, 120, 5.0, 4, 15.0, 3.0, 1.4, 18.0),
    (0.05, 0.03, 0.03, 100, 3.0, 3, 60.0, 8.0, 0.6, 40.0),
    (1.2, 0.0, 0.1, 160, 2.0, 2, 5.0, 1.0, 0.8, 8.0),
    (0.4, 1.0, 0.2, 120, 6.0, 3, 45.0, 5.0, 0.9, 25.0),
    (0.1, 0.05, 0.05, 50, 1.0, 1, 80.0, 10.0, 0.75, 50.0),
    (3.0, 0.5, 0.12, 200, 8.0, 4, 25.0, 2.5, 1.1, 15.0),
]
FIELDS = ["J_n", "b_n", "K_t", "N", "i_max", "qf_order", "qf_cutoff", "servo_bandwidth", "servo_damping", "observer_pole"]


def nine_params(order) -> dict:
    """Channel slot k gets the parameters of NINE[order[k]] (nominal models that are not the
    arm's joints, so without the margins on them)."""
    params = {"enforce_margins": False}
    for f, name in enumerate(FIELDS):
        params.update(per_channel(name, [NINE[order[k]][f] for k in range(CHANNELS)]))
    return params


def channel_inputs(steps=300, seed=5):
    """Per channel (steps x 9 each): q_ref steps, dq_ref, tau_ff and q_meas signals."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps)[:, None] * TS
    phase = rng.uniform(0, 2 * np.pi, (4, CHANNELS))
    q_ref = np.where(t >= rng.uniform(0.01, 0.1, CHANNELS), rng.uniform(-0.02, 0.02, CHANNELS), 0.0)
    dq_ref = 0.2 * np.sin(2 * np.pi * 3 * t + phase[0])
    tau_ff = rng.uniform(-2, 2, CHANNELS) * np.sin(2 * np.pi * 5 * t + phase[1])
    q_meas = 0.01 * np.sin(2 * np.pi * 2 * t + phase[2]) + 1e-5 * rng.standard_normal((steps, CHANNELS))
    return q_ref, dq_ref, tau_ff, q_meas


def run_open_loop(make_jd, params, inputs, mask=None) -> np.ndarray:
    """All outputs of a run, steps x [i_cmd, d_hat, servo_u] x 9 (the inputs of channels
    outside mask held at 0)."""
    q_ref, dq_ref, tau_ff, q_meas = inputs
    m = np.ones(CHANNELS) if mask is None else mask
    inst = Instance(make_jd(), params)
    out = [inst.step(q_meas=q_meas[k] * m, q_ref=q_ref[k] * m, tau_ff=tau_ff[k] * m, dq_ref=dq_ref[k] * m)
           for k in range(len(q_ref))]
    return np.array(out)  # steps x 3 x 9


def test_channels_are_independent_and_slot_invariant(make_jd):
    identity = list(range(CHANNELS))
    inputs = channel_inputs()
    all_on = run_open_loop(make_jd, nine_params(identity), inputs)
    silent = run_open_loop(make_jd, nine_params(identity), inputs, mask=np.zeros(CHANNELS))
    assert np.all(silent == 0.0), "channels at rest at 0 must command nothing"
    assert np.all(np.abs(all_on[:, 0, :]) <= np.array([p[4] for p in NINE])), "i_cmd beyond i_max"
    # the run exercises every channel (saturation included in some)
    assert np.all(np.max(np.abs(all_on[:, 0, :]), axis=0) > 1e-3)
    saturated = [k + 1 for k in range(CHANNELS) if np.any(np.abs(all_on[:, 0, k]) == NINE[k][4])]
    assert 0 < len(saturated) < CHANNELS, f"want saturated and linear channels, saturated: {saturated}"
    for k in range(CHANNELS):
        mask = np.zeros(CHANNELS)
        mask[k] = 1.0
        alone = run_open_loop(make_jd, nine_params(identity), inputs, mask)
        assert alone[:, :, k].tobytes() == all_on[:, :, k].tobytes(), (
            f"channel {k + 1} alone differs from channel {k + 1} among nine excited ones: "
            f"max diff {np.max(np.abs(alone[:, :, k] - all_on[:, :, k])):.3e}"
        )
        others = np.delete(alone, k, axis=2)
        assert np.all(others == 0.0), f"exciting channel {k + 1} moved channel(s) {np.nonzero(np.any(others != 0, axis=(0, 1)))}"
    # the same channels in other slots (reversed, and rotated by 4): traces move with them
    for order in [identity[::-1], identity[4:] + identity[:4]]:
        moved_inputs = tuple(x[:, order] for x in inputs)
        moved = run_open_loop(make_jd, nine_params(order), moved_inputs)
        for slot, source in enumerate(order):
            assert moved[:, :, slot].tobytes() == all_on[:, :, source].tobytes(), (
                f"channel {source + 1}'s parameters and inputs in slot {slot + 1} give a different trace"
            )
    print(f"nine channels independent and slot-invariant (bit-identical); saturated channels: {saturated}")


# --------------------------------------------------------------------------------------
# 7. Saturation and anti-windup

# A: 16 N m at joint 1 (a sixth of its drive's peak torque), and a step for which the linear
# servo would ask T[0] r = 6.5 A at once. (Much longer saturation, e.g. 1 rad at 0.5 A,
# overshoots by 35 % even with the anti-windup form: the 4 Hz servo starts braking ~0.2 rad
# before the target, while at 6.5 rad/s^2 the joint needs 0.5 rad to stop; that is the rate
# limit, not windup, and no anti-windup scheme removes it.)
SAT_I_MAX = 1.0
SAT_STEP = 0.2  # rad


class Reimplementation:
    """The channel in numpy from the probe's polynomials: d_hat = clamp(F_y y - F_u i,
    +-2 i_max), i = clamp(v - d_hat, +-i_max), and the servo either in Astrom's
    anti-windup form A_o v = T r - S y + (A_o - R) u_s (u_s = i + d_hat, the servo's share of
    what was applied; A_o = T / T[0] since T = A_o S(1)/A_o(1)) or plainly R v = T r - S y,
    whose integrator then winds up while i sits on the rail."""

    def __init__(self, d, i_max, anti_windup):
        self.t, self.s, self.r = d["t"], d["s"], d["r"]
        self.a_o = d["t"] / d["t"][0]
        self.feedback = zsum(self.a_o, -self.r)
        self.ny, self.dy, self.nu, self.du = d["f_y_num"], d["f_y_den"], d["f_u_num"], d["f_u_den"]
        self.i_max, self.anti_windup = i_max, anti_windup
        n = 16
        self.hist = {k: np.zeros(n) for k in ["r", "y", "i", "us", "v", "fy", "fu"]}

    def _push(self, name, value):
        h = self.hist[name]
        h[1:] = h[:-1]
        h[0] = value

    @staticmethod
    def _dot(c, h):
        return float(np.dot(c, h[: len(c)]))

    def step(self, r, y):
        h = self.hist
        self._push("r", r)
        self._push("y", y)
        # F_y on y(k..), F_u on the applied current i(k-1..) (F_u[0] = 0)
        fy = self._dot(self.ny, h["y"]) - self._dot(self.dy[1:], h["fy"][: len(self.dy) - 1])
        shifted_i = np.concatenate([[0.0], h["i"][:-1]])
        fu = self._dot(self.nu, shifted_i) - self._dot(self.du[1:], h["fu"][: len(self.du) - 1])
        self._push("fy", fy)
        self._push("fu", fu)
        d_hat = min(max(fy - fu, -2 * self.i_max), 2 * self.i_max)
        drive = self._dot(self.t, h["r"]) - self._dot(self.s, h["y"])
        if self.anti_windup:
            shifted_us = np.concatenate([[0.0], h["us"][:-1]])
            drive += self._dot(self.feedback, shifted_us)
            v = drive - self._dot(self.a_o[1:], h["v"][: len(self.a_o) - 1])
        else:
            v = drive - self._dot(self.r[1:], h["v"][: len(self.r) - 1])
        self._push("v", v)
        i = min(max(v - d_hat, -self.i_max), self.i_max)
        self._push("i", i)
        self._push("us", i + d_hat)
        return i


def saturated_step_run(controller, seconds=2.0):
    """Channel 1 (lab9 joint 1, i_max = 1 A) closed around the joint of test 4 (J_true =
    1.3 J_n, Coulomb friction, no load) for a 0.2 rad step of q_ref. controller(y) -> i."""
    plant = SimulatedJoint(
        np.array([INERTIA_ERROR * J1]), np.array([B1]), np.array([KT1 * N1]), np.array([N1 * DRIVES[0]["coulomb_friction"]])
    )
    steps = int(round(seconds / TS))
    q, i = np.empty(steps), np.empty(steps)
    for k in range(steps):
        q[k] = plant.theta[0]
        i[k] = controller(plant.theta[0])
        plant.advance(np.array([i[k]]), k * TS)
    return q, i


def test_saturation_and_anti_windup(make_jd, jd):
    params = {**joint1_everywhere(), **per_channel("i_max", [SAT_I_MAX] * CHANNELS)}
    inst = Instance(make_jd(), params)
    zeros = np.zeros(CHANNELS)

    def fmu_controller(y):
        return inst.step(q_meas=np.concatenate([[y], zeros[1:]]), q_ref=np.concatenate([[SAT_STEP], zeros[1:]]))[0, 0]

    q_fmu, i_fmu = saturated_step_run(fmu_controller)
    d = design(plant=joint(), i_max=SAT_I_MAX, q_filter_cutoff_hz=MECHANICS_QF_CUTOFF, **MECHANICS_SERVO)
    aw = Reimplementation(d, SAT_I_MAX, anti_windup=True)
    q_aw, i_aw = saturated_step_run(lambda y: aw.step(SAT_STEP, y))
    plain = Reimplementation(d, SAT_I_MAX, anti_windup=False)
    q_plain, i_plain = saturated_step_run(lambda y: plain.step(SAT_STEP, y))

    rail = np.abs(i_fmu) == SAT_I_MAX
    assert np.all(np.abs(i_fmu) <= SAT_I_MAX), f"|i_cmd| up to {np.max(np.abs(i_fmu))} > i_max = {SAT_I_MAX}"
    overshoot = lambda q: (np.max(q) - SAT_STEP) / SAT_STEP  # noqa: E731
    o_fmu, o_aw, o_plain = overshoot(q_fmu), overshoot(q_aw), overshoot(q_plain)
    settle = lambda q: np.max(np.nonzero(np.abs(q - SAT_STEP) > 0.01 * SAT_STEP)[0]) * TS  # noqa: E731
    report = (
        f"i_cmd on the rail for {np.sum(rail)} samples; overshoot: FMU {100 * o_fmu:.3f} % (numpy anti-windup "
        f"form {100 * o_aw:.3f} %), plain R v = T r - S y {100 * o_plain:.1f} %; within 1 %: FMU after "
        f"{settle(q_fmu):.3f} s, plain after {settle(q_plain):.3f} s; final error {q_fmu[-1] - SAT_STEP:.1e} rad; "
        f"|i_FMU - i_numpy| <= {np.max(np.abs(i_fmu - i_aw)):.1e} A"
    )
    print(report)
    assert np.sum(rail) > 100, "the test must saturate for a while\n" + report
    # the numpy re-implementation is the FMU's controller (so the comparison is like for like)
    assert np.max(np.abs(i_fmu - i_aw)) < 1e-9, report
    assert o_fmu < 0.01, report  # below 1 % overshoot (measured 0.22 %)
    assert o_plain > 10 * max(o_fmu, 0.01), report
    assert abs(q_fmu[-1] - SAT_STEP) < 1e-6, report


# --------------------------------------------------------------------------------------
# 8. Refused parameters, steps and inputs; fmpy's validation

NAN, INF = float("nan"), float("inf")

REFUSED_AT_SET = [
    ("T_s", 0.0, "below the minimum 1e-5"),
    ("T_s", -1e-3, "below the minimum 1e-5"),
    ("T_s", 1e-12, "below the minimum 1e-5"),
    ("T_s", 2.0, "above the maximum 1.0"),
    ("T_s", NAN, "NaN"),
    ("J_n[4]", 0.0, "below the minimum 1e-8"),
    ("J_n[4]", -0.5, "below the minimum 1e-8"),
    ("J_n[4]", NAN, "NaN"),
    ("qf_cutoff[3]", NAN, "NaN"),
    ("qf_cutoff[3]", -20.0, "below the minimum 0.001"),
    ("K_t[9]", INF, "inf"),
    ("qf_order[2]", 5, "above the maximum"),
    ("qf_order[2]", 0, "below the minimum"),
]


@pytest.mark.parametrize("case", REFUSED_AT_SET, ids=[f"{c[0]}={c[1]}" for c in REFUSED_AT_SET])
def test_bad_parameter_is_refused_by_the_set_call(make_jd, case):
    name, value, reason = case
    dut = make_jd()
    before = dut.core()[1]
    mark = dut.mark()
    (status,) = set_parameters(dut, {name: value})
    assert status == ERROR, f"setting {name} = {value} returned {status}\n{dut.messages(mark)}"
    function = "fmi2SetInteger" if name.startswith("qf_order") else "fmi2SetReal"
    dut.assert_logged(mark, ERROR, function, f"'{name}'", reason)
    assert dut.core() == ("error", before), "the refused value changed the instance"


def test_the_sample_time_has_a_declared_physical_range(jd):
    """From 10 us (a tenth of the fastest current loops) to 1 s (slower, no design holds a
    joint): a sample time of 1e-12 s would make every 1 ms step 1e9 samples."""
    var = jd.var["T_s"]
    assert (float(var.min), float(var.max), var.unit) == (1e-5, 1.0, "s")


REFUSED_AT_EXIT = [
    # name, value, fragments of the message (the channel and the FMI name of the parameter)
    ("qf_cutoff[3]", 250.0, ["channel 3", "qf_cutoff[3]", "half the Nyquist"]),  # = f_s/4
    ("qf_cutoff[3]", 300.0, ["channel 3", "qf_cutoff[3]"]),
    ("qf_cutoff[3]", 500.0, ["channel 3", "qf_cutoff[3]"]),  # the Nyquist frequency
    ("qf_cutoff[3]", 2000.0, ["channel 3", "qf_cutoff[3]"]),
    ("servo_bandwidth[5]", 260.0, ["channel 5", "servo_bandwidth[5]"]),
    ("nominal_tf[6]", "1 0 | 1 1", ["nominal_tf[6]", "strictly proper"]),
    ("nominal_tf[6]", "1 | x 1", ["nominal_tf[6]", "denominator"]),
    ("T_s", 0.02, ["channel 1", "qf_cutoff[1]"]),  # 20 Hz >= 1/(4 T_s) = 12.5 Hz
]


@pytest.mark.parametrize("case", REFUSED_AT_EXIT, ids=[f"{c[0]}={c[1]}" for c in REFUSED_AT_EXIT])
def test_bad_design_is_refused_at_exit_initialization(make_jd, case):
    name, value, fragments = case
    dut = make_jd()
    for s in set_parameters(dut, {name: value}):
        dut.must(s, f"setting {name} = {value!r} (checked only by the design)")
    dut.must(dut.setup(0.0), "fmi2SetupExperiment")
    dut.must(dut.enter_init(), "fmi2EnterInitializationMode")
    mark = dut.mark()
    status = dut.exit_init()
    assert status == ERROR, f"{name} = {value!r}: fmi2ExitInitializationMode returned {status}"
    dut.assert_logged(mark, ERROR, "fmi2ExitInitializationMode", *fragments)
    print(dut.find(mark, ERROR, "fmi2ExitInitializationMode")[0].message)


def test_largest_valid_cutoff_is_accepted(make_jd):
    """The other side of the boundary: just below f_s/4 the same channel is designed."""
    dut = make_jd()
    # (a 249 Hz servo is far outside the margins on the arm's joint 5: not asked here)
    for s in set_parameters(dut, {"qf_cutoff[3]": 249.0, "servo_bandwidth[5]": 249.0, "enforce_margins": False}):
        dut.must(s)
    dut.must(dut.setup(0.0))
    dut.must(dut.enter_init())
    dut.must(dut.exit_init(), "fmi2ExitInitializationMode with qf_cutoff[3] = 249 Hz")


def started(make_jd) -> Dut:
    dut = make_jd()
    dut.must(dut.setup(0.0))
    dut.must(dut.enter_init())
    dut.must(dut.exit_init())
    return dut


def drive(dut: Dut, k0: int, k1: int) -> list[bytes]:
    """Steps k0..k1-1 of a fixed input sequence; the outputs' bytes after each."""
    out = []
    for k in range(k0, k1):
        q = [0.01 * math.sin(0.05 * k + c) for c in range(CHANNELS)]
        dut.must(dut.set_real(dut.fmu.inputs[27:], q))
        dut.must(dut.set_real(dut.fmu.inputs[:9], [0.02] * CHANNELS))
        dut.must(dut.step(k * TS, TS), f"step {k}")
        s, b = dut.get_real_bytes(dut.fmu.outputs)
        dut.must(s)
        out.append(b)
    return out


@pytest.mark.parametrize("h", [1.5e-3, 0.5e-3, 2.5e-3])
def test_step_that_is_not_a_multiple_of_the_sample_time_is_refused(make_jd, h):
    dut = started(make_jd)
    drive(dut, 0, 3)
    before = dut.core()[1]
    mark = dut.mark()
    assert dut.step(3 * TS, h) == ERROR
    dut.assert_logged(mark, ERROR, "fmi2DoStep", "not a multiple of T_s")
    assert dut.core() == ("error", before)


@pytest.mark.parametrize("h, shown", [(1e300, "1e300 s"), (2000.0, "2e3 s")], ids=["1e300", "2e6_samples"])
def test_a_step_of_more_samples_than_the_limit_is_refused_at_once(jd, h, shown):
    """One sample per T_s: a step of 1e300 s would never end. Beyond 1e6 samples the step is
    refused with fmi2Error naming the step, T_s and the limit, before anything changes (run
    in a process of its own with a timeout, so that a step that does not return fails)."""
    result = run_bounded(jd.unzipdir, f"""
        dut.must(dut.setup(0.0))
        dut.must(dut.enter_init())
        dut.must(dut.exit_init())
        dut.must(dut.step(0.0, 0.008))
        before = dut.core()[1]
        mark = dut.mark()
        result["status"] = dut.step(0.008, {h!r})
        result["refusals"] = [r.message for r in dut.find(mark, ERROR, "fmi2DoStep")]
        result["unchanged"] = dut.core() == ("error", before)
    """, timeout=60)
    assert result["status"] == ERROR, result
    assert any(shown in m and "T_s = 0.001 s" in m and "1e6 samples" in m for m in result["refusals"]), result
    assert result["unchanged"], "the refused step changed the instance"


def test_multiple_step_runs_the_samples_with_held_inputs(make_jd):
    """A 3 ms step is three 1 ms samples with the inputs held (the positive side of the
    refusal above)."""
    one, three = started(make_jd), started(make_jd)
    for dut in (one, three):
        dut.must(dut.set_real(dut.fmu.inputs[27:], [0.003 * (c + 1) for c in range(CHANNELS)]))
        dut.must(dut.set_real(dut.fmu.inputs[:9], [-0.01] * CHANNELS))
    for dut in (one, three):
        dut.must(dut.set_debug_logging(True, ["logStatusWarning"]))
    marks = one.mark(), three.mark()
    for k in range(3):
        one.must(one.step(k * TS, TS))
    three.must(three.step(0.0, 3 * TS))
    a, b = one.get_real_bytes(one.fmu.outputs)[1], three.get_real_bytes(three.fmu.outputs)[1]
    assert a == b, "one 3 ms step differs from three 1 ms steps"
    assert any(x != 0 for x in np.frombuffer(a)), "the inputs must have moved the outputs"
    # The step of several samples is not the designed loop (the plant gets only its last
    # current): said once, naming T_s; a step of one sample says nothing.
    three.assert_logged(marks[1], WARNING, "T_s", "3 samples", "set T_s to the communication step")
    three.must(three.step(3 * TS, 3 * TS))
    assert len(three.find(marks[1], WARNING)) == 1, three.messages(marks[1])
    assert not one.find(marks[0], WARNING), one.messages(marks[0])


@pytest.mark.parametrize("bad", [NAN, INF, -INF], ids=["nan", "inf", "-inf"])
def test_non_finite_input_is_refused_and_the_state_is_kept(make_jd, bad):
    reference = started(make_jd)
    expected = drive(reference, 0, 40)
    dut = started(make_jd)
    assert drive(dut, 0, 20) == expected[:20]
    saved = dut.saved()
    before = dut.core()[1]
    mark = dut.mark()
    assert dut.set_real([dut.fmu.vr["q_meas[2]"]], [bad]) == ERROR
    dut.assert_logged(mark, ERROR, "fmi2SetReal", "'q_meas[2]'")
    assert dut.core() == ("error", before), "the refused input changed the instance"
    dut.must(dut.set_state(saved), "fmi2SetFMUstate")
    assert dut.core() == ("stepComplete", before)
    assert drive(dut, 20, 40) == expected[20:], "the continuation after fmi2SetFMUstate differs"


def test_fmpy_validation_passes_for_joint_dob():
    problems = fmpy.validation.validate_fmu(str(joint_dob_path()))
    assert problems == []


@pytest.mark.parametrize("arm", ["lab9", "orbit9"])
def test_initial_outputs_use_the_drives_in_effect(make_jd, arm):
    """Before the first step i_cmd = tau_ff / (K_t N), limited to i_max, with the drive values
    the channels are designed with: the arm's unless set explicitly (for orbit9 not the
    lab9 start values of K_t[i], N[i], i_max[i])."""
    drives = [b["drive"] for b in tomllib.loads((ROOT / "crates" / "arm" / "arms" / f"{arm}.toml").read_text())["bodies"]]
    tau_ff = [10.0, 1e5, -1e5] + [0.5 * k for k in range(CHANNELS - 3)]
    expected = [
        float(np.clip(t / (dr["torque_constant"] * dr["gear_ratio"]), -dr["max_current"], dr["max_current"]))
        for t, dr in zip(tau_ff, drives)
    ]
    dut = make_jd()
    # (the default design is lab9's, which orbit9's joints 1-5 do not keep the margins with)
    for status in set_parameters(dut, {"arm": arm, "enforce_margins": False}):
        dut.must(status)
    dut.must(dut.setup(0.0))
    dut.must(dut.enter_init())
    dut.must(dut.set_real(dut.fmu.inputs[18:27], tau_ff))
    i_cmd = dut.fmu.outputs[:9]
    s, in_init = dut.get_real(i_cmd)
    dut.must(s)
    dut.must(dut.exit_init())
    _, after_exit = dut.get_real(i_cmd)
    dut.must(dut.step(0.0, TS))
    _, first = dut.get_real(i_cmd)  # at rest at q_ref = q_meas = 0: servo and DOB give 0
    for what, got in [("in initialization mode", in_init), ("after fmi2ExitInitializationMode", after_exit), ("after the first step", first)]:
        assert np.allclose(got, expected, rtol=1e-15, atol=0), f"{arm}, i_cmd {what}: {got} vs {expected}"


def test_an_explicit_drive_value_overrides_the_arms(make_jd):
    """DESIGN.md section 5: the nominal models default to the arm's drives and explicitly set
    parameters override them. On orbit9, K_t[1] set to 0.5 N m/A (orbit9's is 0.3) changes
    the current of channel 1 only; channel 2 keeps orbit9's drive."""
    drives = [b["drive"] for b in tomllib.loads((ROOT / "crates" / "arm" / "arms" / "orbit9.toml").read_text())["bodies"]]
    dut = make_jd()
    dut.must(set_parameters(dut, {"arm": "orbit9"})[0])
    for status in set_parameters(dut, {"K_t[1]": 0.5, "enforce_margins": False}):
        dut.must(status)
    dut.must(dut.setup(0.0))
    dut.must(dut.enter_init())
    tau_ff = [100.0] * CHANNELS
    dut.must(dut.set_real(dut.fmu.inputs[18:27], tau_ff))
    dut.must(dut.exit_init())
    _, i_cmd = dut.get_real(dut.fmu.outputs[:2])
    assert i_cmd[0] == 100.0 / (0.5 * drives[0]["gear_ratio"]), i_cmd
    assert i_cmd[1] == 100.0 / (drives[1]["torque_constant"] * drives[1]["gear_ratio"]), i_cmd
