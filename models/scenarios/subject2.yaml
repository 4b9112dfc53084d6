# Subject 2 of Table I (62.1 kg) on the first desired trajectory: the paper's Fig. 6.
description: "Subject 2 (62.1 kg), first desired trajectory, three pushes (Fig. 6)"
subject:
  name: subject2
human_force:
  kind: pulses
  pulses:
    - {onset: 3.5, duration: 1.2, amplitude: [12.0, 4.0], rise_time: 0.4}
    - {onset: 8.0, duration: 1.8, amplitude: [-6.0, -10.0], rise_time: 0.6}
    - {onset: 13.0, duration: 1.0, amplitude: [0.0, 14.0]}
# An unmodelled external torque f_dis of (1) for the observer (44) to reject (Fig. 5(e)).
disturbance:
  amplitude: [1.0, 0.5]
  frequency: 0.25
  phase: [0.0, 1.0]
duration: 20.0
seed: 2
