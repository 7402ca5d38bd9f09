"""hsitool.causal stage."""
