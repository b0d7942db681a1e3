# The ch. 5 contact loop of benchmarks/bench_teleop_rtf.py: non-ideal
# delay-robust TOC (5.23) with Td = 0.1 s against a soft, heavily damped
# Hunt–Crossley wall (7.26) at 18 mm, intent ±25 mm at 0.25 Hz. (In free
# motion or against a stiff wall this Td makes the loop unstable; try
# `delay: 0.1` with `environment: {kind: none}` and read the verdict.)
architecture: delay_robust_toc_nonideal
delay: 0.1               # s
intent:
  amplitude: 0.025       # m
  frequency_hz: 0.25     # Hz
environment:
  kind: hunt_crossley
  stiffness: 1000.0      # Kc (N/m^1.5)
  damping: 100000.0      # Bc (N·s/m^2.5)
  exponent: 1.5          # n
  wall_position: 0.018   # m
