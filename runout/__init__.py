"""runout."""
