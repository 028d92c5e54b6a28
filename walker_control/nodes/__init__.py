"""Controller nodes (thin rclpy wrappers over walker_control.laws)."""
