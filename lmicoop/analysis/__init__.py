"""Exact (non-conservative) analyses used to rate certificates.

``delay_spectrum``: characteristic roots, delay margins and stability windows of
linear systems with constant delays (re-exported by :mod:`lmicoop.delay`).
"""
