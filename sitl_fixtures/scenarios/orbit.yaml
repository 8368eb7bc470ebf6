# The orbit of paper Fig. 8 (t 400-450 s): at the zone edge, lateral stick only; yaw assist keeps
# the nose on the pole, so the vehicle circles it at a near-constant range.
name: orbit
description: "orbit with lateral stick only"
duration_s: 24
scene: ../scenes/paper-sim.yaml
vehicle: {preset: paper_sim}
start: {range_m: 2.6, azimuth_deg: -90.0, altitude_m: 3.0}
control: {protection_radius_m: 2.0}
sensor: {noise: false, latency_s: 0.03}
pilot:
  kind: script
  segments:
    - {duration_s: 1, inspect: false}
    - {duration_s: 3, inspect: true, note: "Inspect: pole in view, S2"}
    - {duration_s: 18, right: 0.5, note: "lateral stick only"}
    - {duration_s: 2}
