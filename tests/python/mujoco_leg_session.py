"""A recorded session of the leg simulated by MuJoCo, written as the interchange CSV.

The MJCF is built here from the physical parameters, with the conventions of mujoco_leg_sensors.py: the
plane of motion (x right, y up, pivot axis +z towards the viewer) maps onto MuJoCo's z-up world as
x -> X, y -> Z, so both hinges turn about (0, -1, 0); the IMU site on link 1 at distance l_s from the
pivot has x_s = +X and y_s = +Z. Viscous friction is MuJoCo joint damping; Coulomb friction is applied
as the generalized force -Fc*tanh(qd/vs), refreshed every integrator step (MuJoCo's own dry friction is a
constraint, not this force law). Integrator RK4 with a 0.1 ms timestep; the knee torque of sample k is
held (zero-order hold) over [t_k, t_k+1) and the sensors are sampled at 1 kHz.

At t_k the accelerometer reads the acceleration under the mean of the torques before and after t_k (what
a symmetric anti-aliasing window sees of the jump of a held torque). Sensor models: white noise on the
accelerometer, gyroscope and current shunt, a 14-bit Hall encoder with noise on both joints, the
optical encoder quantized to counts_per_rev * gear_ratio per knee turn.

The dry-friction law ("coulomb_law"): "tanh" (the force above, default) or "frictionloss" (MuJoCo's
own joint `frictionloss` = Fc on both joints, a soft constraint solved with the dynamics; vs unused).
"vs_joints": [vs1, vs2] gives the pivot and the knee transitions of their own (default: params.vs
for both).

Optional hidden effects, in MuJoCo's own terms (for the discrepancy tests): "knee_armature" (rotor
inertia added to the knee's diagonal inertia, MuJoCo joint `armature`), "knee_stiffness" (a knee
spring -k*q2, MuJoCo joint `stiffness` with springref 0), "knee_stribeck": {"excess": Fs, "v": v}
(a breakaway torque -Fs*exp(-|qd2/v|^delta)*tanh(qd2/vs) on the knee, with vs of the Coulomb law, or
sign(qd2) under frictionloss; optional "delta", default 2), "knee_asymmetric": D (knee Coulomb level
Fc + D moving forward, Fc - D backward), "knee_cogging": {"amplitude": A, "period": P, "phase": f} (a
knee torque A*sin(2*pi*q2/P + f)), "knee_drag": c (a quadratic drag -c*qd2*|qd2| on the knee, an effect
outside the project's library); all absent by default.

Hidden sensor effects: "backlash": {"play": b, "transition": t} (the motor side, which the optical
encoder reads, sits b/2*clip(u/t, -1, 1) ahead of the link in the direction of the knee torque u),
"imu_delay_s": d (accelerometer and gyroscope report the values of d seconds earlier, linearly
interpolated between samples), "gyro_bias": b (added to the gyro axis along the pivot, z),
"accel_misalignment": a (accelerometer x, y turned by a about z), "current_offset": c (a constant
added to the measured knee torque).

Initial state: "q0" = [q1, q2] and "qd0" = [qd1, qd2] (default at rest hanging down): a non-zero
pivot angle makes a transient that decays over the first seconds.

Position mode ("position_mode", instead of "tau"): the knee torque is not given but computed at every
sample by a PD controller on the knee, as a drive in position mode would, tracking a Fourier-series
trajectory q2_ref(t) = w(t) * sum_l (a_l/(l wf)) sin(l wf t) - (b_l/(l wf)) cos(l wf t), with w a
cosine fade over the first and last second. The controller
sees what the bench's electronics see: the optical encoder reading at t_k (with the backlash of the
torque held before t_k) and a velocity from its differences through a first-order low-pass.
u_k = clip(kp (q2_ref - q2_opt) + kd (qd2_ref - qd2_est), +/-tau_max), held over [t_k, t_k+1); the
recorded torque is u_k plus the shunt's noise (and any current offset). Keys: "seconds", "wf" [rad/s],
"a", "b" (lists), "kp" [N m/rad], "kd" [N m s/rad], "tau_max" [N m], "velocity_cutoff_hz".

Usage: mujoco_leg_session.py INPUT.json OUTPUT.csv
INPUT: {"params": {l1, lc1, m1, i1, lc2, m2, i2, b1, b2, fc1, fc2, vs, l_s, g},
        "coulomb_law": "tanh"|"frictionloss", "vs_joints": [vs1, vs2], "knee_armature": J, "knee_stiffness": k,
        "knee_stribeck": {"excess": Fs, "v": v}, "knee_drag": c, "q0": [q1, q2], "qd0": [qd1, qd2],
        "tau": [...] | "position_mode": {...}, "rate_hz": 1000, "substeps": 10,
        "noise": {"accel": s, "gyro": s, "torque": s, "hall_counts": s, "hall_bits": b,
                  "optical_counts_per_rad": c}, "seed": k}
"""
import json
import math
import sys

import mujoco
import numpy as np

cfg = json.load(open(sys.argv[1]))
p = cfg["params"]
rate = float(cfg["rate_hz"])
sub = int(cfg["substeps"])
dt = 1.0 / (rate * sub)
armature = float(cfg.get("knee_armature", 0.0))
stiffness = float(cfg.get("knee_stiffness", 0.0))
law = cfg.get("coulomb_law", "tanh")
if law not in ("tanh", "frictionloss"):
    sys.exit(f"unknown coulomb_law {law!r}")
stribeck = cfg.get("knee_stribeck", {"excess": 0.0, "v": 1.0})
fl = (p["fc1"], p["fc2"]) if law == "frictionloss" else (0.0, 0.0)
xml = f"""
<mujoco model="leg">
  <compiler angle="radian"/>
  <option gravity="0 0 {-p['g']!r}" timestep="{dt!r}" integrator="RK4"/>
  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="pivot" type="hinge" axis="0 -1 0" pos="0 0 0" damping="{p['b1']!r}"
             frictionloss="{fl[0]!r}"/>
      <inertial pos="0 0 {-p['lc1']!r}" mass="{p['m1']!r}" diaginertia="{p['i1']!r} {p['i1']!r} {p['i1']!r}"/>
      <site name="imu" pos="0 0 {-p['l_s']!r}" xyaxes="1 0 0 0 0 1"/>
      <body name="link2" pos="0 0 {-p['l1']!r}">
        <joint name="knee" type="hinge" axis="0 -1 0" pos="0 0 0" damping="{p['b2']!r}"
               armature="{armature!r}" stiffness="{stiffness!r}" springref="0"
               frictionloss="{fl[1]!r}"/>
        <inertial pos="0 0 {-p['lc2']!r}" mass="{p['m2']!r}" diaginertia="{p['i2']!r} {p['i2']!r} {p['i2']!r}"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="knee" gear="1" ctrllimited="false"/></actuator>
  <sensor>
    <accelerometer name="acc" site="imu"/>
    <gyro name="gyro" site="imu"/>
  </sensor>
</mujoco>
"""
model = mujoco.MjModel.from_xml_string(xml)
data = mujoco.MjData(model)
fc = np.array([p["fc1"], p["fc2"]])
vs = np.array(cfg.get("vs_joints", [p["vs"], p["vs"]]), dtype=float)
pos = cfg.get("position_mode")
if (pos is None) == ("tau" not in cfg):
    sys.exit("give exactly one of \"tau\" and \"position_mode\"")
tau = None if pos is not None else np.asarray(cfg["tau"], dtype=float)
n_samples = int(round(float(pos["seconds"]) * rate)) if pos is not None else len(tau)
nz = cfg["noise"]
rng = np.random.default_rng(int(cfg["seed"]))


fs, v_st = float(stribeck["excess"]), float(stribeck["v"])
delta = float(stribeck.get("delta", 2.0))
asym = float(cfg.get("knee_asymmetric", 0.0))
cog = cfg.get("knee_cogging", {"amplitude": 0.0, "period": 1.0, "phase": 0.0})
drag = float(cfg.get("knee_drag", 0.0))
backlash = cfg.get("backlash", {"play": 0.0, "transition": 1.0})
imu_delay = float(cfg.get("imu_delay_s", 0.0))
gyro_bias = float(cfg.get("gyro_bias", 0.0))
mis = float(cfg.get("accel_misalignment", 0.0))
current_offset = float(cfg.get("current_offset", 0.0))
data.qpos[:] = cfg.get("q0", [0.0, 0.0])
data.qvel[:] = cfg.get("qd0", [0.0, 0.0])


def coulomb():
    v = data.qvel
    shape = np.sign(v) if law == "frictionloss" else np.tanh(v / vs)
    f = np.zeros(2) if law == "frictionloss" else -fc * shape
    f[1] -= fs * np.exp(-(abs(v[1] / v_st) ** delta)) * shape[1] + drag * v[1] * abs(v[1])
    f[1] -= asym * abs(shape[1])
    f[1] += cog["amplitude"] * np.sin(2.0 * np.pi * data.qpos[1] / cog["period"] + cog["phase"])
    data.qfrc_applied[:] = f


clean_imu = []


def delayed_imu(k, acc, gyr):
    """The IMU reading at t_k with the delay: the clean values at t_k - imu_delay, interpolated."""
    clean_imu.append((acc, gyr))
    if imu_delay <= 0.0:
        return acc, gyr
    x = max(k - imu_delay * rate, 0.0)
    i = int(np.floor(x))
    w = x - i
    j = min(i + 1, k)
    return ((1 - w) * clean_imu[i][0] + w * clean_imu[j][0],
            (1 - w) * clean_imu[i][1] + w * clean_imu[j][1])


c_m, s_m = np.cos(mis), np.sin(mis)


def fourier_reference():
    """q2_ref and qd2_ref of the position mode at every sample (faded in and out over one second)."""
    t = np.arange(n_samples) / rate
    wf = float(pos["wf"])
    x = np.zeros_like(t)
    xd = np.zeros_like(t)
    for i, (a, b) in enumerate(zip(pos["a"], pos["b"])):
        lw = (i + 1) * wf
        x += a / lw * np.sin(lw * t) - b / lw * np.cos(lw * t)
        xd += a * np.cos(lw * t) + b * np.sin(lw * t)
    length = t[-1]
    r = np.clip(np.minimum(t, length - t), 0.0, 1.0)
    w = 0.5 - 0.5 * np.cos(np.pi * r)
    wd = np.where((t < 1.0) | (t > length - 1.0), 0.5 * np.pi * np.sin(np.pi * r) * np.sign(length / 2 - t), 0.0)
    return w * x, w * xd + wd * x


rows = []
hall_scale = 2.0 ** int(nz["hall_bits"]) / (2.0 * np.pi)
opt_scale = float(nz["optical_counts_per_rad"])
if pos is not None:
    q_ref, qd_ref = fourier_reference()
    alpha = math.exp(-2.0 * math.pi * float(pos["velocity_cutoff_hz"]) / rate)
    q2o_last, v_est = 0.0, 0.0
prev = 0.0 if tau is None else tau[0]
for k in range(n_samples):
    t = k / rate
    q1, q2 = data.qpos
    if pos is None:
        u = tau[k]
    else:
        # The drive reads the encoder at t_k (the motor side, ahead by the backlash under the torque held
        # before t_k) and closes the loop.
        q2c = q2 + 0.5 * backlash["play"] * np.clip(prev / backlash["transition"], -1.0, 1.0)
        q2c = np.round(q2c * opt_scale) / opt_scale
        if k > 0:
            v_est = alpha * v_est + (1.0 - alpha) * (q2c - q2o_last) * rate
        q2o_last = q2c
        u = float(np.clip(pos["kp"] * (q_ref[k] - q2c) + pos["kd"] * (qd_ref[k] - v_est),
                          -pos["tau_max"], pos["tau_max"]))
        if k == 0:
            prev = u
    # Sensors at t_k.
    coulomb()
    data.ctrl[:] = [0.5 * (prev + u)]
    mujoco.mj_forward(model, data)
    acc, gyr = delayed_imu(k, data.sensor("acc").data.copy(), data.sensor("gyro").data.copy())
    acc = np.array([c_m * acc[0] - s_m * acc[1], s_m * acc[0] + c_m * acc[1], acc[2]])
    gyr = gyr + np.array([0.0, 0.0, gyro_bias])
    acc += rng.normal(0.0, nz["accel"], 3)
    gyr += rng.normal(0.0, nz["gyro"], 3)
    h1 = np.round(q1 * hall_scale + rng.normal(0.0, nz["hall_counts"])) / hall_scale
    h2 = np.round(q2 * hall_scale + rng.normal(0.0, nz["hall_counts"])) / hall_scale
    if pos is None:
        q2m = q2 + 0.5 * backlash["play"] * np.clip(u / backlash["transition"], -1.0, 1.0)
        q2o = np.round(q2m * opt_scale) / opt_scale
    else:
        q2o = q2c
    tau_meas = u + current_offset + rng.normal(0.0, nz["torque"])
    rows.append((t, tau_meas, q2o, h1, h2, acc[0], acc[1], acc[2], gyr[0], gyr[1], gyr[2]))
    # Advance to t_k+1 with u held.
    data.ctrl[:] = [u]
    for _ in range(sub):
        coulomb()
        mujoco.mj_step(model, data)
    prev = u

with open(sys.argv[2], "w") as f:
    f.write("t,tau2,q2_opt,q1_hall,q2_hall,ax,ay,az,gx,gy,gz\n")
    for r in rows:
        f.write(",".join(repr(float(v)) for v in r) + "\n")
print(json.dumps({"rows": len(rows), "mujoco": mujoco.__version__}))
