"""Benchmarks and their naive references (DESIGN.md, "Performance targets"): each function returns
a dict of figures and prints nothing; ``wcnav bench`` prints them."""
