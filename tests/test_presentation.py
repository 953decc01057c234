"""What a person reads (issue 32, deliverable 4): ``msketch plot`` draws the delivered path
of the landed controls beside the GHF controls' own (labelled, a solve that landed is not
drawn as a failure), and the report's tables fit 80 columns with every digit: many states are
listed one per row."""

from __future__ import annotations

import numpy as np
import pytest

from motionsketch_cli import problem_from_text, solve
from motionsketch_cli.cli import plot as plotting
from motionsketch_cli.io.store import read_result, write_result

from .conftest import PROBLEMS
from .helpers import cli


@pytest.fixture(scope="module")
def landed(tmp_path_factory):
    path = PROBLEMS / "two_link_vertical.yaml"
    out = tmp_path_factory.mktemp("landed") / "two_link_vertical.h5"
    write_result(out, solve(problem_from_text(path.read_text(), str(path))))
    return out


def test_the_plot_draws_the_landed_path_beside_the_pure_one(landed, tmp_path, monkeypatch):
    result = read_result(landed)
    assert result.corrected_x is not None
    drawn = {}

    def keep(fig, output):
        for ax in fig.axes:
            for line in ax.get_lines():
                drawn.setdefault(line.get_label(), []).append(np.asarray(line.get_xydata()))
        return output

    monkeypatch.setattr(plotting, "_save", keep)
    plotting.plot_result(result, tmp_path / "f.png")
    landed_lines = drawn["followed, landed controls (delivered)"]
    assert "followed, GHF controls" in drawn
    i, j = 0, 1  # the first panel's pair: its drawn points are corrected/x's
    assert np.array_equal(landed_lines[0], result.corrected_x[:, [i, j]])
    # the landed path ends at the goal, the pure one may not: both are there to compare
    assert np.abs(result.corrected_x[-1] - result.planned[-1]).max() < 1e-6


@pytest.mark.parametrize("which", ["two_link_vertical", "panda_plane"])
def test_the_report_fits_80_columns_with_every_digit(which, landed, tmp_path, capsys):
    if which == "panda_plane":  # seven states: one row each
        pytest.importorskip("pinocchio")
        path = PROBLEMS / "panda_plane.yaml"
        landed = tmp_path / "p.h5"
        write_result(landed, solve(problem_from_text(path.read_text(), str(path))))
    code, out, _ = cli(capsys, "report", landed)
    assert code == 0
    result = read_result(landed)
    table = out.split("(the seed's Table II)")[1].split("GHF controls  corrected")[0]
    assert all(len(line) <= 80 for line in table.splitlines())
    assert "…" not in table
    for name, value in zip(result.state, result.mean_abs, strict=True):
        assert name in table and f"{value:.2e}" in table
