"""Tables and plots from runs and result files."""
