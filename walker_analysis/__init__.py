"""walker_analysis."""
