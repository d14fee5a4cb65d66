"""Generators of test inputs (simulated shoe logs, long treadmill-like trials).

They share no code with the stages they test: from slippipe they use only the data containers
(``slippipe.trial``), the C3D reader for input and ``write_forcelog`` for output (tests, tools).
"""
