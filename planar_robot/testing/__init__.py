"""Test helpers (used by test/ and bench/): private DDS domains, processes, polling."""
