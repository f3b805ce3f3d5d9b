"""Accelerometer, gyro and joint accelerations of the leg computed by MuJoCo, state by state.

The MJCF is built here, independently of the project's code, from the physical parameters: the plane of
motion (x right, y up, pivot axis +z towards the viewer) maps onto MuJoCo's z-up world as x -> X, y -> Z,
so both hinges turn about (0, -1, 0). The IMU site sits on link 1 at distance l_s from the pivot with
x_s = +X (the way it moves when q1 grows) and y_s = +Z (towards the pivot), hence z_s = -Y.

Usage: mujoco_leg_sensors.py INPUT.json -> prints {"accel": [...], "gyro": [...], "qacc": [...]}.
INPUT: {"params": {l1, lc1, m1, i1, lc2, m2, i2, b1, b2, l_s, g}, "states": [[q1, q2, qd1, qd2, u], ...]}
"""
import json
import sys

import mujoco
import numpy as np

cfg = json.load(open(sys.argv[1]))
p = cfg["params"]
xml = f"""
<mujoco model="leg">
  <compiler angle="radian"/>
  <option gravity="0 0 {-p['g']!r}" timestep="0.001"/>
  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="pivot" type="hinge" axis="0 -1 0" pos="0 0 0" damping="{p['b1']!r}"/>
      <inertial pos="0 0 {-p['lc1']!r}" mass="{p['m1']!r}" diaginertia="{p['i1']!r} {p['i1']!r} {p['i1']!r}"/>
      <site name="imu" pos="0 0 {-p['l_s']!r}" xyaxes="1 0 0 0 0 1"/>
      <body name="link2" pos="0 0 {-p['l1']!r}">
        <joint name="knee" type="hinge" axis="0 -1 0" pos="0 0 0" damping="{p['b2']!r}"/>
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
acc, gyro, qacc = [], [], []
for q1, q2, qd1, qd2, u in cfg["states"]:
    mujoco.mj_resetData(model, data)
    data.qpos[:] = [q1, q2]
    data.qvel[:] = [qd1, qd2]
    data.ctrl[:] = [u]
    mujoco.mj_forward(model, data)
    acc.append(data.sensor("acc").data.tolist())
    gyro.append(data.sensor("gyro").data.tolist())
    qacc.append(data.qacc.tolist())
json.dump({"accel": acc, "gyro": gyro, "qacc": qacc, "mujoco": mujoco.__version__}, sys.stdout)
