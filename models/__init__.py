"""Shipped model configs (TOML). ``isoride.load("kaul2019")`` reads ``kaul2019.toml`` here."""
