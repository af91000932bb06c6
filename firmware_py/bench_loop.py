"""``python -m firmware_py.bench_loop``: the process parts of the benchmark (``firmware_py.bench.loop``)."""
import sys

from firmware_py.bench.loop import main

if __name__ == "__main__":
    sys.exit(main())
