"""Inverse dynamics of the leg by Pinocchio's RNEA on the URDF written by the project.

Usage: pinocchio_rnea.py INPUT.json  ->  prints {"tau": [[tau1, tau2], ...]} on stdout.
INPUT: {"urdf": path, "g": gravity, "states": [[q1, q2, qd1, qd2, qdd1, qdd2], ...]}
"""
import json
import sys

import numpy as np
import pinocchio as pin

cfg = json.load(open(sys.argv[1]))
model = pin.buildModelFromUrdf(cfg["urdf"])
assert model.nq == 2 and model.nv == 2, (model.nq, model.nv)
model.gravity.linear = np.array([0.0, 0.0, -cfg["g"]])
data = model.createData()
out = []
for s in cfg["states"]:
    q, v, a = np.array(s[0:2]), np.array(s[2:4]), np.array(s[4:6])
    out.append(pin.rnea(model, data, q, v, a).tolist())
json.dump({"tau": out, "joints": [model.names[i] for i in range(1, model.njoints)]}, sys.stdout)
