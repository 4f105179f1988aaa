#!/usr/bin/env python
"""Coverage-guided fuzzing of scene and animation files with atheris (libFuzzer for Python).

    mkdir -p /tmp/clbox-files-corpus /tmp/clbox-files-crashes
    python tests/fuzz/atheris_files.py -atheris_runs=20000 /tmp/clbox-files-corpus tests/fuzz/corpus_files
    python tests/fuzz/atheris_files.py -max_total_time=600 -max_len=4096 -timeout=30 \
        -artifact_prefix=/tmp/clbox-files-crashes/ /tmp/clbox-files-corpus tests/fuzz/corpus_files animations animations/paper

Arguments are libFuzzer's (corpus folders, the first receives new interesting inputs; -runs,
-max_total_time, -max_len, ...). An input starting with byte 0 or 1 seeds the generator of
tests/fuzz/filefuzz.py with the rest (a random scene / animation document, or a mutant of a shipped
file); any other input is the file itself, raw (invalid UTF-8 too), loaded both as a scene and as an
animation, so the files of corpus_files/ seed it as they are. The oracle is filefuzz.check: success
or a ClboxError naming the file, nothing else, nothing written. A violation raises OracleFailure;
libFuzzer prints the traceback and writes the input to crash-<sha1> (in the oracle's work folder, the
current directory while it runs, unless -artifact_prefix says where): once fixed, keep it in
tests/fuzz/corpus_files/ as scene-<what>.toml or anim-<what>.toml. CLBOX_FUZZ_WORK names the work folder.
"""
from __future__ import annotations

import os
import random
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
for p in (str(HERE.parents[1]), str(HERE.parent)):
    if p not in sys.path:
        sys.path.insert(0, p)

# Imported before instrumenting, so that only clbox is instrumented (numpy and fileseq: seconds of
# start-up; tomllib, instrumented, takes seconds over a 10^5-element array: a libFuzzer timeout).
import tomllib  # noqa: E402,F401

import atheris  # noqa: E402
import fileseq  # noqa: E402,F401
import numpy  # noqa: E402,F401

with atheris.instrument_imports():
    import clbox.anim.animation  # noqa: F401
    import clbox.anim.camera  # noqa: F401
    import clbox.anim.interpolate  # noqa: F401
    import clbox.scene.loader  # noqa: F401

from fuzz import filefuzz  # noqa: E402

# The oracle's work folder (libFuzzer exits without Python's clean-up: name one to reuse, or clear /tmp).
WORK = Path(os.environ.get("CLBOX_FUZZ_WORK") or tempfile.mkdtemp(prefix="clbox-atheris-files-"))


def test_one_input(data: bytes) -> None:
    if data[:1] in (b"\x00", b"\x01"):  # the bytes seed the generator: a scene / an animation
        kind = "scene" if data[0] == 0 else "animation"
        filefuzz.check(filefuzz.random_case(random.Random(data[1:]), kind), WORK)
        return
    for kind in ("scene", "animation"):  # the bytes are the file (a corpus_files/ entry is one)
        filefuzz.check(filefuzz.Case(kind, data, "raw bytes"), WORK)


def main() -> None:
    filefuzz.scene_seeds(), filefuzz.animation_seeds(), filefuzz._template()  # warm the caches
    atheris.Setup(sys.argv, test_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
