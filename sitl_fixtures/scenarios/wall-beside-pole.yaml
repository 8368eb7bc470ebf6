# A pole 0.8 m in front of a wall (a building, a fence): the pilot orbits the pole with full
# right stick straight into the wall. companiond protects the pole only (the wall is no column);
# OBSTACLE_DISTANCE carries the obstacle sectors the cameras measure, and against ArduPilot's
# SITL its proximity avoidance (ardupilot_parm) must stop the vehicle short of the wall while
# companiond keeps the pole's zone. The simulated autopilot has no proximity avoidance: flown
# in lockstep this scenario shows what companiond alone leaves to the autopilot.
name: wall-beside-pole
description: "full right stick into a wall beside the pole: ArduPilot's AC_Avoid stops short of it"
duration_s: 24
scene:
  pole: {base_ned_m: [0.0, 0.0, 0.0], radius_m: 0.2, height_m: 6.0}
  crossarm: {half_length_m: 1.5, yaw_deg: 0.0, below_top_m: 0.15}
  wires: {count: 2, radius_m: 0.012, length_m: 40.0}
  ground: true
  walls:
    # faces west (yaw 270), runs north-south at 1 m east of the pole's axis, 0-4 m high
    - {centre_ned_m: [-2.0, 1.0, -2.0], yaw_deg: 270.0, width_m: 8.0, height_m: 4.0}
vehicle: {preset: paper_sim}
start: {range_m: 3.0, azimuth_deg: 200.0, altitude_m: 2.0}
control: {protection_radius_m: 2.0}
sensor: {latency_s: 0.03}
ardupilot_parm: proximity-avoidance
pilot:
  kind: script
  segments:
    - {duration_s: 2, inspect: false, note: "LOITER, facing the pole, the wall in the right of the view"}
    - {duration_s: 3, inspect: true, note: "Inspect, sticks centred"}
    - {duration_s: 14, right: 1.0, note: "full right stick: orbit straight into the wall"}
    - {duration_s: 5, right: -0.5, note: "back the other way"}
