"""The joint layer's robustness margins, computed independently of the FMU.

joint_dob reports, per channel, the smallest modulus margin min|1 + L| and the smallest
delay margin (extra samples of loop delay at which a mode of the loop grows) of its loops
(servo, servo + DOB, DOB alone, as far as the channel has them) closed around the arm's
flexible joint: the drive's rotor on its compliant gear carrying a link whose inertia spans
M_ii - N^2 J_rotor over a box of poses around the start pose. Here the same loops are built
from the design's polynomials (`dob_probe`) and the drive of the arm's TOML with
python-control and scipy: the joint's exact ZOH by `scipy.signal.cont2discrete`, the loops
by `control.feedback` of state-space systems, stability from `control.poles`, the modulus
margin from frequency responses on a dense grid refined by `scipy.optimize`. The link
inertia range is checked against Pinocchio's CRBA at random poses in the same box.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import control
import numpy as np
import pinocchio as pin
import pytest
import scipy.optimize
import scipy.signal
from support.arms import pinocchio_arm

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import experiments  # noqa: E402
import master  # noqa: E402
from support.paths import HOST_BIN as BIN

TS = 1e-3
ARMS = ROOT / "crates" / "arm" / "arms"
CHANNELS = 9
LINK_INERTIAS = 5  # joint_dob checks five link inertias, log-spaced over the range
REQUIRED_MODULUS_MARGIN, REQUIRED_DELAY_MARGIN = 0.5, 3
CONFIG = experiments.load_config()
Q0 = CONFIG["run"]["q0"]


def drives(arm: str) -> list[dict]:
    return [b["drive"] for b in tomllib.loads((ARMS / f"{arm}.toml").read_text())["bodies"]]


def dob_parameters(arm: str, step: float | None = None) -> dict:
    """The shipped parameter set for the DOB of the arm's .ssp file (at `step`: the file of
    that communication step, see master.ssp_file)."""
    return master.parameters_from_ssp(master.ssp_file(arm, step=step))["dob"]


def start_dob(arm: str, extra: dict | None = None):
    """joint_dob alone, with the .ssp's parameters (and `extra`) at the start pose, in
    initialization mode: (the unit, the values set)."""
    u = master.load("dob", master.FMUS / "joint_dob.fmu")
    values = {**dob_parameters(arm), **{f"q_meas[{i + 1}]": q for i, q in enumerate(Q0)}, **(extra or {})}
    setters = {"Real": u.slave.setReal, "Integer": u.slave.setInteger, "Boolean": u.slave.setBoolean,
               "String": u.slave.setString}
    for name, value in values.items():
        setters[u.types[name]]([u.vr[name]], [value])
    u.slave.setupExperiment(None, 0.0)
    u.slave.enterInitializationMode()
    return u, values


def fmu_margins(arm: str, extra: dict | None = None) -> dict:
    """Initialises joint_dob alone with the .ssp's parameters at the start pose and reads the
    margins it reports."""
    u, values = start_dob(arm, extra)
    try:
        u.slave.exitInitializationMode()
        real = lambda name: np.array(u.slave.getReal([u.vr[f"{name}[{i}]"] for i in range(1, 10)]))  # noqa: E731
        out = {name: real(name) for name in ("modulus_margin", "link_inertia_min", "link_inertia_max")}
        out["delay_margin"] = np.array(u.slave.getInteger([u.vr[f"delay_margin[{i}]"] for i in range(1, 10)]))
        out["values"] = values
        return out
    finally:
        u.slave.terminate()
        u.slave.freeInstance()


def sample_time(values: dict) -> float:
    """The DOB's T_s of a set of start values (the FMU's default where they have none)."""
    return float(values.get("T_s", TS))


def design(arm: str, channel: int, values: dict) -> dict:
    """The channel's polynomials from dob_probe, for the drive's nominal rotor model and the
    parameter set's design values (the FMU's defaults where the set has none)."""
    d = drives(arm)[channel]
    n = channel + 1
    start = {v.name: v.start for v in master.read_model_description(str(master.FMUS / "joint_dob.fmu")).modelVariables}
    pick = lambda name: float(values.get(f"{name}[{n}]", start[f"{name}[{n}]"]))  # noqa: E731
    request = {"channels": [{
        "plant": {"joint": {"inertia": d["gear_ratio"] ** 2 * d["rotor_inertia"],
                            "viscous": d["gear_ratio"] ** 2 * d["viscous_friction"],
                            "torque_constant": d["torque_constant"], "gear_ratio": d["gear_ratio"]}},
        "sample_time": sample_time(values), "q_filter_order": int(float(start[f"qf_order[{n}]"])),
        "cancelation_radius": pick("cancelation_radius"), "q_filter_cutoff_hz": pick("qf_cutoff"),
        "servo_bandwidth_hz": pick("servo_bandwidth"), "servo_damping": pick("servo_damping"),
        "observer_pole_hz": pick("observer_pole"), "i_max": d["max_current"]}]}
    out = subprocess.run([str(BIN / "dob_probe")], input=json.dumps(request), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    (answer,) = json.loads(out.stdout)["channels"]
    assert "error" not in answer, answer
    return answer


def joint(drive: dict, link_inertia: float, ts: float = TS) -> control.StateSpace:
    """Current command to motor angle (link-side units) of the drive carrying `link_inertia`,
    states [i, theta, theta', q, q'], exact ZOH."""
    n = drive["gear_ratio"]
    jr, br = n * n * drive["rotor_inertia"], n * n * drive["viscous_friction"]
    k, c, kt, lag = drive["joint_stiffness"], drive["joint_damping"], drive["torque_constant"], drive["current_lag"]
    jl = link_inertia
    a = np.array([[-1 / lag, 0, 0, 0, 0],
                  [0, 0, 1, 0, 0],
                  [n * kt / jr, -k / jr, -(br + c) / jr, k / jr, c / jr],
                  [0, 0, 0, 0, 1],
                  [0, k / jl, c / jl, -k / jl, -c / jl]])
    b = np.array([[1 / lag], [0], [0], [0], [0]])
    cc = np.array([[0, 1, 0, 0, 0]])
    ad, bd, cd, dd, _ = scipy.signal.cont2discrete((a, b, cc, np.zeros((1, 1))), ts, method="zoh")
    return control.ss(ad, bd, cd, dd, ts)


def backward(coeffs, ts: float) -> control.TransferFunction:
    """A filter given by its z^-1 coefficients (num, den) as python-control's z-domain tf."""
    num, den = (np.asarray(c, dtype=float) for c in coeffs)
    size = max(len(num), len(den))
    return control.tf(np.pad(num, (0, size - len(num))), np.pad(den, (0, size - len(den))), ts)


def sections(tf: control.TransferFunction) -> control.StateSpace:
    """A transfer function as a cascade of second-order sections (scipy.signal.tf2sos), each
    in state space: the expanded polynomials' companion form loses the clustered poles."""
    num, den = tf.num[0][0], tf.den[0][0]
    sos = scipy.signal.tf2sos(num, den)
    system = control.ss([], [], [], [[1.0]], tf.dt)
    for row in sos:
        system = control.series(system, control.ss(control.tf(row[:3], row[3:], tf.dt)))
    return system


def feedback_laws(d: dict, servo: bool, observer: bool, ts: float):
    """u = -K y as (frequency-response function of K, state-space of K)."""
    s_over_r = backward((d["s"], d["r"]), ts)
    f_y, f_u = backward((d["f_y_num"], d["f_y_den"]), ts), backward((d["f_u_num"], d["f_u_den"]), ts)
    def k_of(z):
        k = s_over_r(z) if servo else np.zeros_like(z)
        if observer:
            k = (k + f_y(z)) / (1.0 - f_u(z))
        return k
    servo_ss = sections(s_over_r) if servo else control.ss([], [], [], [[0.0]], ts)
    if not observer:
        return k_of, servo_ss
    # u = -(servo + F_y) y + F_u u: the positive feedback of F_u around (servo + F_y)
    k_ss = control.feedback(control.ss([], [], [], [[1.0]], ts), sections(f_u), sign=1)
    return k_of, control.series(control.parallel(servo_ss, sections(f_y)), k_ss)


def delay(samples: int, ts: float) -> control.StateSpace:
    if samples == 0:
        return control.ss([], [], [], [[1.0]], ts)
    return control.ss(control.tf([1.0], [1.0] + [0.0] * samples, ts))


def margins(plant: control.StateSpace, d: dict, servo: bool, observer: bool, max_delay: int = 20):
    k_of, k_ss = feedback_laws(d, servo, observer, plant.dt)
    a, b, c = plant.A, plant.B, plant.C
    identity = np.eye(a.shape[0])

    def open_loop(w):
        z = np.exp(1j * np.atleast_1d(w))
        # C (zI - A)^-1 B at every z in one batched solve
        x = np.linalg.solve(z[:, None, None] * identity - a, np.broadcast_to(b, (len(z), *b.shape)))
        p = (c @ x)[:, 0, 0]
        return p * k_of(z)

    distance = lambda w: float(np.abs(1.0 + open_loop(w))[0])  # noqa: E731
    grid = np.geomspace(1e-6, np.pi, 20_000)
    values = np.abs(1.0 + open_loop(grid))
    modulus = values.min()
    minima = np.nonzero((values[1:-1] <= values[:-2]) & (values[1:-1] <= values[2:]))[0] + 1
    for k in minima[values[minima] < 1.5 * modulus]:
        res = scipy.optimize.minimize_scalar(distance, bounds=(grid[k - 1], grid[k + 1]), method="bounded",
                                             options={"xatol": 1e-14})
        modulus = min(modulus, res.fun)
    delay_margin = max_delay + 1
    for extra in range(max_delay + 1):
        loop = control.feedback(control.series(delay(extra, plant.dt), plant), k_ss, sign=-1)
        if np.max(np.abs(control.poles(loop))) > 1 + 1e-6:  # the FMU's bound: an e-fold in 1e6 samples
            delay_margin = extra
            break
    return (modulus if delay_margin > 0 else 0.0), delay_margin


# The arm's joint layer at each communication step of systems/flexarm.toml's couplings, as
# the packager wrote it into the system file of that step: the DOB sampling at the step
# (1 ms: flexarm_<arm>.ssp; 0.5 ms the 1 ms tuning redesigned at T_s = 0.5 ms; 2 ms with
# [joint_layers."2ms"] where the arm has one).
TUNINGS = [(arm, step) for step in experiments.system_steps(CONFIG) for arm in ("lab9", "orbit9")]


@pytest.fixture(scope="module", params=TUNINGS, ids=[master.ssp_file(a, step=s).stem for a, s in TUNINGS])
def reported(request):
    arm, step = request.param
    return arm, fmu_margins(arm, dob_parameters(arm, step))


def test_the_shipped_tuning_keeps_the_margins_on_every_joint(reported):
    arm, out = reported
    lines = [f"{arm} at T_s = {sample_time(out['values']) * 1e3:g} ms: channel, modulus margin, delay margin"
             " (samples), link inertia range kg m2"]
    for i in range(CHANNELS):
        lines.append(f"  {i + 1}: {out['modulus_margin'][i]:.3f} {out['delay_margin'][i]:3d} "
                     f"{out['link_inertia_min'][i]:.4g}-{out['link_inertia_max'][i]:.4g}")
    print("\n".join(lines))
    assert np.all(out["modulus_margin"] >= REQUIRED_MODULUS_MARGIN), "\n".join(lines)
    assert np.all(out["delay_margin"] >= REQUIRED_DELAY_MARGIN), "\n".join(lines)


def test_the_margins_equal_an_independent_computation(reported):
    arm, out = reported
    values = out["values"]
    lines = []
    for i in range(CHANNELS):
        n = i + 1
        servo = bool(values.get(f"servo_active[{n}]", True))
        observer = bool(values.get(f"dob_active[{n}]", True))
        loops = [(s, o) for s, o in [(True, False), (True, True), (False, True)] if (servo or not s) and (observer or not o)]
        if not loops:
            assert out["modulus_margin"][i] == 1.0 and out["delay_margin"][i] == 21, (arm, n)
            continue
        d = design(arm, i, values)
        drive = drives(arm)[i]
        low, high = out["link_inertia_min"][i], out["link_inertia_max"][i]
        worst_mm, worst_dm = np.inf, np.inf
        for jl in np.geomspace(low, high, LINK_INERTIAS):
            plant = joint(drive, jl, sample_time(values))
            for s, o in loops:
                mm, dm = margins(plant, d, s, o)
                worst_mm, worst_dm = min(worst_mm, mm), min(worst_dm, dm)
        lines.append(f"{arm} at T_s = {sample_time(values) * 1e3:g} ms, channel {n}: FMU {out['modulus_margin'][i]:.6f} / {out['delay_margin'][i]}, "
                     f"python-control {worst_mm:.6f} / {worst_dm}")
        assert worst_dm == out["delay_margin"][i], "\n".join(lines)
        assert abs(worst_mm - out["modulus_margin"][i]) <= 1e-6 * max(worst_mm, 1e-3), "\n".join(lines)
    print("\n".join(lines))


@pytest.mark.parametrize("arm", ["lab9", "orbit9"])
def test_the_link_inertia_range_brackets_pinocchios(arm, tmp_path):
    """M_ii (Pinocchio's CRBA with the rotors' armature) at 2000 random poses within 0.6 rad
    of the start pose, with the payload and without: the FMU's range of M_ii - N^2 J_rotor
    contains them all to within 1 % (it takes the box's corners and Halton points). The range
    is the pose box's, whatever the sample time."""
    out = fmu_margins(arm)
    description = tomllib.loads((ARMS / f"{arm}.toml").read_text())
    rotor = np.array([d["gear_ratio"] ** 2 * d["rotor_inertia"] for d in drives(arm)])
    rng = np.random.default_rng(7)
    low, high = np.full(CHANNELS, np.inf), np.zeros(CHANNELS)
    for tag, mass in [("with", description["payload"]["mass"]), ("without", 0.0)]:
        urdf = tmp_path / f"{arm}_{tag}.urdf"
        subprocess.run([str(BIN / "arm_urdf"), arm, str(urdf), repr(mass)], check=True, capture_output=True)
        model = pinocchio_arm(urdf, description["gravity"])
        data = model.createData()
        for _ in range(1000):
            q = np.array(Q0) + rng.uniform(-0.6, 0.6, CHANNELS)
            m = np.diag(pin.crba(model, data, q)) - rotor
            low, high = np.minimum(low, m), np.maximum(high, m)
    assert np.all(out["link_inertia_min"] <= low * 1.01), (out["link_inertia_min"], low)
    assert np.all(out["link_inertia_max"] >= high / 1.01), (out["link_inertia_max"], high)
    assert np.all(out["link_inertia_min"] > 0)


def test_a_design_that_misses_the_margins_is_refused_naming_channel_and_parameter():
    """lab9 with the servo of the project before the margins (4 Hz on the whole joint
    inertia M_ii, damping 0.9, 20 Hz observer poles): one sample of delay margin on the
    shoulder. fmi2ExitInitializationMode fails naming the channel and the parameter; with
    enforce_margins = false the same design runs and reports the margins."""
    start = {v.name: v.start for v in master.read_model_description(str(master.FMUS / "joint_dob.fmu")).modelVariables}
    old = {"enforce_margins": True}
    for n in range(1, 10):
        old.update({f"servo_bandwidth[{n}]": 4.0, f"servo_damping[{n}]": 0.9, f"observer_pole[{n}]": 20.0})
    old["J_n[1]"] = 5.67  # lab9's M_11 at the start pose
    u, _ = start_dob("lab9", old)
    try:
        with pytest.raises(Exception, match="status 3"):
            u.slave.exitInitializationMode()
        log = u.messages()
        assert "channel 1:" in log and "servo_bandwidth[1]" in log and "modulus margin" in log, log
    finally:
        u.slave.freeInstance()
    relaxed = fmu_margins("lab9", {**old, "enforce_margins": False})
    assert relaxed["delay_margin"][0] == 1 and relaxed["modulus_margin"][0] < REQUIRED_MODULUS_MARGIN, relaxed
    assert start["enforce_margins"] == "true"
