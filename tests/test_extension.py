"""Bring your own controller or reshaper: ``controller.kind`` / ``reshaping.kind`` naming a
class, its protocol checked before any simulation (bad values exit 2 naming the field), a
relative file resolved against the scenario's folder or the current one, and user systems
without the optional ports running and verified."""

import dataclasses
import json

import numpy as np
import pytest

from drake_exo.blocks.exoskeleton import PlantModel
from drake_exo.blocks.plugins import option_values
from drake_exo.cli import main
from drake_exo.diagram import build_diagram
from drake_exo.laws.desired_trajectory import DesiredTrajectory
from drake_exo.results.reader import load_results
from drake_exo.scenario import load_scenario

PLUGINS = '''
import numpy as np
from pydrake.systems.framework import LeafSystem
from drake_exo.blocks.controller_protocol import ControllerBase
from drake_exo.blocks.reshaper_protocol import ReshaperBase


class NotASystem:
    def __init__(self, setup):
        self.setup = setup


def _vector_ports(system, inputs, outputs):
    for name, size in inputs:
        system.DeclareVectorInputPort(name, size)
    for name, size in outputs:
        system.DeclareVectorOutputPort(name, size, lambda context, out: out.SetZero(),
                                       prerequisites_of_calc={system.nothing_ticket()})


class WrongStateSize(LeafSystem):
    def __init__(self, setup):
        super().__init__()
        _vector_ports(self, [("state", 3), ("reference", 6), ("tau_e", 2)], [("tau", 2)])


class NoTau(LeafSystem):
    def __init__(self, setup):
        super().__init__()
        _vector_ports(self, [("state", 4), ("reference", 6), ("tau_e", 2)], [("torque", 2)])


class FailingInit(ControllerBase):
    def __init__(self, setup):
        raise ValueError("no gains given")


class Hold(ControllerBase):
    def __init__(self, setup, gain=1.0):
        super().__init__(setup)
        self.gain = gain

    def control(self, t, x, m):
        return -self.gain * (m.q - m.q_r)


class RawPD(LeafSystem):
    """A raw LeafSystem (no ControllerBase, no diagnostics, no adaptive_state):
    tau = G(q) - 40 z1 - 4 z1dot - tau_e."""

    def __init__(self, setup):
        super().__init__()
        self.dynamics = setup.dynamics
        self.y = self.DeclareVectorInputPort("state", 4)
        self.r = self.DeclareVectorInputPort("reference", 6)
        self.e = self.DeclareVectorInputPort("tau_e", 2)
        self.DeclareVectorOutputPort("tau", 2, self.calc)

    def calc(self, context, out):
        y, r, e = self.y.Eval(context), self.r.Eval(context), self.e.Eval(context)
        G = self.dynamics.terms(y[0], y[1], 0.0, 0.0)[2]
        out.SetFromVector(G - 40.0 * (y[:2] - r[:2]) - 4.0 * (y[2:] - r[2:4]) - e)


class Offset(ReshaperBase):
    """x_d = x_d* + s(t) gain F, F the first measured force above 2 N (at t0), s the quintic
    10u³ − 15u⁴ + 6u⁵ from 0 to 1 over 0.2 s (C²; the protocol's reference is C¹)."""

    def __init__(self, setup, gain=5e-4):
        super().__init__(setup, initial_memory=())
        self.gain = gain

    def update(self, t, F_h, memory):
        if memory or np.linalg.norm(F_h) <= 2.0:
            return None
        return (t, self.gain * F_h)

    def reference(self, t, memory):
        out = self.desired_star(t)
        if memory:
            t0, offset = memory
            u = min(max((t - t0) / 0.2, 0.0), 1.0)
            ramp = (u ** 3 * (10 - 15 * u + 6 * u * u), 30 * (u * (1 - u)) ** 2 / 0.2,
                    60 * u * (1 - u) * (1 - 2 * u) / 0.04)
            for row, factor in enumerate(ramp):
                out[row] += factor * offset
        return out


class WrongForceSize(LeafSystem):
    def __init__(self, setup):
        super().__init__()
        _vector_ports(self, [("F_h", 3)], [("desired", 6), ("x_d", 2), ("xdot_d", 2),
                                           ("xddot_d", 2)])


class Feedthrough(LeafSystem):
    """desired computed from F_h directly (an algebraic loop waiting to happen)."""

    def __init__(self, setup):
        super().__init__()
        self.F = self.DeclareVectorInputPort("F_h", 2)
        for name, size in (("desired", 6), ("x_d", 2), ("xdot_d", 2), ("xddot_d", 2)):
            self.DeclareVectorOutputPort(name, size, lambda c, o, s=size: o.SetFromVector(
                np.resize(self.F.Eval(c), s)))
'''


@pytest.fixture(scope="module")
def plugins(tmp_path_factory):
    path = tmp_path_factory.mktemp("user") / "plugins.py"
    path.write_text(PLUGINS)
    return path


FAST = ["--duration", "0.1", "--quiet", "--no-figures"]

#: (id, overrides, the field the message names, a fragment of the reason).
BAD_KINDS = [
    ("unknown controller", ["controller.kind=blf_nnn"], "controller.kind", "unknown kind"),
    ("module not found", ["controller.kind=no_such_module_xyz:Ctrl"], "controller.kind",
     "module 'no_such_module_xyz' not found"),
    ("file not found", ["controller.kind={dir}/missing.py:Ctrl"], "controller.kind",
     "no such file"),
    ("no such class", ["controller.kind={plugins}:Missing"], "controller.kind",
     "has no class 'Missing'"),
    ("class not a system", ["controller.kind={plugins}:NotASystem"], "controller.kind",
     "is not a Drake system"),
    ("wrong port size", ["controller.kind={plugins}:WrongStateSize"], "controller.kind",
     "input port 'state' has size 3, the protocol feeds 4"),
    ("missing output", ["controller.kind={plugins}:NoTau"], "controller.kind",
     "no output port 'tau'"),
    ("constructor fails", ["controller.kind={plugins}:FailingInit"], "controller.kind",
     "raised ValueError: no gains given"),
    ("unknown option", ["controller.kind={plugins}:Hold", "controller.options={nope: 1.0}"],
     "controller.options", "does not take these options"),
    ("options of a built-in", ["controller.options={gain: 1.0}"], "controller.options",
     "the built-in kind 'blf_nn' takes no options"),
    ("unknown reshaper", ["reshaping.kind=pdnn2"], "reshaping.kind", "unknown kind"),
    ("reshaper module not found", ["reshaping.kind=no_such_module_xyz:R"], "reshaping.kind",
     "not found"),
    ("reshaper not a system", ["reshaping.kind={plugins}:NotASystem"], "reshaping.kind",
     "is not a Drake system"),
    ("reshaper wrong port size", ["reshaping.kind={plugins}:WrongForceSize"],
     "reshaping.kind", "input port 'F_h' has size 3, the protocol feeds 2"),
    ("a controller as reshaper", ["reshaping.kind={plugins}:NoTau"], "reshaping.kind",
     "no input port 'F_h'"),
    ("reshaper feedthrough", ["reshaping.kind={plugins}:Feedthrough"], "reshaping.kind",
     "depends directly on input ['F_h']"),
    ("enabled false contradicts kind", ["reshaping.kind=exact_qp", "reshaping.enabled=false"],
     "reshaping.enabled", "contradicts kind: 'exact_qp'"),
]


@pytest.mark.parametrize("overrides, field, fragment",
                         [case[1:] for case in BAD_KINDS], ids=[c[0] for c in BAD_KINDS])
def test_bad_kinds_exit_2_naming_the_field(overrides, field, fragment, plugins, tmp_path,
                                           capsys):
    sets = []
    for text in overrides:
        text = text.replace("{plugins}", str(plugins)).replace("{dir}", str(tmp_path))
        sets += ["--set", text]
    out = tmp_path / "out"
    assert main(["simulate", *sets, *FAST, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"field '{field}'" in err and fragment in err, err
    assert "command line (--set " in err  # the option that gave the value
    assert not out.exists() and not list(tmp_path.glob(".out.partial*"))


def test_a_relative_file_is_found_beside_the_scenario_or_in_the_current_folder(
        plugins, tmp_path, monkeypatch):
    folder = tmp_path / "study"
    folder.mkdir()
    (folder / "mine.py").write_text(plugins.read_text())
    scenario = folder / "scenario.yaml"
    scenario.write_text("duration: 1.0\ncontroller:\n  kind: mine.py:Hold\n"
                        "  options: {gain: 2.5}\nreshaping:\n  kind: mine.py:Offset\n")
    monkeypatch.chdir(tmp_path)  # not the scenario's folder
    exo = build_diagram(load_scenario(scenario))
    assert type(exo.controller).__name__ == "Hold" and exo.controller.gain == 2.5
    assert type(exo.reshaper).__name__ == "Offset"
    # the same kind on the command line is relative to the current folder: not found here
    with pytest.raises(Exception, match=r"no such file .*mine.py.*relative to") as e:
        build_diagram(load_scenario("subject1", ["controller.kind=mine.py:Hold"]))
    assert "command line (--set controller.kind=mine.py:Hold)" in str(e.value)
    monkeypatch.chdir(folder)
    assert type(build_diagram(load_scenario("subject1", ["controller.kind=mine.py:Hold"])
                              ).controller).__name__ == "Hold"


def test_options_that_read_as_numbers_are_numbers():
    assert option_values({"a": "1e-3", "b": "name", "c": [1.0, 2.0], "d": True}) == {
        "a": 1e-3, "b": "name", "c": [1.0, 2.0], "d": True}
    scenario = load_scenario("subject1", ["controller.kind=m.py:C",
                                          "controller.options={a: 1e-3, b: [1, 2], c: x}"])
    assert option_values(scenario.controller.options) == {"a": 1e-3, "b": [1.0, 2.0],
                                                          "c": "x"}


@pytest.fixture(scope="module")
def raw_run(plugins, tmp_path_factory):
    """A raw user controller (no diagnostics, no adaptive state) with a user reshaper, through
    the CLI, then verified."""
    out = tmp_path_factory.mktemp("raw") / "run"
    pulse = ("human_force.pulses=[{onset: 0.1, duration: 1.0, amplitude: [12.0, 6.0], "
             "rise_time: 0.1}]")
    assert main(["simulate", "--set", f"controller.kind={plugins}:RawPD", "--set",
                 f"reshaping.kind={plugins}:Offset", "--set", pulse, "--duration", "0.4",
                 "--quiet", "--no-figures", "--out", str(out)]) == 0
    code = main(["verify", str(out)])
    return out, code


def test_user_systems_without_the_optional_ports_run_and_verify(raw_run):
    out, code = raw_run
    scenario, s = load_results(out)
    assert code == 0
    # τ is the raw law (recomputed with the plant's gravity, not the closed form it used)
    model = PlantModel.of_subject(dataclasses.replace(scenario.subject, mass_scale=1.0))
    y, r, e = s["state"], s["joint_reference"], s["tau_e"]
    tau = np.array([model.gravity(y[k, :2]) for k in range(len(y))]) - 40.0 * (
        y[:, :2] - r[:, :2]) - 4.0 * (y[:, 2:] - r[:, 2:4]) - e
    np.testing.assert_allclose(s["tau_command"], tau, rtol=0, atol=1e-9)
    # the diagram's diagnostics: z1 = q − q_r*, V1 of (32); nothing logged of a state
    np.testing.assert_allclose(s["diag_z1_shoulder"], y[:, 0] - r[:, 0], rtol=0, atol=1e-15)
    assert s["adaptive_state"].shape[1] == 0
    # the reshaper: an offset ramping to 5e-4 F of one measured sample over 0.2 s, then held
    offset = s["x_d"] - DesiredTrajectory(scenario.desired_trajectory).sample(s["t"])
    on = np.flatnonzero(np.any(offset != 0.0, axis=1))
    assert len(on) > 20 and np.all(np.diff(on) == 1)
    held = on[s["t"][on] > s["t"][on[0]] + 0.2]
    assert len(held) > 3 and np.ptp(offset[held], axis=0).max() < 1e-15
    candidates = 5e-4 * s["F_measured_sensor"]
    assert np.min(np.max(np.abs(candidates - offset[held[0]]), axis=1)) < 1e-15


def test_verify_says_which_claims_need_the_blf_or_the_window(raw_run):
    claims = {c["id"]: c for c in json.loads(
        (raw_run[0] / "verification" / "verification.json").read_text())["claims"]}
    for cid in ("laws.tau", "proof.V2dot_53", "prior.C", "theorem4.K2", "theorem4.lyapunov"):
        assert claims[cid]["status"] == "n/a" and "a user controller" in claims[cid]["detail"]
    for cid in ("reference.curve", "reference.network", "reshape.window", "theorem3.settle"):
        assert claims[cid]["status"] == "n/a" and "a user reshaper" in claims[cid]["detail"]
    for cid in ("theorem5.barrier", "consistency.z1", "consistency.V1", "impedance.model_8",
                "box.x_d", "joints.limits", "consistency.summary.scenario"):
        assert claims[cid]["status"] == "pass", cid
