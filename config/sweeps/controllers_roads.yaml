# Shipped controllers of the seed quarter car over ISO 8608 classes B-D at 10-30 m/s: the
# controller is the design, the roads and speeds are the operating conditions (equal weights: no
# usage mix assumed), each on the same 2 road realisations.
# 6 controllers x 9 conditions x 2 realisations = 108 cases.
name: controllers_roads
description: every shipped controller of the seed quarter car over classes B-D at 10-30 m/s
base:
  model: quarter_car
  road: iso8608_C
  controller: passive
  duration_s: 10.0
  rate_hz: 1000.0
conditions:
  road: [B, C, D]          # ISO 8608 classes (iso8608_B ...), or any road name
  speed_m_s: [10, 20, 30]  # m/s
  realisations: 2
aggregate: mean            # the mean over the 9 conditions (worst: the worst of them)
axes:
  controller: [passive, pid_seed, pid_tuned, skyhook, groundhook, lqr]
