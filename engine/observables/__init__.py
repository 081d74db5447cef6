"""engine/observables."""
