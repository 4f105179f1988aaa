#!/usr/bin/env python
"""Coverage-guided fuzzing of the shape language with atheris (libFuzzer for Python).

    pip install atheris                      # has wheels for CPython 3.11 on x86-64 Linux
    mkdir -p /tmp/clbox-dsl-corpus && python tests/fuzz/atheris_dsl.py -atheris_runs=200000 /tmp/clbox-dsl-corpus tests/fuzz/corpus
    python tests/fuzz/atheris_dsl.py -max_total_time=3600 -max_len=512 /tmp/clbox-dsl-corpus tests/fuzz/corpus
    CLBOX_FUZZ_DEVICE=1 python tests/fuzz/atheris_dsl.py ...   # also build and sample on PoCL (slow)

Arguments are libFuzzer's: corpus folders (the first one receives new interesting inputs), -runs,
-max_total_time, -max_len, -dict, ... Each input is decoded as UTF-8 (invalid bytes replaced) and
half the time grown into grammar-shaped text by the same generator the Hypothesis target uses, then
checked by the oracle in tests/fuzz/dslfuzz.py (bugs already reported, dslfuzz.KnownBug, are skipped
unless CLBOX_FUZZ_STOP_ON_KNOWN=1). A violation raises OracleFailure: libFuzzer prints
the traceback and writes the input to crash-<sha1>; keep it in tests/fuzz/corpus/ once fixed.
"""
from __future__ import annotations

import os
import random
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
for p in (str(HERE.parents[1]), str(HERE.parent)):
    if p not in sys.path:
        sys.path.insert(0, p)

import atheris  # noqa: E402

with atheris.instrument_imports():
    import lark  # noqa: F401

    import clbox.codegen  # noqa: F401
    import clbox.dsl  # noqa: F401

from fuzz import dslfuzz  # noqa: E402

DEVICE = os.environ.get("CLBOX_FUZZ_DEVICE") == "1"
STOP_ON_KNOWN = os.environ.get("CLBOX_FUZZ_STOP_ON_KNOWN") == "1"  # bugs already reported: go on by default


def test_one_input(data: bytes) -> None:
    fdp = atheris.FuzzedDataProvider(data)
    mode = fdp.ConsumeIntInRange(0, 3)
    if mode == 0:  # the bytes themselves are the text
        text = fdp.ConsumeBytes(fdp.remaining_bytes()).decode("utf-8", "replace")
    elif mode == 1:  # unicode text, any code points
        text = fdp.ConsumeUnicodeNoSurrogates(fdp.remaining_bytes())
    else:  # grammar-shaped text (and its mutation) seeded by the bytes
        rng = random.Random(fdp.ConsumeBytes(16))
        text = dslfuzz.well_formed(rng, rng.choice(dslfuzz.DIMS), depth=rng.choice([1, 2, 3]))
        if mode == 3:
            text = dslfuzz.mutate(text, rng)
    try:
        dslfuzz.check(text, device=DEVICE)
    except dslfuzz.KnownBug:
        if STOP_ON_KNOWN:
            raise


def main() -> None:
    atheris.Setup(sys.argv, test_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
