"""Ragno: the control stack of a six-legged walking robot. The layout: docs/overview.md."""

from pathlib import Path

# The checkout the package runs from (`make` installs it editable): schemas/, scenarios/,
# bench/, firmware/ and hil/ are read from here.
REPO = Path(__file__).resolve().parent.parent
