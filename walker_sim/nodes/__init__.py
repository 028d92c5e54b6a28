"""The simulator node (thin rclpy wrapper over walker_sim's hybrid engine)."""
