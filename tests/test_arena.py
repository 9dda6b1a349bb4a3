"""The loop's compiled memory (mjforce.compiled.arena): parts of one vector, one view of MuJoCo's data."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjforce.compiled.arena import mujoco_view, pack, piece

_XML = """<mujoco><worldbody><body><joint name="j" type="hinge"/><geom size="0.1"/>
<site name="s"/></body></worldbody><actuator><motor joint="j"/></actuator>
<sensor><framepos objtype="site" objname="s"/></sensor></mujoco>"""


def test_parts_are_views_of_one_vector() -> None:
    a, b, c = np.arange(3.0), np.zeros((2, 2)), np.array([7.0])
    arena = pack([a, b, c, np.zeros(0)])
    assert arena.where.tolist() == [0, 3, 7, 8, 8]
    assert np.array_equal(arena.view(1), b.ravel()) and arena.view(3).size == 0
    arena.view(2)[0] = 9.0  # Python writes the arena ...
    assert arena.data[7] == 9.0
    piece(arena.data, arena.where, 0)[:] = -1.0  # ... and so does compiled code
    assert np.array_equal(arena.view(0), [-1.0, -1.0, -1.0])
    assert a[0] == 0.0  # the parts are copies of what was packed


def test_one_view_reads_and_writes_mujocos_arrays() -> None:
    m = mujoco.MjModel.from_xml_string(_XML)
    d = mujoco.MjData(m)
    d.qpos[0], d.ctrl[0] = 0.3, 1.5
    mujoco.mj_forward(m, d)
    arrays = [d.qpos, d.ctrl, d.site_xpos[0], d.sensordata]
    view, at = mujoco_view(d, arrays)
    for arr, o in zip(arrays, at, strict=True):
        assert np.array_equal(view[o : o + arr.size], arr.ravel())
    view[at[1]] = -2.0
    assert d.ctrl[0] == -2.0
    with pytest.raises(RuntimeError, match="one float64 buffer"):
        mujoco_view(d, [d.qpos, np.zeros(3)])  # not MuJoCo's
    with pytest.raises(RuntimeError, match="one float64 buffer"):
        mujoco_view(d, [d.xpos[:, 0]])  # not contiguous (two bodies, a column)
