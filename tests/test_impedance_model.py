"""ImpedanceModel (8) against the closed-form response of a damped second-order system."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_exo.config_io import ConfigError
from drake_exo.impedance_model import ImpedanceConfig, ImpedanceModel

X0 = np.array([0.30, -0.32])
X_D = np.array([0.31, -0.30])
F_H = np.array([8.0, -5.0])


def _closed_form(m, d, k, e0, f, t):
    """x_r − x_d of m ë + d ė + k e = f, e(0) = e0, ė(0) = 0 (roots may be complex)."""
    r1, r2 = np.roots([m, d, k]).astype(complex)
    e_inf = f / k
    # e = e_inf + a e^{r1 t} + b e^{r2 t}, a + b = e0 − e_inf, r1 a + r2 b = 0.
    a = (e0 - e_inf) * r2 / (r2 - r1)
    b = (e0 - e_inf) - a
    return (e_inf + a * np.exp(r1 * t) + b * np.exp(r2 * t)).real


def _simulate(config, times):
    builder = DiagramBuilder()
    model = builder.AddNamedSystem("impedance", ImpedanceModel(config, X0))
    for name, value in (("desired", np.r_[X_D, np.zeros(4)]), ("F_h", F_H)):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), model.GetInputPort(name))
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-10,
                                         max_step_size=0.01), simulator)
    ctx = model.GetMyContextFromRoot(simulator.get_mutable_context())
    positions, accelerations = [], []
    for t in times:
        simulator.AdvanceTo(t)
        positions.append(model.GetOutputPort("x_r").Eval(ctx).copy())
        accelerations.append(model.GetOutputPort("xddot_r").Eval(ctx).copy())
        parts = [model.GetOutputPort(name).Eval(ctx) for name in ("x_r", "xdot_r", "xddot_r")]
        np.testing.assert_array_equal(model.GetOutputPort("reference").Eval(ctx),
                                      np.concatenate(parts))
    return np.array(positions), np.array(accelerations)


@pytest.mark.parametrize("damping", [[60.0, 60.0], [10.0, 4.0]])  # over- and underdamped
def test_constant_push_follows_the_closed_form_and_settles_at_k_inverse_f(damping):
    config = ImpedanceConfig(damping=damping)
    times = np.linspace(0.0, 3.0, 31)
    positions, accelerations = _simulate(config, times)
    for axis in range(2):
        m, d, k = config.inertia[axis], config.damping[axis], config.stiffness[axis]
        expected = X_D[axis] + _closed_form(m, d, k, X0[axis] - X_D[axis], F_H[axis], times)
        np.testing.assert_allclose(positions[:, axis], expected, rtol=0, atol=1e-8)
    final, _ = _simulate(config, [20.0])
    np.testing.assert_allclose(final[0], X_D + F_H / np.array(config.stiffness), atol=1e-9)
    # ẍ_r at t = 0 is (F_h − K(x_r − x_d))/M, straight from (8).
    np.testing.assert_allclose(
        accelerations[0], (F_H - np.array(config.stiffness) * (X0 - X_D))
        / np.array(config.inertia), rtol=1e-12)


def test_feedthrough_only_into_the_acceleration():
    model = ImpedanceModel(ImpedanceConfig(), X0)
    names = [model.get_output_port(i).get_name() for i in range(4)]
    assert names == ["reference", "x_r", "xdot_r", "xddot_r"]
    for j in (1, 2):
        assert not any(model.HasDirectFeedthrough(i, j) for i in range(2))
    assert all(model.HasDirectFeedthrough(i, j) for i in range(2) for j in (0, 3))


def test_disabled_model_passes_the_desired_trajectory():
    model = ImpedanceModel(ImpedanceConfig(enabled=False), X0)
    ctx = model.CreateDefaultContext()
    desired = np.r_[X_D, 0.1, 0.2, -1.0, 2.0]
    model.GetInputPort("desired").FixValue(ctx, desired)
    model.GetInputPort("F_h").FixValue(ctx, F_H)
    for k, out in enumerate(("x_r", "xdot_r", "xddot_r")):
        np.testing.assert_array_equal(model.GetOutputPort(out).Eval(ctx),
                                      desired[2 * k:2 * k + 2])
    np.testing.assert_array_equal(model.GetOutputPort("reference").Eval(ctx), desired)


@pytest.mark.parametrize("field", ["inertia", "damping", "stiffness"])
def test_nonpositive_parameters_are_rejected_by_name(field):
    config = dataclasses.replace(ImpedanceConfig(), **{field: [1.0, 0.0]})
    with pytest.raises(ConfigError, match="> 0") as info:
        ImpedanceModel(config, X0, source="s.yaml")
    assert info.value.field == f"impedance.{field}"
