# r_z 1 m (the smallest the coverage analysis allows is 0.5 m): north of the pole, under the
# crossarm's end (it reaches 1.5 m), the pilot flies in to the standoff and climbs. The pole's
# cylinder alone lets the vehicle into the arm and the wire on it. At 1.2 m out the up camera sees
# the pole only 1.2-1.6 m up, less than h_z / 2: the climb the box not yet seen cannot give is
# flown straight away from the pole, over the way in the cameras saw, until they see high enough;
# the T-zone's box, placed once the crossarm is seen, stops the climb below it.
name: tzone-climb-arm
description: "in to the standoff under the crossarm's end (r_z 1 m), climb: eased out to look up, stopped under the box"
duration_s: 20
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: paper_sim}
start: {range_m: 3.0, azimuth_deg: 0.0, altitude_m: 2.5}
control: {protection_radius_m: 1.0}
sensor: {noise: false, latency_s: 0.03}
pilot:
  kind: script
  segments:
    - {duration_s: 1, inspect: false}
    - {duration_s: 1, inspect: true, note: "Inspect 3 m north of the pole"}
    - {duration_s: 5, forward: 0.3, note: "in to the standoff at 0.6 m/s"}
    - {duration_s: 11, up: 0.5, note: "climb at 0.5 m/s"}
    - {duration_s: 2}
