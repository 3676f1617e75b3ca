# bubble_installation: the whole graph as supervised child processes (`bubble_installation --config <this>`).
# Relative paths are taken from working_directory (default: where bubble_installation is started; the
# systemd unit config/bubble_installation.service sets it to the checkout).
installation:
  log_dir: log/installation      # <node>.log (stdout+stderr, all starts), <node>.pid, supervisor.pid,
                                 # installation.log (the supervisor's own), status.json (states, restarts)
  environment:                   # for every child; the supervisor watches /diagnostics in this ROS_DOMAIN_ID
    PYTHONUNBUFFERED: "1"
    NUMBA_NUM_THREADS: "1"       # four processes share the machine's cores
    OPENBLAS_NUM_THREADS: "1"    # (bubble_ros.nodes sets it too: a BLAS thread pool costs seconds at start)
    # ROS_DOMAIN_ID: "0"         # default: the supervisor's own environment (systemd unit)
    # BUBBLE_ROS_NETWORK: "1"    # a camera driver on another computer (default: DDS on this machine only)
  restart:                       # delay before restart k in a row: initial_s * factor^(k-1), at most max_s
    initial_s: 0.25
    factor: 2.0
    max_s: 30.0
    stable_after_s: 30.0         # a child that ran this long is healthy again: the next restart waits initial_s
  stop_timeout_s: 10.0           # on SIGINT/SIGTERM: SIGINT the children, SIGKILL what still runs after this
  max_log_bytes: 50000000        # per node log; rotated to <node>.log.1 .. .log.<log_backups>
  log_backups: 3
  standby_delay_s: 5.0           # a node's next standby starts this long after it (not to slow its start)

  # Started in this order (downstream first, so the first skeletons find their subscribers). Every node but
  # skeleton_publisher publishes its health on /diagnostics each second: that is the heartbeat. Per node:
  #   enabled, executable (console script next to the interpreter, or a path), params_file (one or a list),
  #   params (-p overrides, nested mappings = dotted names), args, environment,
  #   restart: always | on-failure | never,
  #   heartbeat_timeout_s: hung when its DiagnosticStatus '<heartbeat_name>' (default bubble_ros/<node>) is not
  #     seen on /diagnostics for this long (0 = exits only), checked from startup_timeout_s after a start on
  #     (after an update the first input compiles the numba kernels: allow minutes on a slow machine),
  #   standby: keep a second process of the node imported and warmed, waiting (~100-200 MB each); a restart
  #     hands it "start" and skips interpreter, imports and numba set-up (bench_restart: restart -> output).
  nodes:
    simulator:
      standby: true
      params_file: config/simulator.yaml
      params:
        scene: default
      heartbeat_timeout_s: 20.0  # one callback may step 25 frames on a loaded machine
      startup_timeout_s: 300.0
    stabilizer:
      standby: true
      params_file: config/stabilizer.yaml
      heartbeat_timeout_s: 10.0
      startup_timeout_s: 60.0
    visualizer:
      standby: true
      params_file: config/visualizer.yaml
      params:
        output: save
        rrd_path: out/installation.rrd
      heartbeat_timeout_s: 20.0
      startup_timeout_s: 120.0
    skeleton_publisher:
      standby: true
      params_file: config/skeleton_publisher.yaml
      params:                    # a stand-in visitor, looping all day
        source: synthetic
        gesture: blow_and_close
        loop: true
        match_settle_s: 0.0      # a looping stand-in loses nothing that matters: a restart publishes at once
        # source: markers          # an Azure Kinect ROS driver publishing body tracking on markers_topic
        # markers_topic: /body_tracking_data
    bag_recorder:
      enabled: false             # a day of film meshes is large: record only what you need
      params_file: config/bag_recorder.yaml
      heartbeat_timeout_s: 20.0
      params:
        topics: [/bubble/skeleton, /bubble/wands, /diagnostics]
