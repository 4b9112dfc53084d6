# Subject 1 of Table I (67.5 kg) on the first desired trajectory (Fig. 5): the default.
description: "Subject 1 (67.5 kg), first desired trajectory, three pushes (Fig. 5)"
subject:
  name: subject1
duration: 20.0
