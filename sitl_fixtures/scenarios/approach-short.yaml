# A short approach for the end-to-end test: Inspect with the sticks centred and the pole just in
# view (State 1 on the first step, then State 2: seen, no threat), then full stick at the pole
# (State 3, stopped at r_z + standoff margin), back off.
name: approach-short
description: "short approach: S1 -> S2 -> S3 at the zone edge, then back off"
duration_s: 20
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: paper_sim}
start: {range_m: 3.8, azimuth_deg: -90.0, altitude_m: 3.0}
control: {protection_radius_m: 2.0}
sensor: {latency_s: 0.05}
pilot:
  kind: script
  segments:
    - {duration_s: 1, inspect: false, note: "LOITER"}
    - {duration_s: 3, inspect: true, note: "Inspect, sticks centred: S1, then S2 once seen"}
    - {duration_s: 10, forward: 1.0, note: "full stick at the pole: S3, stopped outside r_z"}
    - {duration_s: 6, forward: -1.0, note: "back off"}
