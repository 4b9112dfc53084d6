# Subject 3 of Table I (46.2 kg) on the first desired trajectory: the paper's Fig. 7.
# Smaller pushes than subjects 1 and 2.
description: "Subject 3 (46.2 kg), first desired trajectory, three pushes (Fig. 7)"
subject:
  name: subject3
human_force:
  kind: pulses
  pulses:
    - {onset: 3.0, duration: 2.0, amplitude: [6.0, 0.0], rise_time: 0.7}
    - {onset: 9.0, duration: 1.5, amplitude: [0.0, -7.0], rise_time: 0.5}
    - {onset: 13.5, duration: 1.5, amplitude: [5.0, 5.0], rise_time: 0.5}
# An unmodelled external torque f_dis of (1) for the observer (44) to reject (Fig. 5(e)).
disturbance:
  amplitude: [1.0, 0.5]
  frequency: 0.25
  phase: [0.0, 1.0]
duration: 20.0
seed: 3
