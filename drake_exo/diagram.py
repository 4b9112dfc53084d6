"""The one place that wires Fig. 2: ``build_diagram(scenario)``.

The top level mirrors the paper's block diagram:

    human ──F_h──▶ exoskeleton ◀──τ── inner_loop ◀──q_r*── outer_loop ◀──F_measured── human
      ▲                 │  ▲
      └──── state ──────┘  └── f_dis ── disturbance

* ``human``: the force source (scripted, virtual human or replay) and the force sensor;
  it outputs the true force (which acts on the plant) and the measured one (which is all the
  controller and the reshaper see).
* ``outer_loop``: the outer-loop decision of Fig. 2 — trajectory reshaper (QP (19)-(21) by
  the LVI-PDNN (27)), impedance model (8), task-to-joint inverse kinematics.
* ``inner_loop``: the inner-loop control — τ_e = Jᵀ F_measured, the BLF adaptive controller
  (43)-(48) and the actuators' torque saturation.
* ``exoskeleton``: the continuous MultibodyPlant (1) with the handle force, −f_dis and the
  mechanical stops at the joint limits (``exoskeleton.JointStops``) applied.
* ``disturbance``: f_dis of (1).
"""

import dataclasses
from collections.abc import Mapping

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import Adder, Gain, LogVectorOutput, Saturation, VectorLogSink

from drake_exo.blf_adaptive_controller import BLFAdaptiveController
from drake_exo.desired_trajectory import DesiredTrajectory
from drake_exo.disturbance import DisturbanceSource
from drake_exo.exoskeleton import HANDLE_BODY, AddExoskeletonPlant, ExoskeletonPlant, JointStops
from drake_exo.human_force import AddHumanForce
from drake_exo.impedance_model import ImpedanceModel
from drake_exo.interaction import HandleForce, InteractionTorque
from drake_exo.joint_reference import JointReference
from drake_exo.kinematics import ArmKinematics
from drake_exo.scenario import Scenario
from drake_exo.trajectory_reshaper import TrajectoryReshaper

__all__ = ["BLOCKS", "ExoDiagram", "build_diagram"]

#: The top-level blocks of Fig. 2, by system name.
BLOCKS = ("human", "outer_loop", "inner_loop", "exoskeleton", "disturbance")


@dataclasses.dataclass
class ExoDiagram:
    """The built diagram and handles to the systems a run inspects."""

    diagram: Diagram
    exo: ExoskeletonPlant
    kinematics: ArmKinematics
    desired: DesiredTrajectory
    reshaper: TrajectoryReshaper
    impedance: ImpedanceModel
    controller: BLFAdaptiveController
    q0: np.ndarray
    #: VectorLogSink per logged exported output (``build_diagram``'s ``log_periods``).
    loggers: dict[str, VectorLogSink] = dataclasses.field(default_factory=dict)

    @property
    def plant(self):
        return self.exo.plant


def _build_exoskeleton(scenario: Scenario):
    builder = DiagramBuilder()
    exo = AddExoskeletonPlant(builder, scenario.subject, scenario.source)
    plant = exo.plant
    handle = builder.AddNamedSystem(
        "handle_force", HandleForce(plant.GetBodyByName(HANDLE_BODY).index()))
    builder.Connect(handle.get_output_port(), plant.get_applied_spatial_force_input_port())
    # (1) has f_dis on the left-hand side: the plant receives −f_dis as applied force,
    # plus the mechanical stops at the joint limits (which a continuous plant ignores).
    negate = builder.AddNamedSystem("minus_f_dis", Gain(-1.0, 2))
    stops = builder.AddNamedSystem("joint_stops", JointStops(exo.geometry))
    builder.Connect(plant.get_state_output_port(), stops.get_input_port())
    applied = builder.AddNamedSystem("applied_generalized_force", Adder(2, 2))
    builder.Connect(negate.get_output_port(), applied.get_input_port(0))
    builder.Connect(stops.get_output_port(), applied.get_input_port(1))
    builder.Connect(applied.get_output_port(), plant.get_applied_generalized_force_input_port())
    builder.ExportInput(plant.get_actuation_input_port(), "tau")
    builder.ExportInput(handle.get_input_port(), "F_h")
    builder.ExportInput(negate.get_input_port(), "f_dis")
    builder.ExportOutput(plant.get_state_output_port(), "state")
    diagram = builder.Build()
    diagram.set_name("exoskeleton")
    return diagram, exo


def _build_human(scenario: Scenario, desired, kinematics):
    builder = DiagramBuilder()
    force = AddHumanForce(builder, scenario.human_force, desired, kinematics, scenario.seed,
                          scenario.source)
    if force.state_input is not None:
        builder.ExportInput(force.state_input, "state")
    builder.ExportOutput(force.F_true, "F_h")
    builder.ExportOutput(force.F_measured, "F_measured")
    diagram = builder.Build()
    diagram.set_name("human")
    return diagram


def _build_outer_loop(scenario: Scenario, desired, kinematics):
    builder = DiagramBuilder()
    reshaper = builder.AddNamedSystem(
        "trajectory_reshaper",
        TrajectoryReshaper(scenario.reshaping, desired, scenario.duration, scenario.source))
    impedance = builder.AddNamedSystem(
        "impedance_model",
        ImpedanceModel(scenario.impedance, desired(0.0)[0], scenario.source))
    joints = builder.AddNamedSystem("joint_reference", JointReference(kinematics))
    builder.Connect(reshaper.GetOutputPort("desired"), impedance.GetInputPort("desired"))
    builder.Connect(impedance.GetOutputPort("reference"),
                    joints.GetInputPort("task_reference"))
    builder.ExportInput(reshaper.GetInputPort("F_h"), "F_measured")
    builder.ConnectToSame(reshaper.GetInputPort("F_h"), impedance.GetInputPort("F_h"))
    for name in ("x_d", "xdot_d", "residual", "gap"):
        builder.ExportOutput(reshaper.GetOutputPort(name), name)
    for name in ("x_r", "xdot_r"):
        builder.ExportOutput(impedance.GetOutputPort(name), name)
    for name in ("q_r", "qdot_r", "joint_reference"):
        builder.ExportOutput(joints.GetOutputPort(name), name)
    diagram = builder.Build()
    diagram.set_name("outer_loop")
    return diagram, reshaper, impedance


def _nominal_plant(scenario: Scenario) -> ExoskeletonPlant:
    """The subject the controller assumes: the scenario's subject at its nominal mass
    (``mass_scale`` models a subject heavier or lighter than the controller believes)."""
    nominal = dataclasses.replace(scenario.subject, mass_scale=1.0)
    return AddExoskeletonPlant(DiagramBuilder(), nominal, scenario.source)


def _build_inner_loop(scenario: Scenario, exo: ExoskeletonPlant, kinematics):
    builder = DiagramBuilder()
    interaction = builder.AddNamedSystem("interaction_torque", InteractionTorque(kinematics))
    controller = builder.AddNamedSystem(
        "controller",
        BLFAdaptiveController(scenario.controller, _nominal_plant(scenario), scenario.source))
    limits = exo.geometry.effort_limits
    actuators = builder.AddNamedSystem("actuators", Saturation(-limits, limits))
    builder.Connect(interaction.get_output_port(), controller.GetInputPort("tau_e"))
    builder.Connect(controller.GetOutputPort("tau"), actuators.get_input_port())
    builder.ExportInput(controller.GetInputPort("state"), "state")
    builder.ConnectToSame(controller.GetInputPort("state"), interaction.GetInputPort("state"))
    builder.ExportInput(controller.GetInputPort("reference"), "joint_reference")
    builder.ExportInput(interaction.GetInputPort("F_measured"), "F_measured")
    if controller.HasInputPort("f_dis"):
        builder.ExportInput(controller.GetInputPort("f_dis"), "f_dis_oracle")
    builder.ExportOutput(actuators.get_output_port(), "tau")
    builder.ExportOutput(controller.GetOutputPort("tau"), "tau_command")
    builder.ExportOutput(interaction.get_output_port(), "tau_e")
    builder.ExportOutput(controller.GetOutputPort("diagnostics"), "diagnostics")
    builder.ExportOutput(controller.GetOutputPort("adaptive_state"), "adaptive_state")
    builder.ExportOutput(controller.GetOutputPort("adaptive_state_derivative"),
                         "adaptive_state_derivative")
    diagram = builder.Build()
    diagram.set_name("inner_loop")
    return diagram, controller


def build_diagram(scenario: Scenario, log_periods: Mapping[str, float] | None = None
                  ) -> ExoDiagram:
    """Fig. 2 for ``scenario``: every system named, the useful ports exported by name.

    Exported outputs: ``state`` ([q; q̇]), ``F_h`` (true force), ``F_measured``, ``x_d``,
    ``xdot_d`` (reshaped), ``x_r`` (compliant), ``q_r``, ``qdot_r``, ``tau``, ``tau_command``,
    ``tau_e``, ``f_dis``, ``diagnostics``, ``adaptive_state`` (the controller's weights and
    observer, layout ``controller.state_slices``), ``adaptive_state_derivative`` (its rate),
    ``joint_reference`` ([q_r*; q̇_r*; q̈_r*], the controller's input), ``residual`` and
    ``gap`` (PDNN).

    ``log_periods`` (exported output name → period [s]) adds a VectorLogSink for each of those
    outputs inside the diagram itself (``ExoDiagram.loggers``): simulating the diagram
    directly, rather than nested in another one with its loggers, saves the integrator one
    level of nested state vectors at every step.
    """
    desired = DesiredTrajectory(scenario.desired_trajectory)
    builder = DiagramBuilder()
    exo_diagram, exo = _build_exoskeleton(scenario)
    kinematics = ArmKinematics(*exo.geometry.lengths)
    q0 = kinematics.inverse(desired(0.0)[0])
    exoskeleton = builder.AddNamedSystem("exoskeleton", exo_diagram)
    human = builder.AddNamedSystem("human", _build_human(scenario, desired, kinematics))
    outer_diagram, reshaper, impedance = _build_outer_loop(scenario, desired, kinematics)
    outer = builder.AddNamedSystem("outer_loop", outer_diagram)
    inner_diagram, controller = _build_inner_loop(scenario, exo, kinematics)
    inner = builder.AddNamedSystem("inner_loop", inner_diagram)
    disturbance = builder.AddNamedSystem("disturbance", DisturbanceSource(scenario.disturbance))

    state = exoskeleton.GetOutputPort("state")
    if human.HasInputPort("state"):
        builder.Connect(state, human.GetInputPort("state"))
    builder.Connect(human.GetOutputPort("F_h"), exoskeleton.GetInputPort("F_h"))
    builder.Connect(human.GetOutputPort("F_measured"), outer.GetInputPort("F_measured"))
    builder.Connect(human.GetOutputPort("F_measured"), inner.GetInputPort("F_measured"))
    builder.Connect(state, inner.GetInputPort("state"))
    builder.Connect(outer.GetOutputPort("joint_reference"),
                    inner.GetInputPort("joint_reference"))
    builder.Connect(inner.GetOutputPort("tau"), exoskeleton.GetInputPort("tau"))
    builder.Connect(disturbance.get_output_port(), exoskeleton.GetInputPort("f_dis"))
    if inner.HasInputPort("f_dis_oracle"):
        builder.Connect(disturbance.get_output_port(), inner.GetInputPort("f_dis_oracle"))

    exports: dict[str, OutputPort] = {
        "state": state,
        "F_h": human.GetOutputPort("F_h"),
        "F_measured": human.GetOutputPort("F_measured"),
        "f_dis": disturbance.get_output_port(),
    }
    for name in ("x_d", "xdot_d", "x_r", "xdot_r", "q_r", "qdot_r", "joint_reference",
                 "residual", "gap"):
        exports[name] = outer.GetOutputPort(name)
    for name in ("tau", "tau_command", "tau_e", "diagnostics", "adaptive_state",
                 "adaptive_state_derivative"):
        exports[name] = inner.GetOutputPort(name)
    for name, port in exports.items():
        builder.ExportOutput(port, name)
    # "<name>_adaptive" logs the output <name> a second time (at another period).
    loggers = {name: LogVectorOutput(exports[name.removesuffix("_adaptive")], builder, period)
               for name, period in (log_periods or {}).items()}
    diagram = builder.Build()
    diagram.set_name("drake_exo")
    return ExoDiagram(diagram=diagram, exo=exo, kinematics=kinematics, desired=desired,
                      reshaper=reshaper, impedance=impedance, controller=controller, q0=q0,
                      loggers=loggers)
