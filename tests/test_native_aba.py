"""The articulated-body algorithm in C (``backends/pinocchio/aba.c``, :class:`abareplay.NativeABA`)
against Pinocchio's ``aba``: the same accelerations to rounding on trees of every joint kind it
takes (revolute and prismatic, about the frame's axes and unaligned, with armature), none for
a kind it does not (the replay then stays on Pinocchio), and its RK4 replay the same as the
loop over Pinocchio's ``aba`` at every level."""

from __future__ import annotations

import numpy as np
import pytest

from motionsketch_cli.backends.pinocchio.kinematics import available
from motionsketch_cli.native import lib

from .helpers import compile_errors

pytestmark = pytest.mark.skipif(not available(), reason="needs the robots extra (Pinocchio)")

#: A tree of every kind the C code takes: an unaligned revolute axis, an unaligned prismatic
#: one, a branch off the first link, masses off the joints' axes.
TREE = """<robot name="tree">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.1 0.02 -0.3"/><mass value="1.3"/>
    <inertia ixx="0.05" ixy="0.001" ixz="0.002" iyy="0.04" iyz="-0.003" izz="0.02"/>
  </inertial></link>
  <link name="b"><inertial><origin xyz="0 0.1 -0.2" rpy="0.3 0.1 0.2"/><mass value="0.7"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.015"/></inertial>
  </link>
  <link name="c"><inertial><origin xyz="0.05 0 0.1"/><mass value="0.4"/>
    <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.004"/></inertial></link>
  <link name="d"><inertial><origin xyz="0 0 -0.1"/><mass value="0.2"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <axis xyz="0.3 0.5 0.81"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="j2" type="prismatic"><parent link="a"/><child link="b"/>
    <origin xyz="0.1 0 -0.4" rpy="0.2 -0.4 0.1"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-1" upper="1" effort="10" velocity="5"/></joint>
  <joint name="j3" type="revolute"><parent link="a"/><child link="c"/>
    <origin xyz="0 0.2 0" rpy="1.0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="j4" type="revolute"><parent link="b"/><child link="d"/>
    <origin xyz="0 0 -0.3"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
</robot>
"""


def _models():
    import pinocchio as pin

    models = {"tree": pin.buildModelFromXML(TREE)}
    try:
        from example_robot_data import load
    except ImportError:
        return models
    for name in ("panda", "ur5"):  # the panda's fingers are prismatic (PY and unaligned)
        models[name] = load(name).model
    return models


@pytest.fixture(scope="module")
def models():
    return _models()


def _native(model):
    from motionsketch_cli.backends.pinocchio.abareplay import NativeABA

    native = NativeABA.of(model, None)
    if native is None:
        pytest.skip("no C compiler")
    return native


@pytest.mark.parametrize("name", ["tree", "panda", "ur5"])
@pytest.mark.parametrize("armature", [0.0, 0.05])
def test_the_c_aba_is_pinocchios(models, name, armature):
    import pinocchio as pin

    if name not in models:
        pytest.skip("needs example-robot-data")
    model = models[name].copy()
    rng = np.random.default_rng(len(name))
    model.armature[:] = armature * rng.uniform(0.5, 1.5, model.nv)
    data = model.createData()
    native = _native(model)
    B = 40
    q = rng.uniform(-2.5, 2.5, (B, model.nq))
    v = rng.normal(scale=3.0, size=(B, model.nv))
    tau = rng.normal(scale=5.0, size=(B, model.nv))
    want = np.array([pin.aba(model, data, q[b], v[b], tau[b]) for b in range(B)])
    got = native.accelerations(q, v, tau)
    assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()
    # gravity alone (v = 0, tau = 0), where a sign error in the base's acceleration shows
    zero = np.zeros((B, model.nv))
    want = np.array([pin.aba(model, data, q[b], zero[b], zero[b]) for b in range(B)])
    assert np.abs(want).max() > 1.0
    assert np.abs(native.accelerations(q, zero, zero) - want).max() <= 1e-12 * np.abs(want).max()


def test_a_joint_of_another_kind_keeps_the_replay_on_pinocchio():
    import pinocchio as pin

    from motionsketch_cli.backends.pinocchio.abareplay import NativeABA

    continuous = TREE.replace('name="j3" type="revolute"', 'name="j3" type="continuous"')
    model = pin.buildModelFromXML(continuous)  # a unit-circle joint: nq = nv + 1
    assert model.nq == model.nv + 1
    assert NativeABA.of(model, None) is None


@pytest.mark.parametrize("name", ["tree", "panda"])
def test_the_c_replay_is_the_loop_over_pinocchios_aba(models, name):
    from motionsketch_cli.backends.pinocchio.abareplay import ABAReplay

    if name not in models:
        pytest.skip("needs example-robot-data")
    model = models[name]
    native = _native(model)
    rng = np.random.default_rng(7)
    nv, K, S = model.nv, 120, 4
    B = np.eye(nv)[:, : nv - 1]  # one joint passive
    h = np.full(K, 1.0 / K)
    U = 0.2 * np.sin(np.linspace(0.0, 3.0, 2 * S * K + 1)[:, None] * np.arange(1, nv))
    start = np.concatenate([rng.uniform(-1, 1, nv), rng.normal(scale=0.3, size=nv)])
    stride = np.array([4, 2, 1])
    fast = ABAReplay(model, B, scale=1.5, native=native).replay(h, U, S, stride, start)
    slow = ABAReplay(model, B, scale=1.5).replay(h, U, S, stride, start)
    assert fast[1] and slow[1]
    scale = np.abs(slow[0]).max()
    assert np.abs(slow[0][-1, -1] - start).max() > 0.1  # it moved
    assert np.abs(fast[0] - slow[0]).max() <= 1e-11 * scale
    # torques that overflow: both lose the finite numbers at the same knots
    with np.errstate(all="ignore"):
        fast = ABAReplay(model, B, native=native).replay(h, 1e160 * np.ones_like(U), S, stride,
                                                          start)
        slow = ABAReplay(model, B).replay(h, 1e160 * np.ones_like(U), S, stride, start)
    assert not fast[1] and not slow[1]
    np.testing.assert_array_equal(np.isfinite(fast[0]), np.isfinite(slow[0]))


@pytest.mark.skipif(lib._compiler() is None, reason="no C compiler")
def test_the_aba_library_compiles_cleanly_under_wall_werror(tmp_path):
    from motionsketch_cli.backends.pinocchio.abareplay import aba_source

    assert compile_errors(tmp_path, aba_source()) == ""
