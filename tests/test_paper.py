"""``rayduff paper --quick`` end to end against a live server: every figure's PNG and the index."""

from __future__ import annotations

import argparse
import re
import time

from rayduff.commands import paper as paper_command
from rayduff.paper import PANELS

from test_plots import check_png


def test_paper_quick(live_server, tmp_path, capsys):
    p = argparse.ArgumentParser()
    paper_command.register(p.add_subparsers())
    args = p.parse_args(["paper", "--out", str(tmp_path), "--quick", "--url", live_server])
    t0 = time.monotonic()
    code = args.func(args)
    elapsed = time.monotonic() - t0
    out, err = capsys.readouterr()
    assert code == 0, err
    print(f"rayduff paper --quick: {elapsed:.0f} s")
    index = (tmp_path / "index.md").read_text()
    figures = {p.figure for p in PANELS}
    assert figures == set(range(1, 16))
    for f in figures:
        assert f"### Figure {f}\n" in index
    for panel in PANELS:
        png = tmp_path / f"{panel.key}.png"
        check_png(png.read_bytes())
        assert f"]({panel.key}.png)" in index
    for heading in ("the paper says", "we chose", "we find", "## Where we disagree with the paper"):
        assert heading in index
    assert len(re.findall(r"\| job \| `[^`]+`", index)) == len(PANELS)
    # every amplitude panel has its true orbits (a continuation job) drawn over it and compared in its findings
    amplitude = [p for p in PANELS if p.kind == "amplitude"]
    assert len(re.findall(r"; true orbits: `[0-9a-f]{32}` \(continuation\)", index)) == len(amplitude) == 16
    assert index.count("True orbit vs harmonic balance") >= len(amplitude)
    # Fig. 15's erosion profile: drawn (its PNG checked above) and its integrity factors in the findings
    erosion = index[index.index("fig15e.png"):]
    assert "integrity factor (largest safe disc)" in erosion.split("### ")[0], erosion[:2000]
    assert (tmp_path / "jobs.json").exists()
