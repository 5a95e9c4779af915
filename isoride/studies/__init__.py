"""Layer 4: studies over many parameter sets (sweeps, calibration, reproduction)."""
