"""walker_sim."""
