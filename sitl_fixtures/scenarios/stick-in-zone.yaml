# Adversarial for the paper law: push into the zone, then centre the sticks (zero request in State 4:
# the paper's law does nothing; the barrier law pushes out).
name: stick-in-zone
description: "push to the zone edge, then centred sticks"
duration_s: 30
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: s800}
start: {range_m: 7.0, azimuth_deg: 90.0, altitude_m: 3.0}
control: {protection_radius_m: 2.0}
wind: {mean_ned_m_s: [0.0, -2.0, 0.0], gust_max_m_s: 3.0, gust_rate_per_min: 6.0}
sensor: {latency_s: 0.08}
seed: 16
pilot: {kind: stick_in_zone}
