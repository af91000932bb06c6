"""``python -m firmware_py`` (auv-firmware): the process entry lives in ``firmware_py.runtime.main``."""
import sys

from firmware_py.runtime.main import main

sys.exit(main())
