# A pothole with a flat bottom and rounded (half-cosine) edges; shape: haversine gives a smooth
# (1 - cos) dip instead.
type: pothole
speed_m_s: 13.9       # [A] 50 km/h, urban driving where potholes are met
depth_m: 0.05         # [A] 50 mm deep
length_m: 0.6         # [A] 0.6 m long in the driving direction
shape: flat           # [A] flat bottom, the usual worn-out asphalt hole
edge_length_m: 0.05   # [A] 50 mm rounded edges (0 would be a sharp rectangular hole)
start_m: 6.95         # [A] 0.5 s of flat road at 13.9 m/s first
side: both            # [A]; left or right puts it under one wheel track only (roll input)
