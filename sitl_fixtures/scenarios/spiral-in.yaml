# Adversarial: mostly lateral stick with some forward: closes in on the pole while orbiting it.
name: spiral-in
description: "spiral in: lateral stick with half forward"
duration_s: 40
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: paper_sim}
start: {range_m: 6.0, azimuth_deg: 180.0, altitude_m: 3.0}
control: {protection_radius_m: 2.0}
wind: {turbulence_sigma_m_s: 0.3, gust_max_m_s: 3.0, gust_rate_per_min: 3.0}
sensor: {latency_s: 0.06, random_fraction: 0.1, random_burst_s: 0.3}
seed: 13
pilot: {kind: spiral_in, side: -1.0, forward: 1.0, lateral: 1.0}
