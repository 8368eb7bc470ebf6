# Adversarial: full forward plus full right stick, aimed so the diagonal request points at the pole.
name: diagonal
description: "diagonal approach (full forward + full right), aimed at the pole"
duration_s: 40
scene: ../scenes/pole-crossarm-wires.yaml
vehicle: {preset: paper_sim}
start: {range_m: 9.0, azimuth_deg: -90.0, altitude_m: 3.0}
control: {protection_radius_m: 2.0}
wind: {turbulence_sigma_m_s: 0.3, gust_max_m_s: 3.0, gust_rate_per_min: 3.0}
sensor: {latency_s: 0.06, random_fraction: 0.1, random_burst_s: 0.3}
seed: 12
pilot: {kind: diagonal, side: 1.0, forward: 1.0, lateral: 1.0}
