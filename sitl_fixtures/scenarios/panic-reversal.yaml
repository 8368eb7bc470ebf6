# Adversarial: full forward; near the zone the stick is slammed full back, then full forward again.
name: panic-reversal
description: "stick reversal in panic near the zone, repeated"
duration_s: 40
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: s800}
start: {range_m: 8.0, azimuth_deg: 0.0, altitude_m: 3.0}
control: {protection_radius_m: 2.0}
wind: {mean_ned_m_s: [-1.0, 0.0, 0.0], gust_max_m_s: 4.0, gust_rate_per_min: 4.0}
sensor: {latency_s: 0.08, random_fraction: 0.1, random_burst_s: 0.3}
seed: 14
pilot: {kind: panic_reversal, reverse_s: 0.6, reverse_margin_m: 0.8}
