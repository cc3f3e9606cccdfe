# A perfectly flat road: the reference run (static equilibrium, controller idle behaviour).
type: flat
speed_m_s: 20.0   # [A] 72 km/h, as the other shipped roads
