"""``python -m drumflow.presets [--check]``: rewrite (or check) the shipped preset TOML files."""

import sys

from . import main

sys.exit(main())
