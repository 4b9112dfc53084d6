# Subject 1 of Table I (67.5 kg) on the first desired trajectory: the paper's Fig. 5.
# The default scenario. Sections left out take the defaults documented in each block's
# config dataclass (drake_exo/<block>.py).
description: "Subject 1 (67.5 kg), first desired trajectory, three pushes (Fig. 5)"
subject:
  name: subject1
human_force:
  kind: pulses
  pulses:
    - {onset: 3.0, duration: 1.5, amplitude: [10.0, 0.0], rise_time: 0.5}
    - {onset: 7.0, duration: 2.0, amplitude: [0.0, 8.0], rise_time: 0.6}
    - {onset: 12.0, duration: 1.5, amplitude: [-8.0, 6.0], rise_time: 0.5}
# An unmodelled external torque f_dis of (1) for the observer (44) to reject (Fig. 5(e)).
disturbance:
  amplitude: [1.0, 0.5]
  frequency: 0.25
  phase: [0.0, 1.0]
duration: 20.0
