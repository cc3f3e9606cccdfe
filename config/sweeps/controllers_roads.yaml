# Shipped controllers across ISO 8608 classes and speeds, 2 road realisations each.
# 6 controllers x 3 classes x 3 speeds x 2 realisations = 108 cases.
name: controllers_roads
description: every shipped controller of the seed quarter car on classes B-D at 10-30 m/s
base:
  model: quarter_car
  road: iso8608_C
  controller: passive
  duration_s: 10.0
  rate_hz: 1000.0
realisations: 2
axes:
  controller: [passive, pid_seed, pid_tuned, skyhook, groundhook, lqr]
  road: [B, C, D]          # ISO 8608 classes (iso8608_B ...), or any road name
  speed_m_s: [10, 20, 30]  # m/s
