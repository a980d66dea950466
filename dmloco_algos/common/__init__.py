"""Pieces every stage shares: SB3 adapters, the artifact manifest, CLI helpers."""
