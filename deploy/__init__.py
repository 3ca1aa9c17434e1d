"""Deployment: the ``comets`` command, launcher, configurations and containers."""
