#!/usr/bin/env python3
"""The clbox benchmark (see clbox/bench.py): `python scripts/bench.py [--json] [--quick]`."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from clbox.bench import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main())
