# The MabiMobile's error sources (wbmpc.sim.hardware). Every value is a datasheet figure, the
# paper's, or a standard physical argument; docs/hardware.md gives the source of each. None is
# fitted to the paper's Table I. Units: m, rad, s, Hz, N m/rad.
name: mabi_mobile
description: Mabi Speedy 12 arm on the MabiMobile base, localised by an Intel RealSense T265.
servo:
  # Velocity loops are tuned below the arm's first resonance; with the compliance below and the
  # arm's inertia about the shoulder at the spraying pose that resonance is about 11 Hz.
  bandwidth_hz: 5.0
  dead_time_s: 0.002     # two 1 kHz bus cycles: one to receive the set point, one to apply it
  latency_s: 0.004       # one policy period (250 Hz): a command is written at the next cycle
encoders:
  bits: 17               # the coarse case of absolute joint encoders (2^17 counts per turn)
calibration:
  joint_offset_rad: 0.0017   # 0.1 deg: zero positions set by hand against marks
  link_length_m: 0.0005      # machining and assembly tolerance of a joint's origin
  mount_position_m: 0.001    # the arm bolted to the base plate
  mount_rotation_rad: 0.0017 # 0.1 deg
  tool_position_m: 0.002     # the airbrush clamped to the flange, measured with a rule
  tool_rotation_rad: 0.0087  # 0.5 deg
compliance:
  # harmonic-drive torsional stiffness of the gear sizes that carry the joints' rated torques
  # (150, 150, 100, 40, 40, 40 N m)
  stiffness_nm_per_rad: [40000, 40000, 25000, 10000, 10000, 10000]
base:
  bandwidth_hz: 5.0          # the wheel drives' velocity loop under the base's mass
  dead_time_s: 0.006         # the same command path as the arm's
  wheel_radius_error: 0.005  # tyre compression under the robot's weight (0.75 mm of 150 mm)
  track_width_error: 0.01    # where in its 60 mm width a tyre carries the load, of 580 mm
  slip: 0.01                 # rubber on a hall floor at low traction
localisation:
  # Intel RealSense T265 datasheet: 6-DoF pose at 200 Hz, drift below 1 % of the distance
  # travelled (taken for scale, height and heading alike); noise and latency as the
  # tracking_camera estimation profile
  position_noise_m: 0.002
  orientation_noise_deg: 0.1
  drift_per_distance: 0.01
  heading_drift_deg_per_m: 0.573
  vertical_drift_per_distance: 0.01
  random_walk_m: 0.002
  latency_s: 0.005
  rate_hz: 200.0
