"""Layer 2: the analyses (modes, FRF, PSD, roads, time response, comfort, comparison)."""
