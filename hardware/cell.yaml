# The real cell: a scenario for `driver: hardware` (docs/design.md §7). Units: m, rad, s, N, Hz;
# poses are Drake Transforms with the rotation in degrees. `hardprobe scenario --write FILE`
# writes this template.
# A TEMPLATE, not a cell: copy it and fill in the three settings marked REQUIRED-BLANK (the
# controller's address, the load cell's port, the camera extrinsics). Left blank, loading it fails
# naming the first one, so this file can never drive an arm at an address nobody wrote down.
# Every safety-relevant setting (address, port, what is read from it, TCP, payload, force limit,
# timeouts, speed and stop limits) is required: the code has no default for it, this file states
# it. Load the hardware part with hardprobe.hardware.config.load_hardware_config(path); the other
# scenario sections (object, arm, ...) keep their defaults here.
# Probe protocol: the real cell runs the same ProbeProtocol as the simulated one
# (core/probing/protocol.py; docs/design.md section 4) with the values of `protocol:` below over
# it. The shared protocol's speeds (travel 3 rad/s at 6 rad/s^2, approach 50 mm/s then 5 mm/s
# over a slow zone of 3 std + 1 mm, >= 2 mm, press steps at 16 mm/s, retract 100 mm/s) are
# within the UR5e's published limits (180 deg/s per joint, 1 m/s at the TCP) but none has been
# run on the arm; the section keeps the slower values from before issue 13 until they are. A
# session spec's protocol cannot override a value set here.
driver: hardware
hardware:
  # Station I/O period (s): robot polling, servoJ commands and force publishing, 125 Hz.
  control_period: 0.008
  # Probe-protocol values of this cell (ProbeProtocol names and units), replacing the shared
  # protocol's; leave a key out to run the shared value. Not verified on the arm: the values
  # from before issue 13, slower than the simulated cell's.
  protocol:
    # Travel between probes (rad/s, rad/s^2): shared 3.0 and 6.0.
    joint_speed_rad_s: 2.0
    joint_accel_rad_s2: 3.0
    # Approach (mm/s) outside the slow zone, and the slow zone's least length (mm): shared 50, 2.
    fast_speed_mm_s: 20.0
    approach_min_mm: 10.0
    # Press steps and their acceleration (mm/s, mm/s^2): shared 16 and 1000.
    press_speed_mm_s: 4.0
    press_accel_mm_s2: 100.0
    # Retract (mm/s) and the other line motions' acceleration (mm/s^2): shared 100 and 500.
    retract_speed_mm_s: 20.0
    line_accel_mm_s2: 100.0
    # Wait (s) after the arm is still before the tare's readings: shared 0.05.
    tare_settle_s: 0.1
  # SCHED_FIFO priority (1-99) of the cell process that runs the device I/O and the safety
  # loops, so other load on the PC cannot delay them; 0 = normal scheduling. Needs root,
  # CAP_SYS_NICE or an rtprio limit (/etc/security/limits.conf); else a warning, normal priority.
  cell_priority: 20
  robot:
    # REQUIRED-BLANK: the controller's IPv4/IPv6 address (e.g. the UR default 192.168.1.10 is
    # NOT assumed). The dashboard (29999), script (30003) and RTDE (30004) ports are probed with
    # a real handshake first, so a wrong IP fails in connect_timeout s per port.
    ip:
    connect_timeout: 2.0
    # RTDE output rate requested from the controller (e-Series: 500 Hz).
    rtde_frequency: 500.0
    # How late the controller's newest packet may be before the data counts as stale (s): its
    # timestamp standing still or falling behind the host clock (hardware/ur_driver.py PacketLag).
    stale_timeout: 0.05
    # Controller-side RTDE input watchdog (Hz): if the host stops writing for 1/f s, the
    # controller stops the program and the arm. The stop of last resort on a dead link.
    watchdog_min_frequency: 20.0
    # Rate of the driver's supervisor thread: link, freshness and safety checks (Hz).
    supervisor_rate: 250.0
    # Ball centre in the flange frame, UR pose [x, y, z, rx, ry, rz]: the offset bracket puts the
    # stylus axis 70 mm off the flange axis, the ball 80 mm out (models/stylus.sdf).
    tcp: [0.07, 0.0, 0.08, 0.0, 0.0, 0.0]
    # Bracket and cell 0.07 kg + stylus 0.01 kg; centre of mass (models/stylus.sdf).
    payload_mass: 0.08
    payload_cog: [0.048, 0.0, 0.017]
    # Joint speed cap for servoJ targets (rad/s); the UR5e's limit is pi.
    max_joint_speed: 3.141592653589793
    # servoJ smoothing: lookahead time (s, 0.03..0.2) and proportional gain (100..2000).
    servo_lookahead_time: 0.1
    servo_gain: 300.0
    # Deceleration of a commanded stop (servoStop, stopJ; rad/s^2).
    stop_deceleration: 10.0
  load_cell:
    # REQUIRED-BLANK: serial device of the transmitter, e.g. /dev/ttyUSB0 (a pyserial URL is
    # also accepted for the ascii backend).
    port:
    # ascii: send ascii_query + CR LF, read one number a line; modbus: Modbus RTU.
    protocol: modbus
    baud: 115200
    # A read slower than this is a cell_timeout fault (s).
    timeout: 0.05
    # Modbus RTU: slave address, first register of the signed 32-bit value (high word first),
    # function 3 (holding) or 4 (input registers).
    slave_address: 1
    register: 0
    modbus_function: 3
    # ASCII: the query line the transmitter answers with one reading.
    ascii_query: READ
    # Force (N, compression positive) = sign * newtons_per_raw * (raw - tare).
    newtons_per_raw: 0.001
    sign: 1.0
    # Readings averaged for the tare, taken when the station starts (stylus free!).
    tare_samples: 50
    # Polling rate, and the achieved rate below which the cell faults (cell_rate), Hz.
    poll_hz: 250.0
    min_rate_hz: 50.0
  force_watchdog:
    # Independent over-force stop (N), just under the 1 kg cell's 9.81 N capacity; the probe
    # controller's 8 N press limit acts first.
    limit: 9.0
    # Watchdog thread rate (Hz) and the oldest cell sample it accepts (s).
    rate: 500.0
    max_sample_age: 0.1
  camera:
    # replay (a .ply/.pcd capture, always available), realsense (pyrealsense2) or percipio
    # (the vendor's pcammls SDK).
    backend: replay
    # The capture to replay (replay backend only); points in the camera frame C, metres.
    file: captures/t0.ply
    # REQUIRED-BLANK: extrinsics, the camera pose in the world frame W as calibrated on this
    # cell: a Drake Transform, m and degrees (the sim's camera, whose optical frame looks along
    # +z with +y down, would be X_WC: {translation: [0.5, 0.0, 0.45],
    # rotation: !Rpy {deg: [-130.695531, 0.0, 90.0]}}).
    X_WC:
    # Device serial ("" = first device found) and depth stream size (pixels).
    serial: ""
    width: 640
    height: 480
    # Accepted depth range (m): points outside it are dropped.
    depth_range: [0.15, 2.0]
