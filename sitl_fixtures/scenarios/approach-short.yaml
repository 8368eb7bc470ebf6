# A short approach for the end-to-end test: cruise in, coast into view with the sticks centred
# (State 2: seen, no threat), then full stick at the pole (State 3, stopped at r_z), back off.
name: approach-short
description: "short approach: S1 -> S2 -> S3 at the zone edge, then back off"
duration_s: 20
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: paper_sim}
start: {range_m: 7.0, azimuth_deg: -90.0, altitude_m: 3.0}
control: {protection_radius_m: 2.0}
sensor: {latency_s: 0.05}
pilot:
  kind: script
  segments:
    - {duration_s: 1, inspect: false, note: "LOITER"}
    - {duration_s: 1, inspect: true, note: "Inspect, nothing in view: S1"}
    - {duration_s: 1.2, forward: 1.0, note: "cruise in"}
    - {duration_s: 3, note: "sticks centred: coast into view, S2"}
    - {duration_s: 9, forward: 1.0, note: "full stick at the pole: S3, stopped at r_z"}
    - {duration_s: 4.8, forward: -1.0, note: "back off"}
