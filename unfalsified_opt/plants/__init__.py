"""Plant models used by the scenarios."""
