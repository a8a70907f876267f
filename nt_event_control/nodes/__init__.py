"""rclpy node entry points (plant, observer, controller, simulation driver)."""
