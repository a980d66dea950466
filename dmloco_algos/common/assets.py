"""Where the shipped artifacts live: ``dmloco_algos/assets`` (package data, installed with the wheel)."""

from __future__ import annotations

from pathlib import Path

ASSETS_DIR: Path = Path(__file__).resolve().parents[1] / "assets"
"""The package's ``assets/`` folder: experts, the pretrained and finetuned policies, the language encoder."""
