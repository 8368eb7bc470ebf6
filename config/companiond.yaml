# companiond flight configuration. Validate with: companiond check-config config/companiond.yaml
# Units are in the key names (_m metres, _m_s metres/second, _deg degrees, _s seconds, _hz hertz,
# _us microseconds). Unknown keys and out-of-range values are errors. See docs/configuration.md.

control:
  law: barrier                   # barrier (default: direction-preserving, delay- and braking-aware
                                 # stopping bound, push-out in State 4) | paper (the paper's law, faithful)
  protection_radius_m: 3.0       # r_z: protection cylinder radius about the pole centreline, m [0.3, 50]
  attenuation_length_m: 1.0      # lambda of the paper law: k = 1 - exp(-|r_q - r_z| / lambda), m (0, 20]
  brake_decel_m_s2: 1.5          # a_brake the vehicle can surely achieve, barrier law, m/s^2 (0.05, 20]
  delay_s: 0.5                   # end-to-end delay sensor -> motion the barrier allows for, s [0, 3]
  approach_gain_1_s: 1.0         # linear cap near the boundary: v_max <= gain * (r_q - r_z), 1/s (0, 10]
  pushout_gain_1_s: 1.0          # State 4 push-out speed per metre of breach depth, 1/s [0, 10]
  pushout_max_m_s: 0.8           # cap on the push-out speed, m/s [0, 5]
  pushout_min_m_s: 0.1           # State 4 push-out floor (zero stick at r_z still pushes out), m/s [0, 1]
  standoff_margin_m: 0.2         # barrier: approaches stop this far outside r_z (headroom for gusts and
                                 # the autopilot's lag; State 4 still starts at r_z), m [0, 2]
  approach_feedback_gain: 1.0    # barrier: a measured approach faster than it can stop from (a gust at
                                 # the boundary) is commanded against: outward m/s per m/s of excess [0, 5]
  state_hysteresis_m: 0.1        # leave State 4 only once r_q > r_z + this (enter at r_q <= r_z), m [0, 1]
  max_horizontal_speed_m_s: 2.0  # full stick horizontal request, m/s (0, 20]
  max_vertical_speed_m_s: 1.0    # full stick vertical request, m/s (0, 10]
  max_pilot_yaw_rate_deg_s: 30.0 # full stick yaw-rate request, deg/s (0, 360]
  detection_hold_s: 5.0          # keep a close pole "present" this long after the last detection, s [0, 30]
  detection_hold_range_m: 6.0    # ... only if it was last seen closer than this, m [0, 50]
  confirm_detections: 3          # a new pole is accepted after this many sightings agreeing within
                                 # 0.5 m (a lone false detection is not a pole; 1 = the first) [1, 10]
  confirm_window_s: 0.5          # ... all within this long, s (0, 5]
  split_request: true            # barrier: only the approach component of a request is bounded, the rest
                                 # (tangential, outward) passes; false = the whole request scaled (and no
                                 # orbit hold, no yaw-follow limit), bool
  yaw:
    kp: 3.0                      # yaw PD proportional gain (paper Table I), 1/s [0, 20]
    kd: 4.0                      # yaw PD derivative gain (paper Table I) [0, 20]
    deadband_deg: 3.0            # tau: |bearing| at or below it leaves yaw to the pilot, deg [0, 45]
    rate_max_deg_s: 30.0         # yaw-rate saturation of the assisted command, deg/s (0, 180]
    orbit_feedforward: true      # add the yaw rate the commanded velocity causes (beyond the paper;
                                 # false = the paper's PD only), bool
  no_detection:                  # State 1 (no pole known) under barrier: never outrun the cameras
    enabled: true                # false = State 1 passes the stick (as the paper), bool
    sensor_horizon_m: 3.5        # horizontal range at which a pole is surely detected (the rig's 4 m
                                 # depth range, less margin); must exceed r_z + standoff_margin_m, m (0, 50]
    blind_budget_s: 1.0          # missed detections the State 1 speed limit still absorbs, s [0, 10]
    sector_half_angle_deg: 25.0  # State 1 moves only within +-this of the nose (the rig sees +-30 deg),
                                 # other directions are held; deg [0, 180]
    turn_to_request: true        # a request outside the sector turns the nose toward it (yaw limit; the
                                 # pilot's yaw stick wins) and moves once inside; false = held still, bool
  orbit:                         # barrier only: lateral stick near the pole flies a circle
    hold: true                   # hold the range at which the lateral stick began (false: no hold), bool
    max_range_m: 6.0             # orbit hold only with the pole closer than this, m (0, 50]
    min_tangential_fraction: 0.7 # "mostly lateral": tangential part >= this x request speed (0, 1]
    range_gain_1_s: 1.0          # radial correction toward the held range, m/s per m, 1/s [0, 10]
    centripetal_lead_s: 0.6      # inward feed-forward (v_t^2 / r_q) x this (the velocity loop's lag), s [0, 2]
    hold_band_m: 0.25            # orbit kept within this of the barrier's edge: tangential speed limited to what
                                 # the approach bound lets the hold correct there, m [0, 5] (0: no limit)
    yaw_follow_fraction: 0.8     # k: tangential speed <= k x yaw.rate_max x r_q, so yaw assist keeps the
                                 # nose on the pole with (1 - k) x rate_max to spare; 0 = off, [0, 1)
  pole_memory:                   # barrier only: a confirmed pole is kept in the local frame all Inspect long
    enabled: true                # false = only the detection_hold_s / _range_m rules, bool
    drift_m_s: 0.02              # odometry drift: position uncertainty growth per second unseen; the law
                                 # treats the pole as r_z + uncertainty, m/s [0, 1]
    max_uncertainty_m: 1.0       # forget the pole beyond this uncertainty, m [0, 10]
  obstacles:                     # barrier only: every confirmed column beside the pole (a trunk, a mast)
    enabled: true                # false = only the pole is protected (as the paper), bool
    column_radius_m: 1.0         # protected beyond such a column's surface (its fitted radius and
                                 # position uncertainty added; stops standoff_margin_m farther), m [0, 20]
    max_columns: 8               # columns tracked at most, the pole first, then the nearest [1, 64]
    forget_range_m: 15.0         # a column (not the pole) farther than this is forgotten, m (0, 200]
  free_space:                    # barrier only: no blind retreat into space never seen free (docs/control.md)
    enabled: true                # false = blind motion passes (as the paper), bool
    cell_m: 0.25                 # the seen-free grid's cell, m [0.05, 2]
    extent_m: 40.0               # the grid's side, recentred on the vehicle near an edge, m [10, 400]
    clearance_m: 0.6             # kept from unseen or occupied space, across and along the path, m [0, 5]
    max_age_s: 120.0             # a cell seen free longer ago is unknown again, s (0, 3600]
    drift_m_s: 0.02              # odometry drift: free distance lost per second of age, m/s [0, 1]
    clear_range_fraction: 0.9    # an empty obstacle sector is free to this fraction of max_range_m (0, 1]
    orbit_min_detection_fraction: 0.15  # the orbit passes this bound only while the pole is found in this
                                 # fraction of the detector's frames (0: always) [0, 1]
    detection_time_constant_s: 2.0  # that fraction's moving average, s (0, 60]
  tzone:                         # barrier only: the paper's T-zone beyond the pole's cylinder (docs/control.md)
    enabled: true                # false = the cylinders alone, no wire box or crossarm (docs/control.md, "T-zone"), bool
    box_height_m: 4.0            # h_z: the wire box's full height, centred on the crossarm's axis, m (0, 50]
    box_half_width_m: 4.5        # d_z: its reach either side of the pole across the wires (along the
                                 # crossarm; widened to the longest arm seen), m (0, 50]; 4.5 >= the
                                 # 4.45 `companiond coverage` derives for this rig (r_c 1.5 + r_z 2.75
                                 # + r_p 0.2); check-config warns below it
    swept_radius_m: null         # orientation unknown: the swept box reaches this far from the pole, m (0, 1000]
                                 # (at least d_z) or null (without end, as the wires: a slab at the arm's height)
    wire_azimuth_deg: null       # the wires' direction this flight, earth frame from north toward east,
                                 # deg [0, 360) or null (unknown: the swept box until perception orients it)
    crossarm_height_m: null      # the crossarm's axis height above home this flight, m [-100, 200] or null
    confirm_sightings: 3         # agreeing crossarm sightings before it is placed [1, 20]
    confirm_window_s: 1.0        # ... all within this long, s (0, 10]
    agree_height_m: 0.3          # sightings agree in height within this, m (0, 5]
    agree_azimuth_deg: 10.0      # ... and in the arm's azimuth within this, deg (0, 90]
    min_confidence: 0.5          # crossarm sightings below this confidence are ignored [0, 1]
    wires_without_pole: true     # wires seen place the wire box while no pole does (before any pole
                                 # is seen; docs/control.md "Wires without a pole"), bool

rc:                              # the secondary (pilot's inspect) transmitter
  source: mavlink                # where its channels come from: mavlink (the autopilot's RC_CHANNELS) |
                                 # crsf | sbus (a receiver on the companion's serial port `device`) |
                                 # joystick (a radio in USB joystick mode). With crsf/sbus/joystick the
                                 # autopilot's RC_CHANNELS are the master transmitter's, not used for sticks
  device: null                   # crsf/sbus: serial port, e.g. /dev/serial/by-id/usb-FTDI_..-if00-port0;
                                 # joystick: /dev/input/by-id/usb-..-event-joystick (or joystick.name)
  baud: null                     # serial baud; null = 420000 (crsf, 8N1) / 100000 (sbus, 8E2), [9600, 4000000]
  reopen_backoff_s: 0.5          # first retry after the device is missing, fails or vanishes, s (0, 10]
  reopen_backoff_max_s: 5.0      # retries double up to this, s (0, 60], >= reopen_backoff_s
  joystick:                      # source joystick: channel i = axes[i-1], axis min..max -> 1000..2000 us
    name: null                   # with device null: the first input device whose name contains this
    axes: [ABS_X, ABS_Y, ABS_Z, ABS_RX, ABS_RY, ABS_RZ, ABS_THROTTLE, ABS_RUDDER]  # evdev codes, 1-18 of them
    buttons: []                  # extra switch channels: [{channel: 9, button: BTN_TRIGGER}], 2000 us pressed
    rate_hz: 50.0                # frames per second while the sticks rest (events come only on change), Hz [5, 500]
  roll:                          # lateral stick -> body y velocity
    channel: 1                   # 1-based channel [1, 18] (crsf: [1, 16])
    pwm_min: 1000                # PWM at full left/down, us [800, 2200]
    pwm_trim: 1500               # PWM at centre, us
    pwm_max: 2000                # PWM at full right/up, us
    reversed: false              # flip the direction
  pitch:                         # fore/aft stick -> body x velocity (stick forward = low PWM)
    channel: 2
    pwm_min: 1000
    pwm_trim: 1500
    pwm_max: 2000
    reversed: true
  throttle:                      # throttle stick -> vertical velocity (centre = hold altitude)
    channel: 3
    pwm_min: 1000
    pwm_trim: 1500
    pwm_max: 2000
    reversed: false
  yaw:                           # yaw stick -> yaw rate
    channel: 4
    pwm_min: 1000
    pwm_trim: 1500
    pwm_max: 2000
    reversed: false
  inspect_switch:                # Inspect is allowed while this channel reads >= on_above_us; null: no switch
    channel: 7                   # [1, 18]
    on_above_us: 1700            # us [800, 2200]
  stick_deadband: 0.05           # fraction of half-travel around trim that reads as centred [0, 0.5]
  stale_timeout_s: 0.5           # no RC frame (RC_CHANNELS or the receiver's) this long -> hold failsafe, s (0, 5]

perception:
  camera_stale_timeout_s: 0.3    # a camera's newest frame older than this counts as no data, s (0, 5]
  level_with_attitude: true      # level the merged cloud with ATTITUDE roll/pitch before the histogram
  cameras:                       # the paper's rig (Remark 1): two cameras pitched +30 / -30 deg
    - name: up                   # label used in logs
      serial: "CHANGE-ME-up"     # the RealSense serial of this camera (companiond devices lists them);
                                 # null: the only camera found (one-camera rigs only), string
      width: 640                 # px (realsense: with fx..cy and depth_scale_m only checked against
                                 # what the camera reports; companiond devices prints its values)
      height: 480                # px
      fx: 554.256                # focal length, px (+-30 deg horizontal at 640 px)
      fy: 565.437                # px (+-23 deg vertical at 480 px)
      cx: 319.5                  # principal point, px
      cy: 239.5                  # px
      depth_scale_m: 0.001       # metres per depth unit (RealSense default)
      min_range_m: 0.2           # nearer depth is invalid, m
      max_range_m: 4.0           # farther depth is invalid, m
      mount_roll_deg: 0.0        # mount rotation camera -> body (FRD), deg
      mount_pitch_deg: 30.0      # optical axis pitched up 30 deg
      mount_yaw_deg: 0.0
      position_body_m: [0.1, 0.0, -0.05]  # camera origin in the body frame (FRD), m
    - name: down
      serial: "CHANGE-ME-down"
      width: 640
      height: 480
      fx: 554.256
      fy: 565.437
      cx: 319.5
      cy: 239.5
      depth_scale_m: 0.001
      min_range_m: 0.2
      max_range_m: 4.0
      mount_roll_deg: 0.0
      mount_pitch_deg: -30.0     # optical axis pitched down 30 deg
      mount_yaw_deg: 0.0
      position_body_m: [0.1, 0.0, 0.05]
  detector:
    pixel_stride: 2              # deproject every n-th pixel in x and y [1, 16]
    voxel_m: 0.05                # voxel-grid filter size, m
    outlier_radius_m: 0.15       # radius outlier removal: neighbourhood radius, m
    outlier_min_neighbours: 4    # ... fewer neighbours than this = outlier
    bin_m: 0.25                  # x-y histogram bin (the paper's 25 cm), m
    min_points: 30               # fewer supporting points = no pole
    min_confidence: 0.5          # lower confidence = no pole [0, 1]
    pole_radius_m: 0.3           # prior pole radius: first guess of the fit / the centroid push, m
    ground_clearance_m: 0.3      # points this close above a detected ground are not scored, m
    # beyond the paper (docs/perception.md): vertical-structure scoring, centreline refinement
    refine: cylinder             # cylinder (leaning-cylinder fit) | centroid (3x3-bin centroid +
                                 # (2/pi) r push) | none (the paper's raw peak bin)
    slice_m: 0.1                 # height slice of the vertical-structure score, m
    min_extent_m: 0.5            # a pole shows at least this much height, m
    column_cell_m: 0.05          # x-y cell of the column test, m
    column_min_height_m: 0.4     # a cell occupied over less height is not pole surface, m
    gather_radius_m: 0.75        # points this close to a candidate column feed its fit, m
    min_radius_m: 0.08           # credible fitted pole radius, lower bound, m
    max_radius_m: 0.5            # ... upper bound (a wall fits as a huge radius), m
    max_curvature: 0.1           # max |d2 radius / d height2| of the fit, 1/m (a sphere fails)
    max_rms_m: 0.02              # max RMS residual of the fit at close range, m
    rms_per_m2: 0.003            # ... plus this per m^2 of range (stereo noise ~ z^2 / fx), m,
                                 # for fx = 554 px; scaled by 554 / fx for coarser cameras
    trim_m: 0.03                 # fit residual beyond which a point is an outlier (or 3 RMS), m
    max_tilt_deg: 10.0           # max credible pole lean, deg
    max_candidates: 4            # columns examined per frame pair, best score first

mavlink:
  connection: "/dev/ttyS1,921600"  # the autopilot's TELEM2 serial port and baud (SERIAL2_BAUD 921,
                                   # SERIAL2_PROTOCOL 2); also /dev/ttyACM0,921600 (USB),
                                   # udpin:127.0.0.1:PORT, udpout:HOST:PORT, tcp:HOST:PORT. A device
                                   # missing at start is waited for; a lost link is reopened
  autopilot: ardupilot           # ardupilot | px4 (how modes are read, docs/autopilots.md)
  target_system: 1               # the vehicle's MAVLink system id [1, 255]
  target_component: 1            # the autopilot's component id [1, 255]
  own_component: 191             # our component id (MAV_COMP_ID_ONBOARD_COMPUTER) [1, 255]
  offboard_modes: [4]            # custom_mode values in which Inspect may run; only modes that follow
                                 # velocity setpoints: ArduCopter GUIDED = 4, PX4 OFFBOARD = 393216
                                 # (main mode 6 << 16)
  setpoint_rate_hz: 20.0         # SET_POSITION_TARGET_LOCAL_NED stream in Inspect, Hz [2, 100]; extra ones only when the command changes by >= 0.05 m/s or 3 deg/s
  heartbeat_timeout_s: 2.0       # autopilot HEARTBEAT silence -> stop streaming, s (0, 30]
  clock: autopilot               # autopilot: pace timeouts on time_boot_ms (sped-up SITL); wall: wall clock
  streams:                       # requested with MAV_CMD_SET_MESSAGE_INTERVAL, Hz (0 = do not request)
    rc_channels_hz: 50.0
    attitude_hz: 50.0
    local_position_ned_hz: 50.0
  signing:
    key_file: null               # path to a 32-byte MAVLink 2 signing key (or 64 hex characters), not
                                 # all zero, mode 0600 (owner only); null = no signing
    link_id: 0                   # signing link id [0, 255]
    max_streams: 256             # signed (link, sysid, compid) streams remembered for replay
                                 # protection, least recently used dropped first [1, 65536]
  obstacle_distance: true        # also send OBSTACLE_DISTANCE so ArduPilot AC_Avoid is a second layer
  named_value_rate_hz: 5.0       # NAMED_VALUE_FLOAT pole range/bearing for the GCS, Hz [0, 50]
  pin_peer: true                 # udpin: after the first packet from the autopilot (parsed, signed if
                                 # signing is on, its sysid/compid), answer only that address, bool
  trusted_network: false         # true allows listening on a network address (udpin/tcpin off loopback)
                                 # without signing: only on a closed network, bool

service:
  control_rate_hz: 50.0          # control step rate (also stepped on every fresh input), Hz [5, 400]
  systemd_notify: true           # sd_notify READY/WATCHDOG when run by systemd (NOTIFY_SOCKET set)
  camera_source:
    kind: realsense              # realsense | synthetic | replay | scene (docs/configuration.md)
    path: null                   # recording (replay: a .db3 from companiond record); scene file or shipped scene's name (scene)
    rate_hz: 30.0                # depth frame rate, Hz (0, 120] (realsense: a rate the camera offers at
                                 # this resolution: 6, 15, 30, 60 or 90)
    latency_s: 0.03              # simulated capture-to-delivery latency of synthetic/scene sources, s
    seed: 0                      # noise seed of synthetic/scene sources
    truth_detector: false        # scene only: the simulator's ideal detector (the scene's geometry at
                                 # each frame's pose) instead of the flight detector, bool
    realsense:                   # the RealSense cameras (kind: realsense; docs/hardware.md)
      visual_preset: default     # default | high_accuracy | high_density | medium_density | hand |
                                 # custom (custom: leave the camera's own settings alone)
      emitter_enabled: true      # IR projector on (texture for stereo on plain wood), bool
      global_time: true          # device timestamps in the host's time domain (librealsense global
                                 # time), mapped onto the service clock, bool
      intrinsics_tolerance_px: 0.5   # largest |config - device| of fx, fy, cx, cy, px (0, 50]
      stall_timeout_s: 1.0       # a camera without a frame this long is reported and reopened, s (0, 30]
      retry_interval_s: 2.0      # between attempts to find or open a missing camera, s (0, 60]
      filters:                   # librealsense post-processing, in Intel's order; all off by default
        decimation: 1            # decimation magnitude, 1 = off [1, 8]; the stream is then width x
                                 # magnitude by height x magnitude and the cameras above describe the
                                 # decimated frames (fx..cy divided by the magnitude)
        disparity_domain: true   # run spatial/temporal on disparity (Intel's recommendation), bool
        spatial:                 # edge-preserving smoothing
          enabled: false
          magnitude: 2           # iterations [1, 5]
          smooth_alpha: 0.5      # 1 = no smoothing [0.25, 1]
          smooth_delta: 20       # edge threshold, disparity steps [1, 50]
          holes_fill: 0          # 0 off, 1..4 = 2/4/8/16 px, 5 unlimited [0, 5]
        temporal:                # smoothing over past frames (lags a moving vehicle)
          enabled: false
          smooth_alpha: 0.4      # weight of the newest frame [0, 1]
          smooth_delta: 20       # edge threshold, disparity steps [1, 100]
          persistence: 3         # hole persistence: 0 off, 1 valid in 8/8 ... 8 indefinitely [0, 8]
        hole_filling: "off"      # off | fill_from_left | farest_from_around | nearest_from_around
                                 # (invents depth: off for obstacle detection unless measured)
  recording:                     # depth recording during companiond run (librealsense .db3 + sidecar)
    enabled: false               # bool
    directory: null              # where recordings go; null: beside the run log
    disk_budget_mib: 2048.0      # the recording stops before its files pass this, MiB (0, 1000000]
    frame_divisor: 3             # record every n-th frame of each camera (3: 10 Hz of 30) [1, 1000]
  log:
    directory: /var/log/companiond  # one JSON-lines log (+ .tlog) per run, never overwritten
    tlog: true                   # also write a MAVLink .tlog of all traffic
    level: info                  # debug | info | warning | error
    max_total_mb: 4096           # disk budget of the folder's run logs (.jsonl + .tlog): the oldest
                                 # runs are removed first, never the current one; null = no budget,
                                 # MB [1, 10000000]
