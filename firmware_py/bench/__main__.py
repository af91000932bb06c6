"""``python -m firmware_py.bench``: see ``firmware_py.bench.suite``."""
import sys

from firmware_py.bench.suite import main

sys.exit(main())
