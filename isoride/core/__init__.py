"""Layer 0: errors, topologies and the parameter spec, configs, output writing."""
