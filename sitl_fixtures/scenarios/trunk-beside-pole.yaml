# A tree beside the pole: a thin 2.5 m trunk under a crown stands on the circle the pilot orbits,
# a quarter turn from the start. Both are in view during the first seconds (the nose between
# them, in LOITER); then Inspect turns the nose to the pole, which leaves the trunk behind the
# cameras, and lateral stick orbits straight at it. The trunk must be kept as a column (thin,
# short: not the pole), remembered while unseen and protected (control.obstacles: 1 m beyond
# its surface plus the standoff margin), and the pole must stay the pole throughout.
name: trunk-beside-pole
description: "orbit into a trunk beside the pole: the trunk is a protected column, never the pole"
duration_s: 22
scene:
  pole: {base_ned_m: [0.0, 0.0, 0.0], radius_m: 0.2, height_m: 6.0}
  crossarm: {half_length_m: 1.5, yaw_deg: 0.0, below_top_m: 0.15}
  wires: {count: 2, radius_m: 0.012, length_m: 40.0}
  ground: true
  extra_poles:
    - {base_ned_m: [0.0, 2.6, 0.0], radius_m: 0.06, height_m: 2.5}   # the trunk, east of the pole
  blobs:
    - {centre_ned_m: [0.0, 2.6, -3.4], radius_m: 0.8}                # its crown
vehicle: {preset: paper_sim}
start: {range_m: 2.6, azimuth_deg: 180.0, altitude_m: 1.8, yaw_off_deg: 22.0}
control: {protection_radius_m: 2.0}
sensor: {latency_s: 0.03}
pilot:
  kind: script
  segments:
    - {duration_s: 2, inspect: false, note: "LOITER, nose between the pole and the trunk"}
    - {duration_s: 2, inspect: true, note: "Inspect, sticks centred: the nose turns to the pole"}
    - {duration_s: 13, right: 0.5, note: "orbit right, straight at the trunk"}
    - {duration_s: 5, forward: -0.5, note: "back off"}
