# The second desired trajectory (the paper's Fig. 9), subject 1. Fig. 9 overlays subjects
# 1-3: analysis/reproduce_figures.py reruns this file with --set subject.name=subject2/3.
# A slower (10 s) motion lower and closer to the body, x and z a quarter period apart.
description: "Second desired trajectory, subject 1, three pushes (Fig. 9)"
subject:
  name: subject1
desired_trajectory:
  start: [0.20, -0.30]
  amplitude: [0.08, 0.10]
  period: 10.0
  phase: [-1.5707963267948966, 0.0]
  ramp_time: 2.0
human_force:
  kind: pulses
  pulses:
    - {onset: 3.0, duration: 1.5, amplitude: [8.0, 4.0], rise_time: 0.5}
    - {onset: 8.0, duration: 1.5, amplitude: [0.0, -8.0], rise_time: 0.5}
    - {onset: 13.0, duration: 1.5, amplitude: [-6.0, 6.0], rise_time: 0.5}
# An unmodelled external torque f_dis of (1) for the observer (44) to reject (Fig. 5(e)).
disturbance:
  amplitude: [1.0, 0.5]
  frequency: 0.25
  phase: [0.0, 1.0]
duration: 20.0
seed: 4
