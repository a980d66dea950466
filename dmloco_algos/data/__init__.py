"""Datasets: collection from the experts (clean, DART, DAgger with phase-aligned labels) and Minari I/O."""
