"""ML-latent-q1 on weakly excited sessions, with the wide-band knee cut-off chosen from the session and fixed at 80 Hz.

Eight MuJoCo sessions of 60 s (tests/python/mujoco_leg_session.py; legs and torques of out_of_design.py):
the seven-tone knee torque at full, half and quarter amplitude, and position-mode Fourier trajectories of
0.1 Hz x 6 and 0.2 Hz x 8 harmonics; the slow position-mode session also without any sensor noise, with an
unquantized encoder, and with an unquantized encoder and a noise-free IMU. Each is identified on the whole
session (`leg identify --methods ml_latent --coulomb-smoothing auto`) with `--knee-cutoff auto` and `80`.

Usage (with the test suite's venv, which has mujoco):
    ~/.cache/leg/venv/bin/python tests/python/weak_excitation.py --leg target/release/leg --out DIR [--jobs 2]

Prints one markdown row per session and cut-off setting: the cut-off used, the encoder's noise share of the
knee acceleration's power there, the errors of beta1..beta5 and their largest |error|/sigma.
"""
import argparse
import concurrent.futures
import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import out_of_design as od  # noqa: E402

# name, parameter set, tanh width [rad/s], torque, noise seed, torque scale, noise sources switched off.
CASES = [
    ("seven", "P4", 0.002, "seven", 5, 1.0, ""),
    ("seven-half", "P4", 0.002, "seven", 5, 0.5, ""),
    ("seven-quarter", "P4", 0.002, "seven", 5, 0.25, ""),
    ("pos-slow", "P4", 0.002, "fourier-slow", 5, 1.0, ""),
    ("pos-fast", "P5", 0.02, "fourier-fast", 122, 1.0, ""),
    ("pos-slow-no-noise", "P4", 0.002, "fourier-slow", 5, 1.0, "all"),
    ("pos-slow-unquantized", "P4", 0.002, "fourier-slow", 5, 1.0, "quantization"),
    ("pos-slow-unquantized-quiet-imu", "P4", 0.002, "fourier-slow", 5, 1.0, "quantization imu"),
]
SECONDS = 60


def noise_without(off):
    nz = od.noise(1.0)
    if "imu" in off or "all" in off:
        nz.update(accel=0.0, gyro=0.0)
    if "all" in off:
        nz.update(torque=0.0, hall_counts=0.0)
    if "quantization" in off or "all" in off:
        nz["optical_counts_per_rad"] = 1e12
    return nz


def run(case, leg, out):
    name, pset, vs, torque, seed, scale, off = case
    p = od.leg_parameters(pset)
    cfg = {"params": dict(p, vs=vs), "coulomb_law": "tanh", "rate_hz": 1000.0, "substeps": 10,
           "noise": noise_without(off), "q0": [0.0, 0.0], "seed": seed}
    if torque in od.FOURIER:
        cfg["position_mode"] = dict(od.FOURIER[torque], seconds=SECONDS, tau_max=2.0, velocity_cutoff_hz=50.0)
    else:
        cfg["tau"] = [scale * x for x in od.knee_torque(SECONDS, torque)]
    base = os.path.join(out, name)
    with open(base + ".json", "w") as f:
        json.dump(cfg, f)
    subprocess.run([sys.executable, od.GENERATOR, base + ".json", base + ".csv"], check=True,
                   stdout=subprocess.DEVNULL)
    os.remove(base + ".json")
    od.write_rig(p, base + ".rig.toml")
    truth = od.truth(p)
    rows = []
    for cut in ["auto", "80"]:
        report = f"{base}.knee-{cut}.identify.json"
        subprocess.run([leg, "identify", base + ".csv", "--rig", base + ".rig.toml", "--validate", base + ".csv",
                        "--coulomb-smoothing", "auto", "--methods", "ml_latent", "--knee-cutoff", cut,
                        "--json", report, "--overwrite", "-qq"], check=True, stdout=subprocess.DEVNULL)
        with open(report) as f:
            rep = json.load(f)
        m, s = rep["methods"][0], rep["settings"]
        err = [100 * (m["beta"][i] - truth[i]) / truth[i] for i in range(5)]
        z = max(abs(m["beta"][i] - truth[i]) / m["sigma"][i] for i in range(5))
        share = s.get("knee_noise_ratio")
        rows.append(f"| {name} | {cut} | {s['knee_wide_cutoff_hz']:.0f} Hz | "
                    f"{'—' if share is None else f'{100 * share:.3f} %'} | "
                    + " | ".join(f"{e:+.2f} %" for e in err) + f" | {'—' if off == 'all' else f'{z:.1f}'} |")
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--leg", required=True, help="the leg binary")
    ap.add_argument("--out", required=True, help="directory for the sessions and reports")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    print("| session | --knee-cutoff | cut-off | noise share | β1 | β2 | β3 | β4 | β5 | max \\|error\\|/σ, β1–β5 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    with concurrent.futures.ThreadPoolExecutor(a.jobs) as ex:
        for rows in ex.map(lambda c: run(c, a.leg, a.out), CASES):
            print("\n".join(rows), flush=True)


if __name__ == "__main__":
    main()
