# Quarter-car vehicle of the seed (Table 1) with its seat, ready for a human part on `seat`.
# Provenance: [S] seed Table 1; [L] literature; [A] assumption with its reasoning.
contacts:
  wheel: {x_m: 0.0}                       # [A] the reference point: one tyre contact
bodies:
  wheel: {mass_kg: 60.0, group: wheel, label: wheel}          # [S] m1, unsprung mass
  body: {mass_kg: 375.0, group: vehicle, label: vehicle body} # [S] m2, sprung mass
  seat: {mass_kg: 8.0, group: seat, label: seat}              # [S] m3
links:
  tyre:
    kind: tyre
    lower: road.wheel
    upper: wheel
    stiffness_n_m: 200000.0   # [S] K1
    damping_n_s_m: 7.0        # [S] C1
  suspension:
    kind: suspension
    lower: wheel
    upper: body
    stiffness_n_m: 15000.0    # [S] K2
    damping_n_s_m: 475.0      # [S] C2
    bump_stop:                # used only with the bump-stop option
      compression_clearance_m: 0.08   # [A] typical passenger-car jounce travel to the stop
      rebound_clearance_m: 0.10       # [A] typical rebound travel
      stiffness_n_m: 500000.0         # [A] stiff elastomer stop, ~33x the spring
  seat:
    kind: seat
    lower: body
    upper: seat
    stiffness_n_m: 36000.0    # [S] K3
    damping_n_s_m: 2000.0     # [S] C3
actuators:
  suspension:                 # active suspension force between wheel and body (seed: location not stated)
    lower: wheel
    upper: body
    force_limit_n: 3000.0     # [A] about 0.8 x the static corner load (375 kg x g = 3.68 kN)
    rate_limit_n_s: 300000.0  # [A] 3 kN in 10 ms, a fast hydraulic/electromagnetic actuator
  seat:                       # active seat force between body and seat (alternative location)
    lower: body
    upper: seat
    force_limit_n: 1000.0     # [A] about the static load of seat plus occupant (~90 kg x g)
    rate_limit_n_s: 100000.0  # [A]
