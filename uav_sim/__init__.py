"""Simulated world, heterogeneous UAVs, their sensors and renderer, and the control centre."""
