"""Benchmarks (figures only, never imported by the flight code): ``python -m firmware_py.bench``.

- ``suite``  the core step and the entry point of every part
- ``loop``   the wall-clock loop, lockstep and plant parts (``python -m firmware_py.bench_loop``)
- ``link``   the ground-station link's cost inside the loop process (``python -m firmware_py.bench.link``)
"""
