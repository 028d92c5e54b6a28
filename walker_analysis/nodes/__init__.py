"""rclpy nodes over walker_analysis."""
