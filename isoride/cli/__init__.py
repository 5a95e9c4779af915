"""Layer 6: the command line (``isoride``)."""
from .main import main

__all__ = ["main"]
