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

Optional hidden effects, in MuJoCo's own terms (for the discrepancy tests): "knee_armature" (rotor
inertia added to the knee's diagonal inertia, MuJoCo joint `armature`) and "knee_stiffness" (a knee
spring -k*q2, MuJoCo joint `stiffness` with springref 0); both 0 when absent.

Usage: mujoco_leg_session.py INPUT.json OUTPUT.csv
INPUT: {"params": {l1, lc1, m1, i1, lc2, m2, i2, b1, b2, fc1, fc2, vs, l_s, g},
        "knee_armature": J, "knee_stiffness": k,
        "tau": [...], "rate_hz": 1000, "substeps": 10,
        "noise": {"accel": s, "gyro": s, "torque": s, "hall_counts": s, "hall_bits": b,
                  "optical_counts_per_rad": c}, "seed": k}
"""
import json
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
xml = f"""
<mujoco model="leg">
  <compiler angle="radian"/>
  <option gravity="0 0 {-p['g']!r}" timestep="{dt!r}" integrator="RK4"/>
  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="pivot" type="hinge" axis="0 -1 0" pos="0 0 0" damping="{p['b1']!r}"/>
      <inertial pos="0 0 {-p['lc1']!r}" mass="{p['m1']!r}" diaginertia="{p['i1']!r} {p['i1']!r} {p['i1']!r}"/>
      <site name="imu" pos="0 0 {-p['l_s']!r}" xyaxes="1 0 0 0 0 1"/>
      <body name="link2" pos="0 0 {-p['l1']!r}">
        <joint name="knee" type="hinge" axis="0 -1 0" pos="0 0 0" damping="{p['b2']!r}"
               armature="{armature!r}" stiffness="{stiffness!r}" springref="0"/>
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
vs = float(p["vs"])
tau = np.asarray(cfg["tau"], dtype=float)
nz = cfg["noise"]
rng = np.random.default_rng(int(cfg["seed"]))


def coulomb():
    data.qfrc_applied[:] = -fc * np.tanh(data.qvel / vs)


rows = []
prev = tau[0]
hall_scale = 2.0 ** int(nz["hall_bits"]) / (2.0 * np.pi)
opt_scale = float(nz["optical_counts_per_rad"])
for k, u in enumerate(tau):
    t = k / rate
    q1, q2 = data.qpos
    # Sensors at t_k.
    coulomb()
    data.ctrl[:] = [0.5 * (prev + u)]
    mujoco.mj_forward(model, data)
    acc = data.sensor("acc").data.copy()
    gyr = data.sensor("gyro").data.copy()
    acc += rng.normal(0.0, nz["accel"], 3)
    gyr += rng.normal(0.0, nz["gyro"], 3)
    h1 = np.round(q1 * hall_scale + rng.normal(0.0, nz["hall_counts"])) / hall_scale
    h2 = np.round(q2 * hall_scale + rng.normal(0.0, nz["hall_counts"])) / hall_scale
    q2o = np.round(q2 * opt_scale) / opt_scale
    tau_meas = u + rng.normal(0.0, nz["torque"])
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
