"""The main job while the project's FMUs are being built: simulate the layer's test FMU with
fmpy, write the result as CSV and compare it with the exact solution."""

import sys
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.util import write_csv

ROOT = Path(__file__).resolve().parent.parent


def main():
    fmu = ROOT / "build/test-fmus/dahlquist.fmu"
    md = read_model_description(str(fmu))
    k = next(float(v.start) for v in md.modelVariables if v.name == "k")
    u = 0.5
    result = simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=2.0, output_interval=0.01,
                          start_values={f"u[{i}]": u for i in range(1, 11)})
    out = ROOT / "build/results/dahlquist.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    write_csv(str(out), result)
    t = result["time"]
    worst = 0.0
    for i in range(1, 11):
        exact = u / k + (i - u / k) * np.exp(-k * t)
        worst = max(worst, float(np.max(np.abs(result[f"x[{i}]"] - exact) / np.abs(exact))))
    print(f"simulated {fmu.name} with fmpy: {len(t)} rows to t = {t[-1]} s, written to {out}")
    print(f"largest relative deviation from the exact solution: {worst:.2e}")
    return 0 if worst < 1e-12 else 1


if __name__ == "__main__":
    sys.exit(main())
