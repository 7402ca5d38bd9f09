"""hsitool.sim stage."""
