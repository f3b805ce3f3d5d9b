"""Sessions outside the family design, run through `leg discrepancy` and `leg identify` as a new user would.

The family design of `leg study discrepancy --families` fixes three parameter sets, two excitations, three
applied tanh widths and one size (or half of it) and law per hidden effect. This script makes sessions that
share none of those choices: two other parameter sets (every inertial and friction parameter 20-40 % away
from configs/rig.toml, and from the design's sets), two other knee torques (a seven-tone multisine and a
Schroeder-phased multisine of 12 harmonics of 0.2 Hz; and, in position mode, a PD loop on the knee
tracking one of two Fourier trajectories), applied Coulomb laws tanh(qd/vs) with vs = 0.001
(sharper than any in the design), 0.01 and 0.05 rad/s, and every hidden effect at a size and with a law
parameter of its own (a Gaussian Stribeck curve, a cogging period of 0.35 rad, a backlash crossed over
a knee torque of +/-0.02 N m, ...). Lengths (30, 60 s), splits, noise levels and starts are levels the
design has too. Two clean sessions use MuJoCo's own `frictionloss`, the design's weak point, to show it is
still one. The physics is tests/python/mujoco_leg_session.py; each session is imported as a user would:
the CSV with a rig file giving only l1, l2, m1, m2, g and the IMU distance.

Usage (with the test suite's venv, which has mujoco):
    ~/.cache/leg/venv/bin/python tests/python/out_of_design.py --leg target/release/leg --out DIR [--jobs 2]

Prints one markdown table of the workflow's verdicts (the effects hidden, or the out-of-library drag;
what was added; the final verdict; the held-out gap reduction; whether that is what the workflow
should say: the hidden effects named and nothing else, "no significant missing effect" on a clean
session, no high-confidence naming for the drag) and one of ML-latent-q1's β errors on the clean sessions (the whole session
identified, `--coulomb-smoothing auto`), with the largest |error|/σ.
"""
import argparse
import concurrent.futures
import json
import math
import os
import re
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
GENERATOR = os.path.join(HERE, "mujoco_leg_session.py")

# configs/rig.toml's leg.
DEFAULT = dict(l1=0.30, l2=0.28, lc1=0.14, m1=1.2, i1=0.0095, lc2=0.13, m2=0.8, i2=0.0055,
               b1=0.002, b2=0.03, fc1=0.004, fc2=0.03)
# Multipliers on DEFAULT, and the IMU distance [m].
PARAMETER_SETS = {
    "P4": (dict(m1=0.68, m2=1.22, i1=0.62, i2=1.38, lc1=1.28, lc2=0.77, b1=1.35, b2=0.72, fc1=0.66,
                fc2=1.3, l1=0.9, l2=1.15), 0.16),
    "P5": (dict(m1=1.37, m2=0.66, i1=1.3, i2=0.64, lc1=0.73, lc2=1.33, b1=0.7, b2=1.33, fc1=1.38,
                fc2=0.72, l1=1.12, l2=0.85), 0.22),
}

# name, parameter set, Coulomb law (a tanh width [rad/s] or "frictionloss"), torque, seconds, split,
# hidden effects in the generator's terms, the effects the workflow should name, noise seed, q1(0) [rad],
# noise multiplier.
CASES = [
    ("clean-a", "P4", 0.001, "seven", 60, 0.7, {}, [], 101, 0.0, 1.0),
    ("clean-b", "P5", 0.05, "schroeder", 60, 0.7, {}, [], 102, 0.3, 1.0),
    ("clean-c", "P5", 0.001, "seven", 60, 0.5, {}, [], 103, 0.0, 2.0),
    ("clean-d", "P4", 0.01, "schroeder", 30, 0.7, {}, [], 104, 0.0, 1.0),
    ("clean-fl-a", "P4", "frictionloss", "seven", 60, 0.7, {}, [], 116, 0.0, 1.0),
    ("clean-fl-b", "P5", "frictionloss", "schroeder", 60, 0.7, {}, [], 117, 0.3, 1.0),
    ("stribeck", "P4", 0.001, "seven", 60, 0.7,
     {"knee_stribeck": {"excess": 0.04, "v": 0.06, "delta": 2.0}}, ["stribeck_friction"], 105, 0.0, 1.0),
    ("asymmetric-b", "P5", 0.05, "schroeder", 60, 0.7, {"knee_asymmetric": 0.012},
     ["asymmetric_coulomb"], 106, 0.0, 1.0),
    ("asymmetric-sharp", "P4", 0.001, "seven", 60, 0.7, {"knee_asymmetric": 0.012},
     ["asymmetric_coulomb"], 118, 0.0, 1.0),
    ("cogging", "P4", 0.001, "schroeder", 60, 0.7,
     {"knee_cogging": {"amplitude": 0.025, "period": 0.35, "phase": 1.1}}, ["cogging"], 107, 0.0, 1.0),
    ("spring", "P5", 0.001, "seven", 60, 0.7, {"knee_stiffness": 0.22}, ["knee_spring"], 108, 0.0, 1.0),
    ("rotor", "P4", 0.05, "seven", 60, 0.7, {"knee_armature": 0.0025}, ["rotor_inertia"], 109, 0.0, 1.0),
    ("backlash", "P5", 0.001, "schroeder", 60, 0.7, {"backlash": {"play": 0.008, "transition": 0.02}},
     ["backlash"], 110, 0.0, 1.0),
    ("imu-delay", "P4", 0.001, "seven", 60, 0.7, {"imu_delay_s": 0.0021}, ["imu_delay"], 111, 0.0, 1.0),
    ("gyro-bias", "P5", 0.05, "seven", 60, 0.7, {"gyro_bias": 0.007}, ["gyro_bias"], 112, 0.0, 1.0),
    ("misalignment", "P4", 0.001, "schroeder", 60, 0.7, {"accel_misalignment": 0.025},
     ["accel_misalignment"], 113, 0.0, 1.0),
    ("current-offset", "P5", 0.001, "seven", 60, 0.7, {"current_offset": 0.04}, ["current_offset"], 114,
     0.0, 1.0),
    ("pair-spring-delay", "P5", 0.001, "schroeder", 60, 0.5,
     {"knee_stiffness": 0.25, "imu_delay_s": 0.0017}, ["knee_spring", "imu_delay"], 119, 0.0, 1.0),
    ("pair-cogging-offset", "P4", 0.05, "seven", 60, 0.7,
     {"knee_cogging": {"amplitude": 0.03, "period": 0.35, "phase": 0.2}, "current_offset": 0.035},
     ["cogging", "current_offset"], 120, 0.0, 1.0),
    ("drag", "P4", 0.001, "seven", 60, 0.7, {"knee_drag": 0.012}, [], 115, 0.0, 1.0),
    # Position mode: the knee torque comes from a PD loop tracking a Fourier trajectory.
    ("pos-slow-clean", "P4", 0.002, "fourier-slow", 60, 0.7, {}, [], 121, 0.0, 1.0),
    ("pos-fast-clean", "P5", 0.02, "fourier-fast", 60, 0.5, {}, [], 122, 0.0, 1.0),
    ("pos-fast-spring", "P5", 0.02, "fourier-fast", 60, 0.7, {"knee_stiffness": 0.2}, ["knee_spring"], 123,
     0.0, 1.0),
    ("pos-fast-offset", "P4", 0.002, "fourier-fast", 60, 0.7, {"current_offset": 0.04}, ["current_offset"],
     124, 0.0, 1.0),
]

# Position-mode designs: a Fourier trajectory (the base frequency, velocity coefficients a_l, b_l in
# rad/s) and the PD gains of the knee drive. "fourier-slow" is a thesis-style period of 10 s with six
# harmonics (up to 0.6 Hz); "fourier-fast" has a period of 5 s and eight harmonics (up to 1.6 Hz).
FOURIER = {
    "fourier-slow": dict(wf=2 * math.pi * 0.1, a=[0.09, -0.12, 0.15, 0.1, -0.14, 0.08],
                         b=[0.05, 0.13, -0.08, 0.16, 0.06, -0.1], kp=8.0, kd=0.25),
    "fourier-fast": dict(wf=2 * math.pi * 0.2, a=[0.2, -0.25, 0.18, 0.22, -0.15, 0.2, -0.12, 0.16],
                         b=[0.15, 0.2, -0.22, 0.1, 0.25, -0.18, 0.2, 0.1], kp=20.0, kd=0.4),
}


def leg_parameters(name):
    k, l_s = PARAMETER_SETS[name]
    p = {key: DEFAULT[key] * k[key] for key in DEFAULT}
    p.update(l_s=l_s, g=9.81)
    return p


def truth(p):
    """β1…β9 of the leg p (MuJoCo's diaginertia is about the centre of mass)."""
    return [p["m1"] * p["lc1"] ** 2 + p["m2"] * p["l1"] ** 2 + p["i1"], p["m2"] * p["lc2"] ** 2 + p["i2"],
            p["m2"] * p["l1"] * p["lc2"], p["m1"] * p["lc1"] + p["m2"] * p["l1"], p["m2"] * p["lc2"],
            p["b1"], p["b2"], p["fc1"], p["fc2"]]


def knee_torque(seconds, kind):
    t = np.arange(int(seconds * 1000)) / 1000.0
    if kind == "seven":
        f = [0.17, 0.41, 0.79, 1.27, 1.93, 2.71, 3.6]
        a = [0.2, 0.16, 0.13, 0.1, 0.07, 0.06, 0.04]
        x = sum(ai * np.sin(2 * np.pi * fi * t + 0.7 * i + 0.45 * i * i) for i, (fi, ai) in enumerate(zip(f, a)))
    else:
        x = sum(0.08 * np.cos(2 * np.pi * 0.2 * k * t - math.pi * k * (k - 1) / 12) for k in range(1, 13))
    ramp = np.clip(np.minimum(t, seconds - t), 0.0, 1.0)
    return (x * (0.5 - 0.5 * np.cos(np.pi * ramp))).tolist()


def noise(m):
    return {"accel": m * 1.5e-3 * math.sqrt(1000), "gyro": m * 2.6e-4 * math.sqrt(1000),
            "torque": m * 0.004 * 0.0302 * 51, "hall_counts": m * 0.7, "hall_bits": 14,
            "optical_counts_per_rad": 4096 * 51 / (2 * math.pi)}


def write_rig(p, path):
    with open(path, "w") as f:
        f.write(f"[leg]\ngravity_m_s2 = {p['g']!r}\nl1_m = {p['l1']!r}\nl2_m = {p['l2']!r}\n"
                f"m1_kg = {p['m1']!r}\nm2_kg = {p['m2']!r}\n[sensors.imu]\ndistance_m = {p['l_s']!r}\n")


def run_case(case, leg, out):
    name, pset, law, torque, seconds, split, hidden, expected, seed, q0, nm = case
    p = leg_parameters(pset)
    cfg = {"params": dict(p, vs=1.0 if law == "frictionloss" else law),
           "coulomb_law": "frictionloss" if law == "frictionloss" else "tanh",
           "rate_hz": 1000.0, "substeps": 10, "noise": noise(nm), "q0": [q0, 0.0], "seed": seed}
    if torque in FOURIER:
        cfg["position_mode"] = dict(FOURIER[torque], seconds=seconds, tau_max=2.0, velocity_cutoff_hz=50.0)
    else:
        cfg["tau"] = knee_torque(seconds, torque)
    cfg.update(hidden)
    base = os.path.join(out, name)
    with open(base + ".json", "w") as f:
        json.dump(cfg, f)
    subprocess.run([sys.executable, GENERATOR, base + ".json", base + ".csv"], check=True,
                   stdout=subprocess.DEVNULL)
    os.remove(base + ".json")
    write_rig(p, base + ".rig.toml")
    subprocess.run([leg, "discrepancy", base + ".csv", "--rig", base + ".rig.toml", "--split", str(split),
                    "--json", base + ".discrepancy.json", "--overwrite", "--no-diagnostics", "-qq"], check=True,
                   stdout=subprocess.DEVNULL)
    identified = None
    if not hidden:
        subprocess.run([leg, "identify", base + ".csv", "--rig", base + ".rig.toml", "--validate", base + ".csv",
                        "--coulomb-smoothing", "auto", "--methods", "ml_latent", "--json", base + ".identify.json",
                        "--overwrite", "-qq"], check=True, stdout=subprocess.DEVNULL)
        with open(base + ".identify.json") as f:
            identified = json.load(f)
    with open(base + ".discrepancy.json") as f:
        return case, p, json.load(f), identified


def verdict_row(case, rep):
    name, pset, law, torque, seconds, split, hidden, expected, *_ = case
    added = [(e["effect"], e["confidence"]) for e in rep["effects"]]
    names = [a for a, _ in added]
    drag = "knee_drag" in hidden
    if expected:
        ok = sorted(names) == sorted(expected)
    else:
        ok = (not any(c >= 0.9 for _, c in added) if drag
              else not added and rep["final_verdict"]["kind"] == "no_significant_missing_effect")
    law_s = law if law == "frictionloss" else f"tanh {law}"
    gap = rep["gaps"]["gap"]["reduction_percent"]
    v = rep["final_verdict"]
    verdict = v["kind"].replace("_", " ")
    if "detector" in v:
        verdict += f" ({v['detector']})"
    if "effects" in v:
        verdict += " {" + ", ".join(v["effects"]) + "}"
    shown = "drag (out of library)" if drag else ", ".join(expected) or "—"
    return (f"| {name} | {pset} | {law_s} | {torque} | {seconds} s | {split} | {shown} | "
            f"{', '.join(f'{a} ({c:.2f})' for a, c in added) or 'nothing'} | {verdict} | "
            f"{'—' if gap is None else f'{gap:.0f} %'} | {'yes' if ok else '**no**'} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--leg", required=True, help="the leg binary")
    ap.add_argument("--out", required=True, help="directory for the sessions and reports")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", default="", help="comma-separated case names (default: all)")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    only = set(filter(None, a.only.split(",")))
    cases = [c for c in CASES if not only or c[0] in only]
    with concurrent.futures.ThreadPoolExecutor(a.jobs) as ex:
        results = list(ex.map(lambda c: run_case(c, os.path.abspath(a.leg), a.out), cases))
    print("| session | set | law | torque | length | split | hidden | added (confidence) | verdict | "
          "gap reduction | as expected |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for case, _, rep, _ in results:
        print(verdict_row(case, rep))
    print()
    print("| session | law chosen | β1 | β2 | β3 | β4 | β5 | β6 | β7 | β8 | β9 | max \\|error\\|/σ |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for case, p, _, ident in results:
        if ident is None:
            continue
        m = next(m for m in ident["methods"] if m["id"] == "ml_latent")
        t = truth(p)
        b, sd = m["beta"], m["sigma"] or [None] * 9
        if b is None or any(x is None for x in b):
            print(f"| {case[0]} | no estimate: {m.get('error')} |")
            continue
        z = max((abs(b[i] - t[i]) / sd[i] for i in range(9) if sd[i] is not None and sd[i] > 0),
                default=float("nan"))
        err = [100.0 * (b[i] - t[i]) / t[i] for i in range(9)]
        law = re.sub(r"\d+\.\d+", lambda x: f"{float(x.group()):.4g}", ident["settings"]["friction_law"])
        print(f"| {case[0]} | {law} | "
              + " | ".join(f"{e:+.3f} %" for e in err) + f" | {z:.1f} |")


if __name__ == "__main__":
    main()
