"""hsitool.batch stage."""
