<?xml version="1.0" encoding="UTF-8"?>
<!-- SPDX-FileCopyrightText: 2026 nt_event_control maintainers -->
<!-- SPDX-License-Identifier: Apache-2.0 -->
<!--
  SROS2 access-control policy of nt_event_control (schema: sros2/policy/schemas/policy.xsd,
  version 0.2.0).  One enclave per process:

    /nt_event_control/plant       simulated PMSM (executable plant)
    /nt_event_control/observer    disturbance observer
    /nt_event_control/controller  controller (trigger, control law)
    /nt_event_control/bridge      SimpleFOC hardware bridge (in place of plant)
    /nt_event_control/sim         the one-process main job (executable sim; with its record option, the recorder too)
    /nt_event_control/composed    observer + controller (+ bridge) in one process (composed, composed_bridge)
    /nt_event_control/recorder    the recorder (executable recorder)
    /nt_event_control/operator    a person or tool that sets the speed reference and watches

  Who may publish what: only the controller publishes u_q_command (and lockstep/decided); only
  plant and bridge publish joint_states (and the plant /clock); only the observer publishes
  disturbance_estimates.  Every other node only subscribes.  Topic names are relative, as the
  nodes create them: for a namespaced loop (namespace:=motor1) set ns="/motor1" on each profile.

  The controller subscribes to speed_reference, its run-time speed reference (sensor_msgs/JointState,
  velocity[0] in rad/s, README "Run-time speed reference"); the operator may publish it.
  Every node publishes its status on /diagnostics (diagnostic_msgs/DiagnosticArray); the
  controller publishes ~/controller_state (sensor_msgs/JointState, README "Controller state").
  Each node also has the standard node interfaces: it publishes rosout and /parameter_events
  and serves its parameter services and ~/get_type_description; observer and controller
  (use_sim_time in the launch file) read /clock.  Bridge and controller are managed (lifecycle) nodes: they
  publish ~/transition_event and serve ~/change_state, ~/get_state, ~/get_available_states,
  ~/get_available_transitions and ~/get_transition_graph.

  The README's "Security (SROS2)" section gives the ros2 security commands that make a keystore,
  the enclaves and their permissions from this file (installed in share/nt_event_control/security).
-->
<policy version="0.2.0">
  <enclaves>
    <enclave path="/nt_event_control/plant">
      <profiles>
        <profile ns="/" node="plant">
          <topics publish="ALLOW">
            <topic>joint_states</topic>
            <topic>/clock</topic>
            <topic>rosout</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>u_q_command</topic>
            <topic>lockstep/decided</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/nt_event_control/observer">
      <profiles>
        <profile ns="/" node="observer">
          <topics publish="ALLOW">
            <topic>disturbance_estimates</topic>
            <topic>rosout</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joint_states</topic>
            <topic>/clock</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/nt_event_control/controller">
      <profiles>
        <profile ns="/" node="controller">
          <topics publish="ALLOW">
            <topic>u_q_command</topic>
            <topic>lockstep/decided</topic>
            <topic>rosout</topic>
            <topic>~/transition_event</topic>
            <topic>~/controller_state</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joint_states</topic>
            <topic>disturbance_estimates</topic>
            <topic>/clock</topic>
            <topic>speed_reference</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/change_state</service>
            <service>~/get_state</service>
            <service>~/get_available_states</service>
            <service>~/get_available_transitions</service>
            <service>~/get_transition_graph</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/nt_event_control/bridge">
      <profiles>
        <profile ns="/" node="bridge">
          <topics publish="ALLOW">
            <topic>joint_states</topic>
            <topic>rosout</topic>
            <topic>~/transition_event</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>u_q_command</topic>
            <topic>lockstep/decided</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/change_state</service>
            <service>~/get_state</service>
            <service>~/get_available_states</service>
            <service>~/get_available_transitions</service>
            <service>~/get_transition_graph</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/nt_event_control/sim">
      <!-- one process, one DDS participant: its permissions are the union of these profiles -->
      <profiles>
        <profile ns="/" node="plant">
          <topics publish="ALLOW">
            <topic>joint_states</topic>
            <topic>/clock</topic>
            <topic>rosout</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>u_q_command</topic>
            <topic>lockstep/decided</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
        <profile ns="/" node="observer">
          <topics publish="ALLOW">
            <topic>disturbance_estimates</topic>
            <topic>rosout</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joint_states</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
        <profile ns="/" node="controller">
          <topics publish="ALLOW">
            <topic>u_q_command</topic>
            <topic>lockstep/decided</topic>
            <topic>rosout</topic>
            <topic>~/transition_event</topic>
            <topic>~/controller_state</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joint_states</topic>
            <topic>disturbance_estimates</topic>
            <topic>speed_reference</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/change_state</service>
            <service>~/get_state</service>
            <service>~/get_available_states</service>
            <service>~/get_available_transitions</service>
            <service>~/get_transition_graph</service>
          </services>
        </profile>
        <!-- the recorder of sim with the record option, in the same process -->
        <profile ns="/" node="recorder">
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joint_states</topic>
            <topic>disturbance_estimates</topic>
            <topic>u_q_command</topic>
            <topic>lockstep/decided</topic>
            <topic>/clock</topic>
            <topic>controller/controller_state</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
        <profile ns="/" node="command_counter">
          <topics publish="ALLOW">
            <topic>rosout</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>u_q_command</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/nt_event_control/composed">
      <!-- executables composed and composed_bridge: one process, one participant; on ROS
           time (no use_sim_time), so no /clock; the bridge profile for composed_bridge -->
      <profiles>
        <profile ns="/" node="observer">
          <topics publish="ALLOW">
            <topic>disturbance_estimates</topic>
            <topic>rosout</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joint_states</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
        <profile ns="/" node="controller">
          <topics publish="ALLOW">
            <topic>u_q_command</topic>
            <topic>lockstep/decided</topic>
            <topic>rosout</topic>
            <topic>~/transition_event</topic>
            <topic>~/controller_state</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joint_states</topic>
            <topic>disturbance_estimates</topic>
            <topic>speed_reference</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/change_state</service>
            <service>~/get_state</service>
            <service>~/get_available_states</service>
            <service>~/get_available_transitions</service>
            <service>~/get_transition_graph</service>
          </services>
        </profile>
        <profile ns="/" node="bridge">
          <topics publish="ALLOW">
            <topic>joint_states</topic>
            <topic>rosout</topic>
            <topic>~/transition_event</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>u_q_command</topic>
            <topic>lockstep/decided</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/change_state</service>
            <service>~/get_state</service>
            <service>~/get_available_states</service>
            <service>~/get_available_transitions</service>
            <service>~/get_transition_graph</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/nt_event_control/recorder">
      <!-- the recorder executable; topics given with its `topics` parameter must be added -->
      <profiles>
        <profile ns="/" node="recorder">
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joint_states</topic>
            <topic>disturbance_estimates</topic>
            <topic>u_q_command</topic>
            <topic>lockstep/decided</topic>
            <topic>/clock</topic>
            <topic>controller/controller_state</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/nt_event_control/operator">
      <!-- a tool that sets the speed reference, arms and disarms (lifecycle) and watches the
           loop: it may not publish commands -->
      <profiles>
        <profile ns="/" node="operator">
          <topics publish="ALLOW">
            <topic>speed_reference</topic>
            <topic>rosout</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joint_states</topic>
            <topic>disturbance_estimates</topic>
            <topic>u_q_command</topic>
            <topic>lockstep/decided</topic>
            <topic>/clock</topic>
            <topic>/controller/controller_state</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics publish="ALLOW" subscribe="ALLOW">
            <topic>/parameter_events</topic>
          </topics>
          <services request="ALLOW">
            <service>/controller/describe_parameters</service>
            <service>/controller/get_parameters</service>
            <service>/controller/list_parameters</service>
            <service>/controller/set_parameters</service>
            <service>/observer/describe_parameters</service>
            <service>/observer/get_parameters</service>
            <service>/observer/list_parameters</service>
            <service>/observer/set_parameters</service>
            <!-- ros2 lifecycle get / list / set: arming (activate) and disarming the bridge -->
            <service>/bridge/change_state</service>
            <service>/bridge/get_state</service>
            <service>/bridge/get_available_transitions</service>
            <service>/controller/change_state</service>
            <service>/controller/get_state</service>
            <service>/controller/get_available_transitions</service>
          </services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
