# ISO 8608 class C random road as first-order filtered white noise (exact discrete recursion):
# z_{k+1} = phi z_k + sigma sqrt(1 - phi^2) eps_k, phi = exp(-2 pi n00 dx),
# sigma^2 = pi n0^2 Gd(n0) / (2 n00) (19.1 mm for class C). PSD Gd(n0) n0^2 / (n00^2 + n^2):
# ISO's n^-2 above about 7 n00, flat below n00, n^-2 continuing above the classification band.
type: iso8608
generator: filtered_noise  # [L] first-order filtered white noise (standards.md), the alternative to the seed's sum of sines
class: C                 # [L] Gd(n0) = 256e-6 m^3, the class geometric mean (n form)
waviness: 2.0            # [L] the only waviness this generator produces
cutoff_cycles_m: 0.011   # [L] n00, the lower end of the ISO 8608 classification band
grid_step_m: 0.01        # [A] 10 mm grid: 35 points per wavelength at 2.83 cycles/m; 2 per sample at 1 kHz and 20 m/s
seed: 1                  # [A]
lateral: identical       # [A]
fade_in_m: 0.0           # [A]
speed_m_s: 20.0          # [A] 72 km/h
