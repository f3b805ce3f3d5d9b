"""Independent check of a noise-free `leg sim` CSV: the IMU columns must obey the measurement model
a_x = l_s q1'' + g sin q1, a_y = l_s q1'^2 + g cos q1, g_z = q1', with q1 from the Hall column
differentiated numerically (central differences). Prints the worst residuals as JSON.

Usage: check_sim_kinematics.py SESSION.csv L_S G
"""
import csv
import json
import sys

import numpy as np

rows = list(csv.DictReader(open(sys.argv[1])))
l_s, g = float(sys.argv[2]), float(sys.argv[3])
col = lambda k: np.array([float(r[k]) for r in rows])
t, q1, ax, ay, az, gx, gy, gz = (col(k) for k in ["t", "q1_hall", "ax", "ay", "az", "gx", "gy", "gz"])
h = np.diff(t).mean()
assert np.allclose(np.diff(t), h, rtol=1e-9, atol=1e-12), "non-uniform time grid"
qd = (q1[2:] - q1[:-2]) / (2 * h)
qdd = (q1[2:] - 2 * q1[1:-1] + q1[:-2]) / h**2
s = slice(1, -1)
res = {
    "ax": float(np.max(np.abs(ax[s] - (l_s * qdd + g * np.sin(q1[s]))))),
    "ay": float(np.max(np.abs(ay[s] - (l_s * qd**2 + g * np.cos(q1[s]))))),
    "gz": float(np.max(np.abs(gz[s] - qd))),
    "az": float(np.max(np.abs(az))),
    "gxy": float(max(np.max(np.abs(gx)), np.max(np.abs(gy)))),
    "ax_scale": float(np.max(np.abs(ax))),
    "gz_scale": float(np.max(np.abs(gz))),
}
json.dump(res, sys.stdout)
