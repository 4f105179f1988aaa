"""`clbox animate --dry-run`'s time estimate: probes spread over the job, a quarter of each frame at
full resolution, scaled to the job; it writes nothing. (Its accuracy is measured by hand against real
renders, see docs/performance.md; timing is never asserted in tests.)"""
from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner

from clbox.anim.animation import load_animation
from clbox.cli import cli
from clbox.jobs.estimate import _probe_cells, _probe_indices, estimate_job

ROOT = Path(__file__).resolve().parents[1]
CUBE = ROOT / "animations" / "cube_rotation.toml"


def test_probe_cells_are_a_quarter_on_the_diagonal():
    cells = _probe_cells(321, 183)
    assert len(cells) == 4 and len({x for x, _, _, _ in cells}) == 4 and len({y for _, y, _, _ in cells}) == 4
    assert abs(sum(w * h for _, _, w, h in cells) - 321 * 183 / 4) < 321 + 183
    assert _probe_cells(2, 2) and all(w > 0 and h > 0 for *_, w, h in _probe_cells(2, 2))
    assert _probe_cells(1, 1) == [(0, 0, 1, 1)]


def test_probe_frames_spread_over_the_job():
    assert _probe_indices(list(range(48)), 3) == [0, 24, 47]
    assert _probe_indices([5, 9], 3) == [5, 9]


def test_estimate_scales_to_the_job():
    anim = load_animation(CUBE)
    est = estimate_job(anim, list(range(0, 10)), {"render.width": 48, "render.height": 27, "render.aa": 2})
    assert est.frames == 10 and len(est.per_frame) == 10 and est.aa == 2
    assert est.probe_frames == [0, 4, 9] or est.probe_frames == [0, 5, 9]
    assert all(ns > 0 for ns in est.ns_per_sample)
    # per-frame time = cost per sample x pixels x aa^2 + host time, or the write if slower
    f0 = max(est.ns_per_sample[0] * 1e-9 * 48 * 27 * 4 + est.host_seconds, est.write_seconds)
    assert abs(est.per_frame[0] - f0) < 1e-9
    assert abs(est.total_seconds - est.build_seconds - sum(est.per_frame)) < 1e-9


def test_dry_run_prints_the_estimate_and_writes_nothing(tmp_path):
    out = tmp_path / "seq"
    r = CliRunner().invoke(cli, ["animate", str(CUBE), "--dry-run", "--size", "40x24", "--frames", "0-3",
                                 "-o", str(out / "f.%04d.png")])
    assert r.exit_code == 0, r.output
    assert "estimate: 4 frames of 40x24, aa 2: about" in r.output  # cube_rotation ships 2x2 (its shutter)
    assert not out.exists()
    r = CliRunner().invoke(cli, ["animate", str(CUBE), "--dry-run", "--no-estimate", "--frames", "0-3"])
    assert r.exit_code == 0 and "estimate:" not in r.output
