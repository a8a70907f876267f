# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0
# Single-link robot arm, Dong & Zhao (2024) Sec. 5, eq. (27).
#   python -m nt_event_control.offline --params-file config/robot_arm.yaml [--controller baseline]
/**:
  ros__parameters:
    model: robot_arm
    sample_rate_hz: 1000.0       # Hz (the paper gives none; 1 kHz)
    duration_s: 20.0             # s
    metrics_transient_s: 2.0     # s

/**/plant:
  ros__parameters:
    initial_state: [1.0, 1.0, 1.0]
    # the paper's d1, d2 act on channels 2 and 3
    disturbance_expressions: ["0", "2 + 0.5*cos(t)", "0.5*exp(-t)"]
    plant_substeps: 4

/**/observer:
  ros__parameters:
    observer_gains_2: [12.0, 25.0, 10.0]
    observer_bandwidth_2: 3.0
    observer_gains_3: [20.0, 12.0]
    observer_bandwidth_3: 2.0

/**/controller:
  ros__parameters:
    controller_type: nonrecursive
    reference_expression: "sin(t) + cos(t + pi/3)"
    high_gain_L: 3.0
    gain_K: [6.0, 8.0, 8.0]
    epsilon: 0.1
    m: 1.0
    m_bar: 1.5
    # baseline (command-filtered backstepping, paper ref. [17]), used with --controller baseline
    baseline_gains: [4.0, 2.0, 14.0]
    baseline_filter_bandwidths: [200.0, 200.0]
    baseline_gamma: 0.03
    baseline_sigma: 0.5
    baseline_t_max_s: 0.5
