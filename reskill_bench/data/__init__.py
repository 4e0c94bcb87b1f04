"""Demonstration datasets and the skill-window view over them."""
