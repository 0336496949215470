"""Scenario configuration files (one TOML per scenario), shipped as package data."""
