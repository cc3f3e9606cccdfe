# Example measured road: a CSV of distance_m, elevation_m next to this file. The CSV shipped is
# SYNTHETIC (see its header), a stand-in for a profilometer record of 100 m.
type: measured
file: measured_example.csv   # relative to this file's folder
distance_offset_m: 0.0       # [A] the record's distance 0 lies under the lead contact at t = 0
beyond_ends: hold            # [A] keep the end elevations beyond the record: no artificial step
speed_m_s: 20.0              # [A] 72 km/h: the 100 m record lasts 5 s
