# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0
# PMSM speed regulation, Dong & Zhao (2024) Sec. 6.  One section per node plus /** for all.
# The offline simulator and the ROS nodes read this same file:
#   python -m nt_event_control.offline --params-file config/pmsm.yaml
#   ros2 run nt_event_control controller --ros-args --params-file config/pmsm.yaml
# The paper's printed controller settings (P, epsilon) with everything else as config/pmsm.yaml.
# They chatter: see doc/reproduction.md, "PMSM: literal vs shipped settings".
/**:
  ros__parameters:
    model: pmsm
    sample_rate_hz: 20000.0      # Hz (Table 1)
    duration_s: 12.0             # s
    # Table 1 motor data (SI units)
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

/**/plant:
  ros__parameters:
    initial_speed_rpm: 500.0
    load_times_s: [0.0, 10.0]
    load_torque_nm: [0.0, 0.5]
    # white sensor noise (std); 0 for an ideal sensor.  With ideal sensors the loop goes
    # quiet after each transient and counts are tens of triggers, not a trade-off curve.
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
    reference_speed_rpm: [500.0, 1500.0]
    high_gain_L: 3.0
    gain_K: [2.5, 3.0]
    lyapunov_P: [200.0, 0.5, 0.5, 200.0]   # as printed; does not satisfy eq. (15) for this K
    epsilon: 0.3
    m: 0.2          # V
    m_bar: 1.2      # V (the paper gives none)
