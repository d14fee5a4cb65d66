"""Fuzz tests: seeded mutators of real C3D files, force logs and trial files, and their oracle."""
