# The inspection manoeuvre at the zone's edge: push to the standoff (r_z + standoff margin) with
# depth noise and 50 ms sensor latency, then lateral stick only, 20 s to the right and 20 s to the
# left (half stick, 0.95 m/s, as paper-sim's orbit). The test suite flies it under barrier and
# asserts the path flown is at least 80 % of the path asked and the true range stays within
# [r_z, r_z + 0.5 m] in both directions.
name: orbit-at-standoff
description: "push to the standoff, then lateral stick only, 20 s each way (noise, 50 ms latency)"
duration_s: 57
scene: ../scenes/paper-sim.yaml
vehicle: {preset: paper_sim}
start: {range_m: 3.8, azimuth_deg: -90.0, altitude_m: 3.0}
control: {protection_radius_m: 2.0}
sensor: {noise: true, latency_s: 0.05}
pilot:
  kind: script
  segments:
    - {duration_s: 1, inspect: false, note: "LOITER"}
    - {duration_s: 2, inspect: true, note: "Inspect, sticks centred: the pole in view (S2)"}
    - {duration_s: 10, forward: 1.0, note: "full stick at the pole: stopped at the standoff"}
    - {duration_s: 1, note: "sticks centred"}
    - {duration_s: 20, right: 0.5, note: "lateral stick only, to the right"}
    - {duration_s: 1, note: "sticks centred"}
    - {duration_s: 20, right: -0.5, note: "lateral stick only, to the left"}
    - {duration_s: 2, note: "sticks centred"}
