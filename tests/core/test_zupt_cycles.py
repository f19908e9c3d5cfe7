"""devtools.zupt_cycles: the per-cycle figures of the stride scaling's update, on a synthetic walk whose
true stride is known (tests/core/test_stride_scale.synthetic_walk), and the gate's bookkeeping."""
import numpy as np

from gaip_mocap.devtools import zupt_cycles as Z
from gaip_mocap.gaip_blender import stride_scale as ss

from test_stride_scale import FPS, synthetic_walk


def test_the_update_displacement_is_the_true_stride_of_the_synthetic_walk():
    trans, joints, contact, ori, acc, true_z = synthetic_walk()
    lev = ss.levers(ori[:, ss.LEG_SENSORS])
    t0, t1 = ss.mid_stances(contact[:, 0])[1:3]
    rate = np.stack([ss._rate(lev[:, 0], t, FPS) for t in (t0, t1)])
    disp, miss = Z.update_displacement(lev[t0:t1 + 1, 0], rate, acc[t0:t1 + 1, ss.LEGS[0][0]], FPS)
    assert abs(disp[1] - (true_z[t1] - true_z[t0])) < 0.03 and abs(disp[0]) < 1e-9   # a stride, straight on
    assert np.linalg.norm(miss) < 0.05                                                  # still at both ends


def test_the_summary_counts_what_each_gate_keeps():
    good = ({6: (np.array([0.0, 1.0]), np.zeros(3))}, np.array([0.0, 0.9]), np.array([0.0, 1.05]))
    bad = ({6: (np.array([0.0, 2.0]), np.array([0.8, 0.0, 0.0]))}, np.array([0.0, 0.9]), np.array([0.0, 1.0]))
    s = Z.summary([good, good, bad], 6, [None, 0.5])
    assert s["n"] == 3 and s["gated"][None][0] == 3 and s["gated"][0.5][0] == 2 and np.isclose(s["gated"][0.5][1], 0.05)
    assert np.isclose(s["update_err"], 0.05) and np.isclose(s["take_err"], 0.15)
    assert np.isclose(s["true_over_update"], 1.05) and s["miss"] == 0.0
