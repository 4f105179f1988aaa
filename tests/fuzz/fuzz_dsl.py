#!/usr/bin/env python
"""Long-budget fuzzing of the shape language with Hypothesis (grammar-aware, then mutated).

    python tests/fuzz/fuzz_dsl.py --examples 100000            # the full run (hours with the device)
    python tests/fuzz/fuzz_dsl.py --examples 20000 --no-device # parser/resolver/binder only (minutes)
    python tests/fuzz/fuzz_dsl.py --examples 2000 --seed 7 --save tests/fuzz/corpus

Each example is a well-formed expression generated from the shape registry (every shape, combinator
and transform, valid and out-of-range values, lets, $params, units, comments, odd whitespace), that
same expression damaged by deleting / duplicating / swapping / inserting tokens, or raw noise. The
oracle (tests/fuzz/dslfuzz.py) runs it in 2D, 3D and 4D: only DslError with a span inside the text;
accepted expressions bind, round-trip through their canonical text and (unless --no-device) build on
PoCL and give finite radii > 0 in every direction, float and double.

Inputs that hit a bug already reported (dslfuzz.KnownBug, the signatures in dslfuzz._failure; none
at present) are counted and listed at the end; --stop-on-known treats them as failures. On a
failure Hypothesis shrinks the input; the script prints it and, with --save DIR, writes it to
DIR/found-<sha1>.txt. Once the bug is fixed, keep that file in tests/fuzz/corpus/: the pytest replay
(tests/test_reliability_dsl.py) runs every corpus file on every test run. Exit status: 0 clean, 1 a
failure was found.
"""
from __future__ import annotations

import argparse
import hashlib
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
for p in (str(ROOT), str(HERE.parent)):
    if p not in sys.path:
        sys.path.insert(0, p)

import hypothesis  # noqa: E402
from fuzz import dslfuzz  # noqa: E402
from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--examples", type=int, default=10_000, help="number of inputs to try")
    ap.add_argument("--seed", type=int, default=None, help="derandomise with this seed (default: random)")
    ap.add_argument("--no-device", action="store_true", help="skip the OpenCL build and radius checks")
    ap.add_argument("--dims", default="2,3,4", help="dimensions to check each input in")
    ap.add_argument("--save", type=Path, default=None, help="folder to write a failing input to")
    ap.add_argument("--no-shrink", action="store_true", help="report the first failure as found")
    ap.add_argument("--stop-on-known", action="store_true",
                    help="also stop on bugs already reported (default: count them and go on)")
    args = ap.parse_args(argv)
    dims = tuple(int(d) for d in args.dims.split(","))
    stats = dslfuzz.Stats()
    last: dict[str, str] = {}
    known: dict[str, str] = {}  # known-bug signature -> first input that hit it
    t0 = time.time()

    phases = [Phase.generate] if args.no_shrink else [Phase.generate, Phase.shrink]
    kw = dict(max_examples=args.examples, deadline=None, database=None, phases=phases,
              suppress_health_check=list(HealthCheck))

    @settings(**kw)
    @given(rng=st.randoms(use_true_random=False))
    def target(rng):
        text = dslfuzz.random_input(rng)
        last["text"] = text
        try:
            dslfuzz.check(text, dims, device=not args.no_device, stats=stats)
        except dslfuzz.KnownBug as err:
            if args.stop_on_known:
                raise
            known.setdefault(str(err).split("]")[0] + "]", text)
        if stats.inputs % 5000 == 0:
            print(f"[{time.time() - t0:7.0f} s] {stats.line()}", file=sys.stderr, flush=True)

    if args.seed is not None:
        target = hypothesis.seed(args.seed)(target)
    try:
        target()
    except dslfuzz.OracleFailure as err:
        text = last.get("text", "")
        print(f"FAILURE after {stats.inputs} inputs: {err}", file=sys.stderr)
        print(f"input: {text!r}", file=sys.stderr)
        if args.save:
            args.save.mkdir(parents=True, exist_ok=True)
            path = args.save / f"found-{hashlib.sha1(text.encode('utf-8', 'surrogatepass')).hexdigest()[:12]}.txt"
            path.write_bytes(text.encode("utf-8", "surrogatepass"))
            print(f"saved to {path}", file=sys.stderr)
        return 1
    print(f"clean: {stats.line()} in {time.time() - t0:.0f} s", file=sys.stderr)
    for sig, text in known.items():
        print(f"  known bug {sig}: first hit by {text[:120]!r}", file=sys.stderr)
    common = sorted(stats.messages.items(), key=lambda kv: -kv[1])[:12]
    for msg, n in common:
        print(f"  {n:7d}  {msg}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
