#!/usr/bin/env python
"""Long-budget fuzzing of scene and animation files with Hypothesis.

    python tests/fuzz/fuzz_files.py --examples 5000                 # about 4 minutes on 2 cores
    python tests/fuzz/fuzz_files.py --examples 2000 --kind animation --seed 7 --save /tmp/found
    python tests/fuzz/fuzz_files.py --examples 200 --cli            # also every input through the CLI

Each example is a random document built from the scene schema / the animation keys, a mutant of a
shipped file (animations/*.toml, animations/paper/*.toml: wrong types, extreme numbers, deep nesting,
enormous arrays, unicode keys, keys out of order or repeated, tracks on missing keys, ...) or such a
document damaged as text. The oracle (tests/fuzz/filefuzz.py) loads it: success or a ClboxError naming
the file, at a line and column or a frame; nothing else, nothing written. On a failure Hypothesis
shrinks the input; the script prints it and, with --save DIR, writes it to DIR/<kind>-found-<sha1>.toml.
Once the bug is fixed, keep that file in tests/fuzz/corpus_files/ (tests/test_fuzz_files.py replays
it). Exit status: 0 clean, 1 a failure was found.
"""
from __future__ import annotations

import argparse
import collections
import hashlib
import shutil
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
for p in (str(HERE.parents[1]), str(HERE.parent)):
    if p not in sys.path:
        sys.path.insert(0, p)

import hypothesis  # noqa: E402
from fuzz import filefuzz  # noqa: E402
from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--examples", type=int, default=2000, help="number of inputs to try")
    ap.add_argument("--seed", type=int, default=None, help="derandomise with this seed (default: random)")
    ap.add_argument("--kind", choices=["scene", "animation"], default=None, help="only this kind of file")
    ap.add_argument("--cli", action="store_true", help="also run every input through the CLI (scenes: those the loader rejects)")
    ap.add_argument("--save", type=Path, default=None, help="folder to write a failing input to")
    ap.add_argument("--no-shrink", action="store_true", help="report the first failure as found")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="clbox-fuzz-files-"))
    outcomes: collections.Counter = collections.Counter()
    last: dict[str, filefuzz.Case] = {}
    t0 = time.time()

    phases = [Phase.generate] if args.no_shrink else [Phase.generate, Phase.shrink]

    @settings(max_examples=args.examples, deadline=None, database=None, phases=phases,
              suppress_health_check=list(HealthCheck))
    @given(rng=st.randoms(use_true_random=False))
    def target(rng):
        case = filefuzz.random_case(rng, args.kind)
        last["case"] = case
        outcome = filefuzz.check(case, work / "lib")
        if args.cli and outcome != "skipped":
            filefuzz.check_cli(case, work / "cli")
        outcomes[outcome] += 1
        n = sum(outcomes.values())
        if n % 500 == 0:
            print(f"[{time.time() - t0:6.0f} s] {n} inputs: {dict(outcomes)}", file=sys.stderr, flush=True)

    if args.seed is not None:
        target = hypothesis.seed(args.seed)(target)
    try:
        target()
    except filefuzz.OracleFailure as err:  # (the work folder is kept: the failing input is in it)
        case = last["case"]
        print(f"FAILURE: {err}\ninput ({case.kind}, {case.how}): {case.data[:2000]!r}", file=sys.stderr)
        if args.save:
            args.save.mkdir(parents=True, exist_ok=True)
            prefix = "scene" if case.kind == "scene" else "anim"
            path = args.save / f"{prefix}-found-{hashlib.sha1(case.data).hexdigest()[:12]}.toml"
            path.write_bytes(case.data)
            print(f"saved to {path}", file=sys.stderr)
        return 1
    shutil.rmtree(work, ignore_errors=True)
    print(f"clean: {sum(outcomes.values())} inputs ({dict(outcomes)}) in {time.time() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
