# r_z 1 m (the smallest the coverage analysis allows is 0.5 m): at the standoff north of the pole,
# under the crossarm's end (it reaches 1.5 m), the pilot climbs. The pole's cylinder alone lets
# the vehicle into the arm and the wire on it; the T-zone's box stops the climb below it.
name: tzone-climb-arm
description: "climb at the standoff under the crossarm's end (r_z 1 m): stopped under the box"
duration_s: 14
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: paper_sim}
start: {range_m: 1.2, azimuth_deg: 0.0, altitude_m: 2.5}
control: {protection_radius_m: 1.0}
sensor: {noise: false, latency_s: 0.03}
pilot:
  kind: script
  segments:
    - {duration_s: 1, inspect: false}
    - {duration_s: 2, inspect: true, note: "Inspect at the standoff"}
    - {duration_s: 9, up: 0.5, note: "climb at 0.5 m/s"}
    - {duration_s: 2}
