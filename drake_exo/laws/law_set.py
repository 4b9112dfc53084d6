"""The equations the blocks of Fig. 2 evaluate, as one replaceable set.

``build_diagram(scenario, laws=...)`` hands each block the functions it runs; the default,
``PAPER_LAWS``, is this package's implementation of the paper. The mutation study
(``verification.mutations``) passes a set with one defect, so a wrong law reaches the blocks
through their constructors, never by patching a module or a private attribute, and a block
that binds its kernels once at construction binds the defective one.
"""

import dataclasses
from collections.abc import Callable

import numpy as np

from drake_exo.laws import bezier, blf, deformation, reshaping_qp, sensor
from drake_exo.laws.actuation import saturation_limits
from drake_exo.laws.controller_parameters import PriorFit, fit_nominal_weights
from drake_exo.laws.impedance import impedance_matrices
from drake_exo.laws.kinematics import ArmKinematics

__all__ = ["PAPER_LAWS", "Laws"]


@dataclasses.dataclass(frozen=True)
class Laws:
    """One implementation of the equations (fields: the functions of the modules named)."""

    #: (30), (31), (35), (36): ``blf.tracking_terms``.
    tracking_terms: Callable = blf.tracking_terms
    #: (49)-(51): ``blf.network_estimates``.
    network_estimates: Callable = blf.network_estimates
    #: (43): ``blf.control_torque``.
    control_torque: Callable = blf.control_torque
    #: (52) and the f̃ surrogate's residual: ``blf.disturbance_terms``.
    disturbance_terms: Callable = blf.disturbance_terms
    #: (44): ``blf.observer_derivative``.
    observer_derivative: Callable = blf.observer_derivative
    #: (45)-(48): ``blf.adapt_all``.
    adapt_all: Callable = blf.adapt_all
    #: The prior Ŵ(0): ``controller_parameters.fit_nominal_weights``.
    fit_prior: PriorFit = fit_nominal_weights
    #: B of (15) for N waypoints: ``reshaping_qp.endpoint_matrix``.
    endpoint_matrix: Callable[[int], np.ndarray] = reshaping_qp.endpoint_matrix
    #: (I − Hᵀ, λ(I + H)) of the PDNN (27): ``reshaping_qp.pdnn_row_matrices``.
    pdnn_row_matrices: Callable = reshaping_qp.pdnn_row_matrices
    #: λ of (27) from the settling time: ``reshaping_qp.pdnn_lambda(qp, settling_time)``.
    pdnn_lambda: Callable = reshaping_qp.pdnn_lambda
    #: The Bezier curve's free control points (pinned waypoints of (15) at 0):
    #: ``bezier.free_waypoints(pinned, n)``.
    free_waypoints: Callable[[np.ndarray, int], np.ndarray] = bezier.free_waypoints
    #: The window's deformation [Φ, Φ̇, Φ̈] from the network's (v, v̇, v̈):
    #: ``bezier.moving_bezier_deformation``.
    moving_bezier_deformation: Callable = bezier.moving_bezier_deformation
    #: Earlier windows' deformations added to x_d*: ``bezier.add_frozen_deformations``.
    add_frozen_deformations: Callable = bezier.add_frozen_deformations
    #: The reshaping baselines' deformations fixed at the latch (``reshaping.kind``):
    #: Φ* of (19)-(21), ``deformation.exact_deformation(qp, solver, x_d, f_h, lower,
    #: upper)``; the closed form α H F̂_h, ``deformation.closed_form_shape(n)`` and
    #: ``deformation.closed_form_deformation(shape, alpha, f_h)``.
    exact_deformation: Callable = deformation.exact_deformation
    closed_form_shape: Callable[[int], np.ndarray] = deformation.closed_form_shape
    closed_form_deformation: Callable = deformation.closed_form_deformation
    #: (A, B, C, D) of the impedance model (8): ``impedance.impedance_matrices(config)``.
    impedance_matrices: Callable = impedance_matrices
    #: (q_r*, q̇_r*, q̈_r*) from the task reference: ``ArmKinematics.joint_reference``
    #: (called as ``joint_reference(kinematics, x, ẋ, ẍ)``).
    joint_reference: Callable = ArmKinematics.joint_reference
    #: τ_e = Jᵀ F_h: ``ArmKinematics.jacobian_transpose_times(kinematics, q1, q2, F)``.
    interaction_torque: Callable = ArmKinematics.jacobian_transpose_times
    #: ±τ_max of the drives' saturation: ``actuation.saturation_limits(effort_limits)``.
    saturation_limits: Callable[[np.ndarray], np.ndarray] = saturation_limits
    #: The sensor's deadband and filter time constant: ``sensor.deadband``,
    #: ``sensor.filter_time_constant``.
    deadband: Callable = sensor.deadband
    filter_time_constant: Callable[[float], float] = sensor.filter_time_constant


#: The paper's equations as this package implements them.
PAPER_LAWS = Laws()
