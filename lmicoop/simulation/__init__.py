"""Simulators: static-graph closed loops (static.py) and delay systems (delay.py)."""
