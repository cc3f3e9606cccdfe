# A step up (kerb-like edge) with a finite half-cosine rise, so dz/dt stays finite.
type: step
speed_m_s: 20.0       # [A] 72 km/h
height_m: 0.03        # [A] 30 mm: a rough joint or a low kerb edge; negative values step down
rise_length_m: 0.1    # [A] 0.1 m rise (5 ms at 20 m/s), about a tyre contact patch length; 0 = ideal step
start_m: 10.0         # [A] 0.5 s of flat road at 20 m/s first
side: both            # [A]
