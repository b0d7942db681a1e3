# Free motion with the non-ideal delay-robust TOC, eq. (5.23), no delay.
# A scenario is the pydrake yaml_dump_typed of a TeleoperationConfig (SI units);
# keys left out keep the defaults (the Twin-Pantograph of eq. (5.24), the
# eq. (5.25) gains, a grasping hand and the ±25 mm, 0.5 Hz intent of §5.7).
#   teleop-drake simulate free_motion --out out/free --duration 10
#   teleop-drake analyze free_motion --out out/free
architecture: delay_robust_toc_nonideal
delay: 0.0            # one-way Td (s), a multiple of time_step
time_step: 0.001      # controller period T (s)
operator:             # the hand Zh = mh s + bh + kh/s about the intent (eq. (2.1))
  mass: 0.5           # kg
  damping: 5.0        # N·s/m
  stiffness: 200.0    # N/m
  holding: true
intent:               # x_ref(t) = A sin(2π f t) about the operating point(s)
  amplitude: 0.025    # m
  frequency_hz: 0.5   # Hz
  operating_points: [0.0]
environment:
  kind: none
