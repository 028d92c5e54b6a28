"""walker_control."""
