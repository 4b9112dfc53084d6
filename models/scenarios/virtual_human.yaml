# Subject 1 with a virtual human instead of scripted forces: an arm impedance pulls the
# handle toward x_d*(t) + offset during three intervals, so the force answers the robot's
# motion. The human-effort comparison (reshaping on vs off) runs on this scenario.
description: "Subject 1, virtual human pulling toward offset intentions"
subject:
  name: subject1
human_force:
  kind: virtual_human
  virtual_human:
    max_force: 15.0
    intervals:
      - {start: 3.0, end: 5.0, offset: [0.03, 0.0], ramp_time: 0.4}
      - {start: 8.0, end: 10.0, offset: [0.0, 0.025], ramp_time: 0.4}
      - {start: 13.0, end: 14.5, offset: [-0.02, 0.02], ramp_time: 0.4}
# An unmodelled external torque f_dis of (1) for the observer (44) to reject (Fig. 5(e)).
disturbance:
  amplitude: [1.0, 0.5]
  frequency: 0.25
  phase: [0.0, 1.0]
duration: 20.0
seed: 6
