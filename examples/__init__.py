"""Runnable examples; each is also executed by a test at a tiny budget."""
