# ISO 8608 class C random road by harmonic superposition, the seed's method [S]:
# z(d) = sum A_i cos(2 pi n_i d + phi_i), A_i = sqrt(2 Gd(n_i) dn), phi_i uniform on [0, 2 pi).
# Gd(n) = Gd(n0) (n / n0)^-2, n0 = 0.1 cycles/m, one-sided, n form (not the Omega form).
type: iso8608
generator: harmonic   # [S] the seed's sum of sines with random phases
class: C              # [L] ISO 8608: Gd(n0) defaults to the class geometric mean (16e-6 * 4^i m^3)
waviness: 2.0         # [L] ISO 8608 classification exponent
band_cycles_m: [0.011, 2.83]   # [L] ISO 8608 classification band
harmonics: 2000       # [A] dn = 1.41e-3 cycles/m: the pattern repeats every 1 / dn = 709 m (35 s at 20 m/s)
seed: 1               # [A] any fixed seed; override with --seed / seed= for other realisations
lateral: identical    # [A] left and right wheels on the same track (pure bounce/pitch input)
fade_in_m: 0.0        # [S] no fade: the road starts at its random elevation, as in the seed
# fade_in_m > 0 ramps the elevation in over the first metres (half-cosine), so a plant at rest on
# z = 0 is not kicked at t = 0: iso8608_C_fade_in (20 m, what `ride-sim tune` uses). The README's
# and the seed report's class C figures use this file, without fade-in.
speed_m_s: 20.0       # [A] 72 km/h, as the seed bump
