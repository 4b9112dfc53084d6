"""What a live session draws in Meshcat, world x forward, z up (the motion in the x–z plane):

- the exoskeleton-plus-subject plant, posed at the simulated q (its own small diagram with a
  ``MeshcatVisualizer``, as ``results.replay`` does; the closed loop is not touched), half
  transparent so that the paths show through it;
- ``/live/x_d_star``: the original desired path x_d* over the session (grey band) and a
  marker at the current time;
- ``/live/x_d``: the reshaped path x_d of the latest window, from its latch t_i to t_f (red
  band), redrawn at each latch (the plan the reshaper latched), and a marker on the x_d the
  controller is tracking now;
- ``/live/F_h``: the handle force as an arrow (``results.replay.arrow_pose``);
- ``/live/status``: a few lines of text (``text``): time, ‖z1‖/k_d, whether a window is open,
  the achieved and the target real-time rate, reshaping on/off, paused. One mesh per
  character (``/live/status/ROW/COLUMN``), sent only when that character changes, so that
  the page has little to decode at each update (README, "Live session"). The text is red
  while a window is open (every character resent when that changes: recolouring through a
  property gives another shade than a new mesh).
"""

import numpy as np
from pydrake.geometry import (
    Cylinder,
    Meshcat,
    MeshcatCone,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from drake_exo.blocks.exoskeleton import HANDLE_BODY, AddExoskeletonPlant
from drake_exo.laws.desired_trajectory import DesiredTrajectory
from drake_exo.live.text import cell_size, text_mesh
from drake_exo.results.replay import arrow_pose, ribbon, set_view
from drake_exo.scenario import Scenario

__all__ = ["FORCE_SCALE", "LiveView"]

#: Opacity of the exoskeleton and the limb (the paths lie in the arm's plane, behind it).
ARM_OPACITY = 0.5
#: Length of the force arrow per newton [m/N].
FORCE_SCALE = 0.01
#: Where the status text starts (top-left corner, world) [m], below the arm in the default
#: view, and the size of its pixels [m].
STATUS_ORIGIN = (-0.26, -0.12, -0.47)
STATUS_PIXEL = 0.0008

_X_D_STAR_RGBA = Rgba(0.35, 0.35, 0.35, 1.0)
_X_D_RGBA = Rgba(0.85, 0.1, 0.1, 1.0)
_FORCE_RGBA = Rgba(0.1, 0.6, 0.15, 1.0)
_TEXT_RGBA = Rgba(0.1, 0.1, 0.1, 1.0)
_WINDOW_TEXT_RGBA = Rgba(0.75, 0.05, 0.05, 1.0)


def _world(xz: np.ndarray) -> np.ndarray:
    return np.array([xz[0], 0.0, xz[1]])


class LiveView:
    """The drawing of one session in ``meshcat`` (see the module docstring)."""

    def __init__(self, meshcat: Meshcat, scenario: Scenario):
        self._meshcat = meshcat
        builder = DiagramBuilder()
        exo = AddExoskeletonPlant(builder, scenario.subject)
        MeshcatVisualizer.AddToBuilder(
            builder, builder.GetSubsystemByName("scene_graph"), meshcat,
            MeshcatVisualizerParams(role=Role.kIllustration, prefix="exoskeleton"))
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._plant = exo.plant
        self._plant_context = self._plant.GetMyMutableContextFromRoot(self._context)
        self._handle = self._plant.GetBodyByName(HANDLE_BODY)
        self._rotation = RotationMatrix()
        self._cells: dict[tuple[int, int], str] = {}
        self._status_open: bool | None = None
        self._diagram.ForcedPublish(self._context)  # the plant's geometry, at q = 0
        # See-through, so the paths at the handle show through the arm (camera along +y).
        meshcat.SetProperty("/drake/exoskeleton", "modulated_opacity", ARM_OPACITY)
        set_view(meshcat)
        meshcat.SetObject("/live/x_d_star_now", Sphere(0.012), _X_D_STAR_RGBA)
        meshcat.SetObject("/live/x_d_now", Sphere(0.012), _X_D_RGBA)
        radius = 0.006
        meshcat.SetObject("/live/F_h/shaft/cylinder", Cylinder(radius, 1.0), _FORCE_RGBA)
        meshcat.SetTransform("/live/F_h/shaft/cylinder", RigidTransform([0.0, 0.0, 0.5]))
        meshcat.SetObject("/live/F_h/head/cone",
                          MeshcatCone(4 * radius, 2 * radius, 2 * radius), _FORCE_RGBA)
        meshcat.SetTransform("/live/F_h/head/cone",
                             RigidTransform(RotationMatrix.MakeXRotation(np.pi),
                                            [0.0, 0.0, 4 * radius]))
        self.restart(scenario)

    def restart(self, scenario: Scenario) -> None:
        """A run of ``scenario`` starts at t = 0: x_d* redrawn, no reshaped plan yet."""
        desired = DesiredTrajectory(scenario.desired_trajectory)
        plan = desired.sample(np.linspace(0.0, scenario.duration,
                                          int(min(4001, 200 * scenario.duration + 2))))
        self._meshcat.SetTriangleMesh("/live/x_d_star", *ribbon(plan, 0.008, 0.004),
                                      _X_D_STAR_RGBA)
        self._meshcat.Delete("/live/x_d")

    def show_plan(self, xz: np.ndarray) -> None:
        """The reshaped x_d of the latest window (samples × 2) [m]."""
        self._meshcat.SetTriangleMesh("/live/x_d", *ribbon(xz, 0.006, -0.004), _X_D_RGBA)

    def show(self, t: float, q: np.ndarray, F_h: np.ndarray, x_d: np.ndarray,
             x_d_star: np.ndarray) -> None:
        """One frame at time t [s]: the plant at q [rad], the force arrow for F_h [N], the
        markers on x_d and x_d* [m]. (The visualizer passes t on to the page's own
        real-time-rate chart, ``Meshcat.SetSimulationTime``.)"""
        self._context.SetTime(t)
        self._plant.SetPositions(self._plant_context, q)
        self._diagram.ForcedPublish(self._context)
        meshcat = self._meshcat
        meshcat.SetTransform("/live/x_d_now", RigidTransform(_world(x_d)))
        meshcat.SetTransform("/live/x_d_star_now", RigidTransform(_world(x_d_star)))
        p_handle = self._plant.EvalBodyPoseInWorld(self._plant_context,
                                                   self._handle).translation()
        pose, length, shown = arrow_pose(p_handle, F_h, FORCE_SCALE, self._rotation)
        self._rotation = pose.rotation()
        meshcat.SetTransform("/live/F_h", pose)
        meshcat.SetProperty("/live/F_h", "visible", shown)
        meshcat.SetProperty("/live/F_h/shaft", "scale", [1.0, 1.0, length])
        meshcat.SetTransform("/live/F_h/head", RigidTransform([0.0, 0.0, length]))

    def show_status(self, lines: list[str], window_open: bool) -> None:
        """The status text (red while a reshaping window is open); sends the characters
        that changed since the last call."""
        meshcat = self._meshcat
        rgba = _WINDOW_TEXT_RGBA if window_open else _TEXT_RGBA
        if window_open != self._status_open:
            self._cells = {key: "" for key in self._cells}  # resend them all in the new colour
            self._status_open = window_open
        width, height = cell_size()
        x0, y, z0 = STATUS_ORIGIN
        shown = {(row, col): char for row, line in enumerate(lines)
                 for col, char in enumerate(line) if char != " "}
        for (row, col), char in shown.items():
            if self._cells.get((row, col)) != char:
                origin = (x0 + col * width * STATUS_PIXEL, y, z0 - row * height * STATUS_PIXEL)
                meshcat.SetTriangleMesh(f"/live/status/{row}/{col}",
                                        *text_mesh([char], origin, STATUS_PIXEL), rgba)
        for row, col in set(self._cells) - set(shown):
            meshcat.Delete(f"/live/status/{row}/{col}")
        self._cells = shown
