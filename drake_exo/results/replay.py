"""A 3D replay of a results folder in the browser: ``drake-exo replay RESULTS --out FILE``.

The logged joint angles pose the exoskeleton-plus-subject plant (the same model the run
simulated, with the subject's segments) in Drake's ``Meshcat``; a recording
(``Meshcat.StartRecording``) keeps one frame per ``1/frame_rate`` s of simulated time, and
``Meshcat.StaticHtml()`` writes it as one self-contained HTML file: the JavaScript viewer and
every scene command are inlined (the commands as ``data:`` URLs), so the file opens offline.
Its recording controls (Open Controls → Animations: play, pause, time) play the run.

Drawn besides the plant (world x forward, z up, the motion in the x–z plane):

- ``/replay/F_h``: an arrow from the handle along the true handle force F_h, its length
  ``force_scale`` [m/N] · ‖F_h‖ (hidden below ``MIN_FORCE``);
- ``/replay/x_d_star``, ``/replay/x_d``: the original desired path x_d* (grey; over the
  scenario's whole duration, as planned) and the reshaped x_d (red; as run) as thin bands
  (``ribbon``), and a marker on each at the current time.

Replay reads logged signals only: it re-runs nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Cylinder,
    Meshcat,
    MeshcatCone,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from drake_exo.blocks.exoskeleton import HANDLE_BODY, AddExoskeletonPlant
from drake_exo.config_io import COMMAND_LINE, ConfigError
from drake_exo.laws.desired_trajectory import DesiredTrajectory
from drake_exo.results.folder import check_output_file, write_output_file
from drake_exo.results.reader import load_results
from drake_exo.scenario import Scenario

__all__ = ["BACKGROUND", "MAX_FORCE_SCALE", "MIN_FORCE", "arrow_pose", "check_options",
           "frame_indices", "logged_rate", "open_meshcat", "record_replay", "replay_html",
           "replay_results", "ribbon", "set_view", "write_replay"]

#: The scene's background colour (solid, so a screenshot can tell the drawn scene from it:
#: ``results.chromium.drawn_fraction``).
BACKGROUND = (1.0, 1.0, 1.0)
#: Forces below this norm [N] draw no arrow (the direction of a near-zero force is noise).
MIN_FORCE = 0.2
#: Drake's own Meshcat ports are tried first; then these, for a machine where those are taken.
FALLBACK_PORTS = range(7100, 7200)
#: Largest arrow length per newton [m/N]: at 1 m/N a 10 N push already draws a 10 m arrow
#: beside a 0.6 m arm.
MAX_FORCE_SCALE = 1.0

_X_D_STAR_RGBA = Rgba(0.35, 0.35, 0.35, 1.0)
_X_D_RGBA = Rgba(0.85, 0.1, 0.1, 1.0)
_FORCE_RGBA = Rgba(0.1, 0.6, 0.15, 1.0)


def open_meshcat(ports=FALLBACK_PORTS) -> Meshcat:
    """A Meshcat server on localhost: Drake's default port range (7000-7099), else the first
    free port of ``ports``. Raises RuntimeError naming the ranges if none is free."""
    try:
        return Meshcat(MeshcatParams(host="localhost"))
    except RuntimeError:
        pass
    for port in ports:
        try:
            return Meshcat(MeshcatParams(host="localhost", port=port))
        except RuntimeError:
            continue
    raise RuntimeError(f"no free port for Meshcat in 7000-7099 nor in {ports}")


def _to_world(xz: np.ndarray) -> np.ndarray:
    """Task-space points [x, z] (samples × 2) -> world points (3 × samples), y = 0."""
    xz = np.atleast_2d(xz)
    return np.vstack([xz[:, 0], np.zeros(len(xz)), xz[:, 1]])


def ribbon(xz: np.ndarray, width: float, y: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A flat band of ``width`` [m] along the task-space path ``xz`` (samples × 2), in the
    plane y = ``y``: (vertices 3 × 2n, faces 3 × 2(n − 1)) for ``Meshcat.SetTriangleMesh``.
    (WebGL draws lines one pixel wide whatever their width; a band keeps its size.)"""
    xz = np.asarray(xz, dtype=float)
    keep = np.r_[True, np.any(np.abs(np.diff(xz, axis=0)) > 1e-12, axis=1)]
    xz = xz[keep]
    tangent = np.gradient(xz, axis=0) if len(xz) > 1 else np.array([[1.0, 0.0]])
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    normal = np.c_[-tangent[:, 1], tangent[:, 0]] * (0.5 * width)
    n = len(xz)
    points = np.empty((2 * n, 2))
    points[0::2], points[1::2] = xz + normal, xz - normal
    vertices = np.vstack([points[:, 0], np.full(2 * n, y), points[:, 1]])
    i = np.arange(n - 1)
    faces = np.hstack([np.vstack([2 * i, 2 * i + 1, 2 * i + 2]),
                       np.vstack([2 * i + 1, 2 * i + 3, 2 * i + 2])]).astype(np.int32)
    return vertices, faces


def logged_rate(t: np.ndarray) -> float:
    """Samples per second of the logged signals: their count over the span, less one (inf
    for a single sample)."""
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    return (len(t) - 1) / span if span > 0 else float("inf")


def check_options(t: np.ndarray, force_scale: float, frame_rate: float) -> None:
    """Raises ConfigError naming ``--force-scale`` or ``--frame-rate``: the arrow's scale in
    (0, MAX_FORCE_SCALE] m/N; the frame rate > 0 and at most the signals' logged rate (a
    frame between two samples would repeat one: 10¹² frames/s asked for terabytes)."""
    if not (np.isfinite(force_scale) and 0 < force_scale <= MAX_FORCE_SCALE):
        raise ConfigError(COMMAND_LINE, "--force-scale", f"needs a length per newton in "
                          f"(0, {MAX_FORCE_SCALE:g}] m/N, got {force_scale!r}")
    rate = logged_rate(np.asarray(t))
    if not (np.isfinite(frame_rate) and frame_rate > 0):
        raise ConfigError(COMMAND_LINE, "--frame-rate", f"needs > 0 frames per second, got "
                          f"{frame_rate!r}")
    if frame_rate > rate * (1 + 1e-9):
        raise ConfigError(COMMAND_LINE, "--frame-rate", f"{frame_rate:g} frames/s is more "
                          f"than the {rate:.6g} samples/s the signals were logged at; "
                          f"at most {rate:.6g}")


def frame_indices(t: np.ndarray, frame_rate: float) -> np.ndarray:
    """Indices of the samples nearest to a 1/frame_rate grid over the run (last included)."""
    grid = np.arange(t[0], t[-1] + 0.5 / frame_rate, 1.0 / frame_rate)
    return np.unique(np.clip(np.searchsorted(t, grid - 1e-9), 0, len(t) - 1))


def set_view(meshcat: Meshcat) -> None:
    """Solid background, no grid or axes, a side view of the sagittal plane."""
    meshcat.SetProperty("/Background", "top_color", list(BACKGROUND))
    meshcat.SetProperty("/Background", "bottom_color", list(BACKGROUND))
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    # Looking along +y (from the subject's right) at the middle of the workspace.
    meshcat.SetCameraPose(np.array([0.2, -0.6, -0.22]), np.array([0.2, 0.0, -0.25]))


def _arrow_objects(meshcat: Meshcat, shaft_radius: float) -> None:
    """An arrow of unit shaft length along +z of ``/replay/F_h``: the shaft is scaled by the
    ``scale`` property of ``/replay/F_h/shaft``, the head moved to its end."""
    meshcat.SetObject("/replay/F_h/shaft/cylinder", Cylinder(shaft_radius, 1.0), _FORCE_RGBA)
    meshcat.SetTransform("/replay/F_h/shaft/cylinder", RigidTransform([0.0, 0.0, 0.5]))
    # MeshcatCone: apex at the origin, opening along +z; flipped so it points along +z.
    meshcat.SetObject("/replay/F_h/head/cone",
                      MeshcatCone(4 * shaft_radius, 2 * shaft_radius, 2 * shaft_radius),
                      _FORCE_RGBA)
    meshcat.SetTransform("/replay/F_h/head/cone",
                         RigidTransform(RotationMatrix.MakeXRotation(np.pi),
                                        [0.0, 0.0, 4 * shaft_radius]))


def arrow_pose(p_handle: np.ndarray, F_h: np.ndarray, force_scale: float,
               previous: RotationMatrix | None = None
               ) -> tuple[RigidTransform, float, bool]:
    """(pose of ``/replay/F_h``, shaft length [m], shown) for the task force ``F_h`` [N]
    ([F_x, F_z]) at the handle position ``p_handle`` (world, 3): the pose's +z points along
    F_h, the length is ``force_scale`` ‖F_h‖. Below ``MIN_FORCE`` the arrow is hidden and
    keeps the ``previous`` direction."""
    force = np.array([F_h[0], 0.0, F_h[1]], dtype=float)
    norm = float(np.linalg.norm(force))
    if norm < MIN_FORCE:
        return RigidTransform(previous or RotationMatrix(), p_handle), 1e-6, False
    # About y by the angle from +z to F (a rotation about +y turns +z toward +x).
    rotation = RotationMatrix.MakeYRotation(float(np.arctan2(force[0], force[2])))
    return RigidTransform(rotation, p_handle), force_scale * norm, True


def record_replay(meshcat: Meshcat, scenario: Scenario, signals: dict[str, np.ndarray],
                  force_scale: float = 0.02, frame_rate: float = 50.0) -> int:
    """Draws the run into ``meshcat`` and records it; returns the number of frames.

    ``signals`` needs ``t``, ``state`` ([q; q̇]), ``F_h`` [N], ``x_d`` and ``x_d_star`` [m]
    (as in ``signals.npz``). ``force_scale`` [m/N] sizes the force arrow.
    """
    missing = [k for k in ("t", "state", "F_h", "x_d", "x_d_star") if k not in signals]
    if missing:
        raise ConfigError("signals.npz", missing[0], "missing: not written by drake-exo "
                          "simulate")
    check_options(signals["t"], force_scale, frame_rate)
    builder = DiagramBuilder()
    exo = AddExoskeletonPlant(builder, scenario.subject)
    MeshcatVisualizer.AddToBuilder(
        builder, builder.GetSubsystemByName("scene_graph"), meshcat,
        MeshcatVisualizerParams(role=Role.kIllustration, prefix="exoskeleton"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant = exo.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    handle = plant.GetBodyByName(HANDLE_BODY)

    set_view(meshcat)
    # x_d* is known ahead: drawn over the scenario's whole duration (the plan); x_d as run.
    # x_d* wider and behind, x_d in front (the camera looks along +y): where they coincide
    # the reshaped path shows with a grey rim.
    plan = DesiredTrajectory(scenario.desired_trajectory).sample(
        np.linspace(0.0, max(scenario.duration, float(signals["t"][-1])), 2001))
    meshcat.SetTriangleMesh("/replay/x_d_star", *ribbon(plan, 0.008, 0.004), _X_D_STAR_RGBA)
    meshcat.SetTriangleMesh("/replay/x_d", *ribbon(signals["x_d"], 0.004, -0.004), _X_D_RGBA)
    meshcat.SetObject("/replay/x_d_star_now", Sphere(0.012), _X_D_STAR_RGBA)
    meshcat.SetObject("/replay/x_d_now", Sphere(0.012), _X_D_RGBA)
    _arrow_objects(meshcat, shaft_radius=0.006)

    t, state, F_h = signals["t"], signals["state"], signals["F_h"]
    x_d, x_star = _to_world(signals["x_d"]).T, _to_world(signals["x_d_star"]).T
    frames = frame_indices(t, frame_rate)
    meshcat.StartRecording(frame_rate, set_visualizations_while_recording=False)
    rotation = RotationMatrix()
    for i in frames:
        time = float(t[i] - t[0])
        context.SetTime(time)
        plant.SetPositions(plant_context, state[i, :2])
        diagram.ForcedPublish(context)  # the plant's poses, recorded at context time
        meshcat.SetTransform("/replay/x_d_now", RigidTransform(x_d[i]), time)
        meshcat.SetTransform("/replay/x_d_star_now", RigidTransform(x_star[i]), time)
        p_handle = plant.EvalBodyPoseInWorld(plant_context, handle).translation()
        pose, length, shown = arrow_pose(p_handle, F_h[i], force_scale, rotation)
        rotation = pose.rotation()
        meshcat.SetTransform("/replay/F_h", pose, time)
        meshcat.SetProperty("/replay/F_h", "visible", shown, time)
        meshcat.SetProperty("/replay/F_h/shaft", "scale", [1.0, 1.0, length], time)
        meshcat.SetTransform("/replay/F_h/head", RigidTransform([0.0, 0.0, length]), time)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    return len(frames)


def replay_html(scenario: Scenario, signals: dict[str, np.ndarray], **options) -> str:
    """The standalone HTML of ``record_replay`` (options: force_scale, frame_rate)."""
    meshcat = open_meshcat()
    try:
        record_replay(meshcat, scenario, signals, **options)
        return meshcat.StaticHtml()
    finally:
        del meshcat


def write_replay(html: str, out: str | Path, overwrite: bool = False,
                 option: str = "--out") -> Path:
    """Writes ``html`` to ``out`` atomically with the marker of a replay
    (``results.folder.write_output_file``): an existing file is replaced only if it is an
    earlier replay of ours, or with ``overwrite``."""
    return write_output_file(out, html, "replay", overwrite=overwrite, option=option)


def replay_results(results: str | Path, out: str | Path, overwrite: bool = False,
                   **options) -> Path:
    """``drake-exo replay``: the replay of a results folder, written to ``out``. The
    target and the options are checked before the replay is drawn."""
    check_output_file(out, "replay", (".html",), overwrite=overwrite, what="the replay")
    scenario, signals = load_results(Path(results))
    check_options(signals["t"], options.get("force_scale", 0.02),
                  options.get("frame_rate", 50.0))
    return write_replay(replay_html(scenario, signals, **options), out, overwrite)
