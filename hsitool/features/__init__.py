"""hsitool.features stage."""
