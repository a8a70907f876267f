# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0
# The SimpleFOC hardware bridge in place of the simulated plant (doc/simplefoc_hardware.md, "SimpleFOC hardware bridge").
#   ros2 run nt_event_control bridge     --ros-args --params-file config/simplefoc.yaml
#   ros2 run nt_event_control observer   --ros-args --params-file config/simplefoc.yaml
#   ros2 run nt_event_control controller --ros-args --params-file config/simplefoc.yaml
# The motor data are Table 1's; put your motor's here.  The loop runs at 2 kHz, not the paper's
# 20 kHz: one monitoring line per sample has to cross the serial link (see doc/simplefoc_hardware.md, "Serial
# bandwidth"), and the shipped gains are stable down to about 2 kHz (at 1 kHz they are not).
# The scenario stays within the motor's ratings (7 A): a speed step 500 -> 1200 rpm and a
# 0.09 N m load step peak at 5.1 A and 5.7 A offline (6.5 A without the current limit).  The paper's 0.5 N m needs 19.5 A (30.5 A
# peak): it stays in config/pmsm.yaml, which reproduces the paper in simulation.
/**:
  ros__parameters:
    model: pmsm
    # Hz; = the firmware's paced loop rate / monitor_downsample.  The bridge measures the line
    # rate at every (re)connection and refuses to enable the motor if it is off by > 2 %.
    # Highest rate at which the loop's decision latency stays below one sample period at p99
    # (paced, realtime_priority 80, 2 cores, quiet; doc/benchmarks.md):
    #   all nodes in one process  3 kHz   (p99 0.23 ms; every sample decided up to 20 kHz)
    #   plant/bridge + composed   1.5 kHz (p99 0.47 ms; at 2 kHz 0.53 ms, over the pty 0.52 ms)
    #   three processes           1.5 kHz (p99 0.62 ms; at 2 kHz 0.58 ms)
    # At 2 kHz every setup decides every sample with p99 below 1 ms: run the bridge with the
    # composed executable and realtime_priority on hardware.
    sample_rate_hz: 2000.0
    duration_s: 12.0             # s; the simulated device's run (the bridge itself runs until stopped)
    pole_pairs: 4.0
    stator_inductance_h: 2.0e-4
    stator_resistance_ohm: 0.36
    viscous_damping_nms_per_rad: 2.637e-6
    rotor_inertia_kgm2: 7.066e-6
    flux_linkage_wb: 0.0064
    bus_voltage_v: 24.0
    rated_current_a: 7.0
    rated_speed_rpm: 4107.0
    metrics_transient_s: 1.0
    metrics_recovery_band_rpm: 20.0
    # Real-time options of each node process (doc/ros_interface.md, "Real-time options"); read at start, off
    # by default.  Applied to every thread of the process (executor, Fast DDS, the serial
    # reader); where the system does not permit one, the node logs a warning naming it and runs
    # without it.  Measured on a shared 2-core host at load average 16-22 (indicative; medians
    # of 3 runs, bench_ros.py --paced, the simulated plant paced at 2 kHz), decision latency
    # sample -> lockstep/decided, p50 / p99:
    #   realtime_priority 80: one process 0.25 / 0.39 ms, plant + composed 0.43 / 1.08 ms,
    #                         three processes 0.48 / 1.8 ms, every sample decided (but 21 at
    #                         start in some runs: the loop's start-up)
    #   off:                  one process 1.9 / 9.4 ms; composed and three fell behind (0.5 s,
    #                         a third of the samples never decided)
    # lock_memory made no measurable difference there.
    # realtime_priority: 80      # SCHED_FIFO priority 1..99 (0 = off); needs CAP_SYS_NICE or
    #                            # RLIMIT_RTPRIO >= it (ulimit -r, limits.conf rtprio)
    # cpu_affinity: [1]          # CPUs the process may run on ([] = any)
    # lock_memory: true          # mlockall, pages locked when first touched: never paged out;
    #                            # CAP_IPC_LOCK or an unlimited RLIMIT_MEMLOCK

/**/bridge:
  ros__parameters:
    port: /dev/ttyACM0            # or /dev/serial/by-id/... (stable across replugs)
    baud_rate: 921600             # bit/s; 115200 cannot carry a 2 kHz monitoring stream
    line_ending: "\n"             # the Commander's eol
    motor_letter: M               # commander.add('M', onMotor, ...)
    monitor_variables: [voltage_q, current_q, velocity]   # no angle: it grows without bound
    monitor_downsample: 10        # loop calls per monitoring line (20 kHz loop -> 2 kHz)
    monitor_decimals: 3           # worst-case line 30 bytes (+ a 10-byte echo): 800 kbit/s
    target_decimals: 3            # V; 1 mV steps, far below the trigger threshold m
    velocity_lpf_tf_s: 1.0e-6     # s; no filtering at a 50 us loop (0 can make it NaN for good)
    current_lpf_tf_s: 1.0e-6      # s; likewise for i_q
    command_lease_s: 0.5          # s; controller liveliness lease: zero target + disable when lost
    # The sketch's command watchdog (doc/board_watchdog.md): the board disables the motor when no
    # line came for WATCHDOG_TIMEOUT_MS (100 ms); read back with 'WT' at configure.
    require_board_watchdog: true  # refuse a board without it (false: a warning at every activation)
    watchdog_keepalive_s: 0.025   # s; 'W' when nothing else was written this long (<= timeout / 4)

/**/plant:
  ros__parameters:
    # the simulated SimpleFOC device (python -m nt_event_control.simplefoc.sim_device) reads these
    initial_speed_rpm: 500.0
    load_times_s: [0.0, 10.0]
    load_torque_nm: [0.0, 0.09]   # N m; 3.5 A steady, 5.7 A peak (rated 7 A; 6.5 A unlimited)
    speed_noise_rpm: 3.0
    current_noise_a: 0.05
    noise_seed: 0

/**/observer:
  ros__parameters:
    observer_gains_1: [14.0, 5.0, 2.0]
    observer_bandwidth_1: 4500.0
    observer_gains_2: [7.0, 4.0]
    observer_bandwidth_2: 3500.0

/**/controller:
  ros__parameters:
    controller_type: nonrecursive
    reference_times_s: [0.0, 8.0]
    reference_speed_rpm: [500.0, 1200.0]
    high_gain_L: 3.0
    gain_K: [2.5, 3.0]
    epsilon: 300.0
    m: 0.2
    m_bar: 1.2
    # A; the rating (rated_current_a), as SimpleFOC's motor.current_limit: the command is kept
    # within R_s x 7 A - m = 2.32 V of the back-EMF, so |i_q| <= 7 A (doc/faults_and_safety.md, "Current limit").
    # It cuts the periodic (m = 0) speed step's 9.2 A to 6.5 A; at m = 0.2 it acts on 2 samples.
    current_limit_a: 7.0
    # stale estimates: send nothing, keep the last command (zero_feedforward drops the load
    # compensation and can trip the drive under load: doc/faults_and_safety.md, "Faults and bad input")
    estimate_loss_policy: hold_command
