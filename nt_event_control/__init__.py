"""nt_event_control: event-based control with ROS 2 nodes around a ROS-free numerical core."""
