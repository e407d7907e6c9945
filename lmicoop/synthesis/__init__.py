"""Synthesis: regulator equations, stabilizing gains, distributed observer gains."""
