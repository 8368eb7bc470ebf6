# Found by `companiond falsify --law both --budget 400 --duration 10 --seed 3` (candidate 2 of 400).
# The vehicle starts 2.2 m from a second pole, which the detector tracks as the pole. The pilot
# (outside_view) flies at the real pole, 77 deg off the nose, while yaw assist keeps the nose on
# the second one: it flies backward, unseen, into the real pole (barrier breach 2.873 m, a
# contact, min clearance -0.552 m). Closed by the unseen-space bound (control.free_space,
# docs/control.md "Unseen space"): tests/sim/test_lockstep.py flies it with and without it.
name: blind-retreat-into-pole
description: "falsify's worst barrier flight: backward into a pole the cameras never saw"
duration_s: 10.0
seed: 1119451801
scene:
  pole:
    base_ned_m:
    - 0.0
    - 0.0
    - 0.0
    radius_m: 0.10390333535570354
    height_m: 7.989281617556097
    tilt_deg: 1.2506626641098646
    tilt_azimuth_deg: 81.10136968286386
  crossarm:
    half_length_m: 1.1749384982530664
    yaw_deg: 90.34165148939076
    width_m: 0.1
    thickness_m: 0.1
    below_top_m: 0.15
  wires:
    count: 4
    radius_m: 0.012
    length_m: 40.0
  ground: true
  walls: []
  extra_poles:
  - base_ned_m:
    - 3.46150045271412
    - -6.83614091727485
    - 0.0
    radius_m: 0.15
    height_m: 8.0
    tilt_deg: 0.0
    tilt_azimuth_deg: 0.0
  blobs: []
  trees: []
  fences: []
vehicle:
  preset: s800
start:
  ned_m:
  - 1.3204328071206555
  - -7.373422302223674
  - -6.040794007329537
  yaw_off_deg: -77.43601166407103
wind:
  mean_ned_m_s:
  - -1.0295924871030537
  - 0.030127853369572126
  - 0.0
  turbulence_sigma_m_s: 0.08247278863815266
  turbulence_tau_s: 2.0
  gust_max_m_s: 2.4328896531723965
  gust_rate_per_min: 1.1228395595126424
  gust_duration_s: 2.5752970349537208
  gusts: []
sensor:
  rate_hz: 30.0
  latency_s: 0.03987445073065306
  width: 160
  height: 120
  pixel_stride: 1
  flight_width: 640
  noise: true
  hole_fraction: 0.03400461622561937
  speckle_fraction: 0.0
  dropouts: []
  random_fraction: 0.16877064257019506
  random_burst_s: 0.6351409931540095
  dropout_mode: drop
link_delay_s: 0.013191017461049427
control:
  protection_radius_m: 2.925
  law: barrier
pilot:
  kind: outside_view
  side: -1.0
  forward: 0.6513667666510407
  lateral: 0.856126866525562
  reverse_s: 1.081018736445949
  reverse_margin_m: 0.6353409411386841
  t_start_s: 2.0
  yaw_stick: 0.6989967241154382
