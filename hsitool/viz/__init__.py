"""hsitool.viz stage."""
