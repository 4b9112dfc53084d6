# The first desired trajectory at twice the speed (4 s period): the paper's Fig. 10,
# "the system in higher frequency operation". Subject 1.
description: "Faster motion (4 s period), subject 1, three pushes (Fig. 10)"
subject:
  name: subject1
desired_trajectory:
  period: 4.0
  ramp_time: 1.0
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
seed: 5
