"""The one place that wires Fig. 2: ``build_diagram(scenario)``.

One flat diagram of leaf systems, grouped by the paper's block diagram (``BLOCKS``):

    human ──F_h──▶ exoskeleton ◀──τ── inner_loop ◀──q_r*── outer_loop ◀──F_measured── human
      ▲                 │  ▲
      └──── state ──────┘  └── f_dis ── disturbance

* ``human``: the force source (scripted, virtual human or replay) and the force sensor; the
  true force acts on the plant, the measured one is all the controller and the reshaper see.
* ``outer_loop``: the outer-loop decision of Fig. 2 — trajectory reshaper (QP (19)-(21) by
  the LVI-PDNN (27), or the one ``reshaping.kind`` selects: ``make_reshaper``), impedance
  model (8), task-to-joint inverse kinematics.
* ``inner_loop``: the inner-loop control — τ_e = Jᵀ F_measured, the BLF adaptive controller
  (43)-(48) (or the one ``controller.kind`` selects: ``make_controller``) and the
  actuators' torque saturation.
* ``exoskeleton``: the continuous MultibodyPlant (1) with the handle force, −f_dis and the
  mechanical stops at the joint limits (``exoskeleton.JointStops``) applied.
* ``disturbance``: f_dis of (1).

A kind may name a user's class (``blocks.plugins``): it is constructed and checked against
its block's protocol (``blocks.controller_protocol``, ``blocks.reshaper_protocol``) here,
before any simulation; the outputs the protocol makes optional are filled in (the tracking
diagnostics, constant window outputs) so every run logs the same signals.

The blocks are not nested subdiagrams: every level of nesting costs the integrator at each
step (its continuous state becomes a vector of vectors; README, "Performance"). The grouping
is kept in ``BLOCKS`` and drawn as Graphviz clusters by ``results.rendering``.

The equations the blocks evaluate come in as one set (``laws``, the paper's by default), so a
study can swap one law for another without touching a block.
"""

import dataclasses
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort, System
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Gain,
    LogVectorOutput,
    Multiplexer,
    VectorLogSink,
)

from drake_exo.blocks.actuators import AddActuators
from drake_exo.blocks.baseline_controllers import (
    BLFFixedController,
    ComputedTorqueController,
    PDGravityController,
)
from drake_exo.blocks.blf_adaptive_controller import BLFAdaptiveController
from drake_exo.blocks.controller_config import CONTROLLER_KINDS
from drake_exo.blocks.controller_protocol import (
    CONTROLLER_INPUTS,
    CONTROLLER_OPTIONAL_INPUTS,
    CONTROLLER_OUTPUTS,
    ControllerSetup,
    optional_controller_outputs,
)
from drake_exo.blocks.disturbance import AddDisturbance
from drake_exo.blocks.encoders import Encoders
from drake_exo.blocks.exoskeleton import (
    HANDLE_BODY,
    AddExoskeletonPlant,
    ExoskeletonPlant,
    JointStops,
    PlantModel,
)
from drake_exo.blocks.human_force import AddHumanForce
from drake_exo.blocks.impedance_model import AddImpedanceModel, ImpedanceModel
from drake_exo.blocks.interaction import HandleForce, InteractionTorque
from drake_exo.blocks.joint_reference import JointReference
from drake_exo.blocks.latched_reshaper import LATCHED_KINDS, LatchedReshaper
from drake_exo.blocks.plugins import check_ports, construct, load_class, option_values
from drake_exo.blocks.reshaper_protocol import (
    RESHAPER_DEFAULTS,
    RESHAPER_INPUTS,
    RESHAPER_OUTPUTS,
    ReshaperSetup,
    optional_reshaper_outputs,
)
from drake_exo.blocks.sampled_controller import sampled_if_configured
from drake_exo.blocks.tracking_diagnostics import TrackingDiagnostics
from drake_exo.blocks.trajectory_reshaper import RESHAPER_KINDS, TrajectoryReshaper
from drake_exo.config_io import ConfigError
from drake_exo.laws.controller_parameters import controller_parameters
from drake_exo.laws.desired_trajectory import DesiredTrajectory
from drake_exo.laws.kinematics import ArmDynamics, ArmKinematics
from drake_exo.laws.law_set import PAPER_LAWS, Laws
from drake_exo.scenario import Scenario, blame_overrides

__all__ = ["BLOCKS", "LOG_SUFFIXES", "ExoDiagram", "LoggedSignal", "build_diagram", "logged_output",
           "make_controller", "make_reshaper"]

#: The blocks of Fig. 2 and the names of the systems in each (rendered as clusters).
BLOCKS = {
    "human": ("human_force", "force_sensor"),
    "outer_loop": ("trajectory_reshaper", *(f"reshaper_{name}" for name in RESHAPER_DEFAULTS),
                   "impedance_model_inputs", "impedance_model", "impedance_model_outputs",
                   "joint_reference"),
    "inner_loop": ("encoders", "interaction_torque", "interaction_torque_sample", "controller",
                   "controller_diagnostics",
                   "actuators", "actuator_faults"),
    "exoskeleton": ("plant", "scene_graph", "handle_force", "minus_f_dis", "joint_stops",
                    "applied_generalized_force"),
    "disturbance": ("disturbance", "disturbance_bias", "disturbance_sum"),
}
#: Exported outputs that exist only when configured (``measured_state``: faulty encoders;
#: ``controller_sample``, ``sample_adaptive_state``: ``controller.update: sampled``);
#: ``log_periods`` may name them either way.
OPTIONAL_OUTPUTS = ("measured_state", "adaptive_state_derivative", "controller_sample",
                    "sample_adaptive_state")
#: A logged name "<output><suffix>" logs <output> a second time, at another period.
LOG_SUFFIXES = ("_adaptive", "_sensor")


def logged_output(name: str) -> str:
    """The exported output a logged name stands for (``LOG_SUFFIXES``)."""
    for suffix in LOG_SUFFIXES:
        if name.endswith(suffix):
            return name[:-len(suffix)]
    return name


@dataclasses.dataclass(frozen=True)
class LoggedSignal:
    """Where a logged output is kept: its period's VectorLogSink and its rows in that log."""

    sink: VectorLogSink
    rows: slice

    def samples(self, root_context) -> tuple[np.ndarray, np.ndarray]:
        """(sample times (K,), values (K, size)), copies, from ``root_context``'s log."""
        log = self.sink.FindLog(root_context)
        return log.sample_times().copy(), log.data()[self.rows].T.copy()


@dataclasses.dataclass
class ExoDiagram:
    """The built diagram and handles to the systems a run inspects."""

    diagram: Diagram
    exo: ExoskeletonPlant
    kinematics: ArmKinematics
    desired: DesiredTrajectory
    reshaper: System  # TrajectoryReshaper, LatchedReshaper or a user's (reshaping.kind)
    impedance: ImpedanceModel
    controller: System  # BLFAdaptiveController, a baseline or a user's (controller.kind)
    q0: np.ndarray
    #: Where each logged exported output is (``build_diagram``'s ``log_periods``).
    loggers: dict[str, LoggedSignal] = dataclasses.field(default_factory=dict)

    @property
    def plant(self):
        return self.exo.plant


def _nominal_plant(scenario: Scenario) -> ExoskeletonPlant:
    """The subject the controller assumes: the scenario's subject at its nominal mass
    (``mass_scale`` models a subject heavier or lighter than the controller believes)."""
    nominal = dataclasses.replace(scenario.subject, mass_scale=1.0)
    return AddExoskeletonPlant(DiagramBuilder(), nominal)


def _base_folder(scenario: Scenario, field: str) -> Path:
    """Where a relative file named by ``field`` is found: the current folder when the field
    was set on the command line (``--set``) or the scenario comes from no file, else the
    scenario file's folder."""
    on_command_line = any(field == key or field.startswith(f"{key}.")
                          for key in scenario.overrides)
    source = Path(scenario.source)
    return Path.cwd() if on_command_line or not source.is_file() else source.resolve().parent


def _user_system(scenario: Scenario, section: str, setup, protocol: dict) -> System:
    """The user class named by ``<section>.kind``, constructed with ``<section>.options``
    and checked against ``protocol`` (``plugins.check_ports``'s keyword arguments). A
    ConfigError names the field (or the command-line option that set it)."""
    config = getattr(scenario, section)
    field = f"{section}.kind"
    try:
        cls = load_class(config.kind, scenario.source, field, _base_folder(scenario, field))
        system = construct(cls, setup, option_values(config.options), scenario.source, field,
                           f"{section}.options")
        check_ports(system, scenario.source, field, **protocol)
    except ConfigError as e:
        raise blame_overrides(e, scenario.overrides) from None
    return system


def make_controller(scenario: Scenario, laws: Laws = PAPER_LAWS) -> System:
    """The inner-loop controller ``controller.kind`` selects (``blf_nn``: the paper's; a
    baseline; or a user class of the protocol of ``blocks.controller_protocol``), built for
    the nominal subject (its prior and its model)."""
    config = scenario.controller
    nominal = _nominal_plant(scenario)
    if config.kind == "pd_gravity":
        return PDGravityController(config, nominal)
    if config.kind == "computed_torque":
        return ComputedTorqueController(config, nominal)
    if config.kind not in CONTROLLER_KINDS:
        setup = ControllerSetup(config=config, nominal=nominal,
                                dynamics=ArmDynamics.from_plant(nominal.plant), laws=laws)
        return _user_system(scenario, "controller", setup, dict(
            inputs=CONTROLLER_INPUTS, outputs=CONTROLLER_OUTPUTS,
            optional_inputs=CONTROLLER_OPTIONAL_INPUTS,
            optional_outputs=optional_controller_outputs()))
    parameters = controller_parameters(config, nominal.geometry, PlantModel(nominal),
                                       laws.fit_prior)
    if config.kind == "blf_fixed":
        return BLFFixedController(config, parameters, laws)
    return BLFAdaptiveController(parameters, laws)


def make_reshaper(scenario: Scenario, desired: DesiredTrajectory,
                  laws: Laws = PAPER_LAWS) -> System:
    """The trajectory reshaper ``reshaping.kind`` selects: ``pdnn`` (the paper's,
    ``TrajectoryReshaper``), ``none`` (the same block without its latch: x_d* unchanged),
    ``exact_qp`` and ``closed_form`` (``LatchedReshaper``), or a user class of the protocol
    of ``blocks.reshaper_protocol``."""
    config, kind = scenario.reshaping, scenario.reshaping.active_kind
    if kind == "pdnn":
        return TrajectoryReshaper(config, desired, scenario.duration, laws)
    if kind == "none":
        return TrajectoryReshaper(dataclasses.replace(config, enabled=False), desired,
                                  scenario.duration, laws)
    setup = ReshaperSetup(config=config, desired=desired, duration=scenario.duration,
                          laws=laws)
    if kind in LATCHED_KINDS:
        return LatchedReshaper(setup, kind)
    assert kind not in RESHAPER_KINDS, kind
    return _user_system(scenario, "reshaping", setup, dict(
        inputs=RESHAPER_INPUTS, outputs=RESHAPER_OUTPUTS,
        optional_outputs=optional_reshaper_outputs(config.num_waypoints),
        no_feedthrough=tuple(RESHAPER_OUTPUTS)))


def _output_or_default(builder: DiagramBuilder, system: System, name: str, size: int,
                       value: float) -> OutputPort:
    """``system``'s output ``name``, or a constant source of ``size`` entries ``value``
    named "reshaper_<name>" (an optional output a user's reshaper does not have)."""
    if system.HasOutputPort(name):
        return system.GetOutputPort(name)
    source = builder.AddNamedSystem(f"reshaper_{name}", ConstantVectorSource(np.full(size, value)))
    return source.get_output_port()


def _add_loggers(builder: DiagramBuilder, exports: Mapping[str, OutputPort],
                 log_periods: Mapping[str, float]) -> dict[str, LoggedSignal]:
    """One VectorLogSink per period, behind a Multiplexer of the outputs logged at it
    ("<name>_adaptive", "<name>_sensor" log the output <name> a second time): every
    sink's periodic event is scheduled at every step and dispatched at every sample, so one
    sink per output would multiply that work (README, "Performance")."""
    by_period: dict[float, list[str]] = {}
    for name, period in log_periods.items():
        base = logged_output(name)
        if base in exports:
            by_period.setdefault(float(period), []).append(name)
        elif base not in OPTIONAL_OUTPUTS:
            raise KeyError(f"no exported output {base!r} to log")
    loggers = {}
    for k, (period, names) in enumerate(by_period.items()):
        ports = [exports[logged_output(name)] for name in names]
        sizes = [port.size() for port in ports]
        mux = builder.AddNamedSystem(f"log_{k}_signals", Multiplexer(sizes))
        for i, port in enumerate(ports):
            builder.Connect(port, mux.get_input_port(i))
        sink = LogVectorOutput(mux.get_output_port(), builder, period)
        sink.set_name(f"log_{k}")
        starts = np.concatenate([[0], np.cumsum(sizes)])
        for i, name in enumerate(names):
            loggers[name] = LoggedSignal(sink, slice(int(starts[i]), int(starts[i + 1])))
    return loggers


def build_diagram(scenario: Scenario, log_periods: Mapping[str, float] | None = None, *,
                  laws: Laws = PAPER_LAWS) -> ExoDiagram:
    """Fig. 2 for a validated ``scenario``: every system named, the useful ports exported by
    name; the blocks evaluate ``laws``.

    Exported outputs: ``state`` ([q; q̇]), ``F_h`` (true force), ``F_measured``,
    ``F_sample`` (the sensor's sample at the present instant), ``desired`` ([x_d; ẋ_d; ẍ_d]),
    ``x_d``, ``xdot_d`` (reshaped), ``control_points`` and ``latched_force`` (the reshaper's
    window), ``reference`` ([x_r; ẋ_r; ẍ_r]), ``x_r``, ``xdot_r`` (compliant), ``q_r``,
    ``qdot_r``, ``tau``
    (applied), ``tau_command``, ``tau_e``, ``f_dis``, ``diagnostics``, ``adaptive_state``
    (the controller's weights and observer, layout ``controller.layout.state_slices``),
    ``adaptive_state_derivative`` (its rate), ``joint_reference`` ([q_r*; q̇_r*; q̈_r*], the
    controller's input), with ``controller.update: sampled`` also ``controller_sample`` and
    ``sample_adaptive_state`` (``blocks.sampled_controller``),
    ``residual`` and ``gap`` (PDNN), ``latch_time`` (t_i of the last latched window, −1
    before the first).

    ``log_periods`` (exported output name → period [s]) logs those outputs
    (``ExoDiagram.loggers``; one VectorLogSink per period).
    """
    desired = DesiredTrajectory(scenario.desired_trajectory)
    builder = DiagramBuilder()

    # exoskeleton: the plant (1); F_h at the handle, −f_dis as applied generalized force.
    exo = AddExoskeletonPlant(builder, scenario.subject)
    plant = exo.plant
    kinematics = ArmKinematics(*exo.geometry.lengths)
    q0 = kinematics.inverse(desired(0.0)[0])
    handle = builder.AddNamedSystem(
        "handle_force", HandleForce(plant.GetBodyByName(HANDLE_BODY).index()))
    builder.Connect(handle.get_output_port(), plant.get_applied_spatial_force_input_port())
    # (1) has f_dis on the left-hand side: the plant receives −f_dis as applied force,
    # plus the mechanical stops at the joint limits (which a continuous plant ignores).
    negate = builder.AddNamedSystem("minus_f_dis", Gain(-1.0, 2))
    state = plant.get_state_output_port()
    stops = builder.AddNamedSystem("joint_stops", JointStops(exo.geometry))
    builder.Connect(state, stops.get_input_port())
    applied = builder.AddNamedSystem("applied_generalized_force", Adder(2, 2))
    builder.Connect(negate.get_output_port(), applied.get_input_port(0))
    builder.Connect(stops.get_output_port(), applied.get_input_port(1))
    builder.Connect(applied.get_output_port(), plant.get_applied_generalized_force_input_port())

    # human: force source and sensor.
    force = AddHumanForce(builder, scenario.human_force, desired, kinematics, scenario.seed,
                          scenario.source, laws)
    if force.state_input is not None:
        builder.Connect(state, force.state_input)
    builder.Connect(force.F_true, handle.GetInputPort("F_h"))

    # outer_loop: reshaper (QP by the PDNN), impedance model (8), inverse kinematics.
    reshaper = builder.AddNamedSystem("trajectory_reshaper",
                                      make_reshaper(scenario, desired, laws))
    impedance = AddImpedanceModel(builder, scenario.impedance, desired(0.0)[0], laws=laws)
    joints = builder.AddNamedSystem("joint_reference", JointReference(kinematics, laws))
    # Which sample a check decides on (reshaping.latch_sample): the held one, or the one the
    # sensor takes at that instant.
    decided_on = (force.F_sample if scenario.reshaping.latch_sample == "current"
                  else force.F_measured)
    builder.Connect(decided_on, reshaper.GetInputPort("F_h"))
    builder.Connect(force.F_measured, impedance.F_h)
    builder.Connect(reshaper.GetOutputPort("desired"), impedance.desired)
    builder.Connect(impedance.reference, joints.GetInputPort("task_reference"))

    # inner_loop: τ_e = Jᵀ F_measured, the BLF adaptive controller, actuator saturation.
    interaction = builder.AddNamedSystem("interaction_torque",
                                         InteractionTorque(kinematics, laws))
    controller = builder.AddNamedSystem("controller", sampled_if_configured(
        make_controller(scenario, laws), scenario.controller))  # controller.update
    tau_command, tau = AddActuators(builder, scenario.actuators, exo.geometry.effort_limits,
                                    laws, scenario.loop_time_scale())
    measured_state = sampled_state = state
    if scenario.encoders.active:  # only then: ideal encoders add no system
        encoders = builder.AddNamedSystem("encoders", Encoders(scenario.encoders, scenario.seed))
        builder.Connect(state, encoders.get_input_port())
        measured_state = encoders.GetOutputPort("measured_state")
        sampled_state = encoders.GetOutputPort("measured_sample")
    builder.Connect(measured_state, interaction.GetInputPort("state"))
    builder.Connect(force.F_measured, interaction.GetInputPort("F_measured"))
    if scenario.controller.update == "sampled":
        # Sample, then compute: at t_k a sampled controller reads the samples the encoders and
        # the force sensor take at t_k (their held outputs still show t_{k−1}'s then).
        seen = builder.AddNamedSystem("interaction_torque_sample",
                                      InteractionTorque(kinematics, laws))
        builder.Connect(sampled_state, seen.GetInputPort("state"))
        builder.Connect(force.F_sample, seen.GetInputPort("F_measured"))
        builder.Connect(seen.get_output_port(), controller.GetInputPort("tau_e"))
        builder.Connect(sampled_state, controller.GetInputPort("state"))
    else:
        builder.Connect(interaction.get_output_port(), controller.GetInputPort("tau_e"))
        builder.Connect(measured_state, controller.GetInputPort("state"))
    builder.Connect(joints.GetOutputPort("joint_reference"),
                    controller.GetInputPort("reference"))
    builder.Connect(controller.GetOutputPort("tau"), tau_command)
    builder.Connect(tau, plant.get_actuation_input_port())

    # disturbance: f_dis of (1).
    f_dis = AddDisturbance(builder, scenario.disturbance)
    builder.Connect(f_dis, negate.get_input_port())
    if controller.HasInputPort("f_dis"):  # observer_error: oracle (analysis only)
        builder.Connect(f_dis, controller.GetInputPort("f_dis"))

    exports: dict[str, OutputPort] = {
        "state": state,
        "F_h": force.F_true,
        "F_measured": force.F_measured,
        "f_dis": f_dis,
        "tau": tau,
        "tau_command": controller.GetOutputPort("tau"),
        "tau_e": interaction.get_output_port(),
    }
    for name in ("desired", "x_d", "xdot_d"):
        exports[name] = reshaper.GetOutputPort(name)
    for name, size in optional_reshaper_outputs(scenario.reshaping.num_waypoints).items():
        exports[name] = _output_or_default(builder, reshaper, name, size,
                                           RESHAPER_DEFAULTS[name])
    exports["F_sample"] = force.F_sample
    exports["reference"] = impedance.reference
    exports["x_r"], exports["xdot_r"] = impedance.x_r, impedance.xdot_r
    for name in ("q_r", "qdot_r", "joint_reference"):
        exports[name] = joints.GetOutputPort(name)
    monitor = None
    if not (controller.HasOutputPort("diagnostics") and controller.HasOutputPort(
            "adaptive_state")):  # a user's controller without them
        monitor = builder.AddNamedSystem("controller_diagnostics",
                                         TrackingDiagnostics(scenario.controller.k_d))
        builder.Connect(measured_state, monitor.GetInputPort("state"))
        builder.Connect(joints.GetOutputPort("joint_reference"),
                        monitor.GetInputPort("reference"))
    for name in ("diagnostics", "adaptive_state", "adaptive_state_derivative",
                 "controller_sample", "sample_adaptive_state"):
        if controller.HasOutputPort(name):  # baselines have no adaptive state rate
            exports[name] = controller.GetOutputPort(name)
        elif monitor is not None and monitor.HasOutputPort(name):
            exports[name] = monitor.GetOutputPort(name)
    if measured_state is not state:
        exports["measured_state"] = measured_state
    for name, port in exports.items():
        builder.ExportOutput(port, name)
    loggers = _add_loggers(builder, exports, log_periods or {})
    diagram = builder.Build()
    diagram.set_name("drake_exo")
    return ExoDiagram(diagram=diagram, exo=exo, kinematics=kinematics, desired=desired,
                      reshaper=reshaper, impedance=impedance, controller=controller, q0=q0,
                      loggers=loggers)
