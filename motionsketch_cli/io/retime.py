"""``msketch retime RESULT.h5``: a result's delivered path timed after the solve (issue 32,
deliverable 1), under limits given on the command line or the ones its ``trajectory/``
kept, with :func:`controls.timing.time_path` as a problem's ``timing:`` section does.

The result file is read and checked (:func:`io.store.read_result`), its bytes opened in
memory, its ``trajectory/`` written anew (an earlier one replaced) and the whole file
written atomically to ``-o`` (default: the result itself): a failure leaves it untouched.
A system with drift runs on its physical horizon and is refused.
"""

from __future__ import annotations

import io
from pathlib import Path

import h5py
import numpy as np

from motionsketch_cli.controls.timing import Trajectory, timed
from motionsketch_cli.errors import OutputError
from motionsketch_cli.io.atomic import check_target, write_atomically
from motionsketch_cli.io.store import read_result, write_trajectory
from motionsketch_cli.spec.timing import MAX_LIMIT, MAX_SAMPLES, Timing


def limits(text: str | None, n: int, option: str) -> np.ndarray | None:
    """One positive limit per state from ``text`` (comma-separated, or one for all), or
    None where not given."""
    if text is None:
        return None
    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        raise OutputError(f"expected numbers separated by commas, got `{text[:80]}`",
                          field=option) from None
    if len(values) == 1:
        values *= n
    out = np.array(values)
    if len(out) != n or not (np.isfinite(out) & (out > 0) & (out <= MAX_LIMIT)).all():
        raise OutputError(f"expected {n} positive limits (one per state), or one for all",
                          field=option)
    return out


def retime(result_file: Path, output: Path | None, velocity: str | None,
           acceleration: str | None, samples: int, jerk: str | None = None
           ) -> tuple[Path, Trajectory]:
    """Time ``result_file``'s delivered path and write the result with it to ``output``."""
    output = result_file if output is None else output
    # before any work: never a link, a pipe, a folder (nor another input than the result)
    check_target(output, avoid=[] if output == result_file else [(result_file,
                                                                  "the result file")],
                 hint="give another file with `-o`")
    if not 1 <= samples <= MAX_SAMPLES:
        raise OutputError(f"expected 1 to {MAX_SAMPLES} samples an interval", field="--samples")
    result = read_result(result_file)
    if result.solver.get("drift"):
        raise OutputError("a system with drift runs on its physical horizon already; retime "
                          "times kinematic plans only")
    n, kept = len(result.state), result.trajectory or {}
    given = {"velocity": limits(velocity, n, "--velocity"),
             "acceleration": limits(acceleration, n, "--acceleration")}
    for key, value in given.items():
        if value is None:
            if f"{key}_limit" not in kept:
                raise OutputError(f"give --{key}: the result holds no trajectory/ whose "
                                  "limits could be kept", field=f"--{key}")
            given[key] = np.asarray(kept[f"{key}_limit"], dtype=float)
    jerks = limits(jerk, n, "--jerk")
    if jerks is None and "jerk_limit" in kept:  # kept, as the others
        jerks = np.asarray(kept["jerk_limit"], dtype=float)
    source = "corrected" if result.corrected_x is not None else "followed"
    x = result.corrected_x if result.corrected_x is not None else result.followed
    trajectory = timed(x, Timing(given["velocity"], given["acceleration"], samples, jerks),
                       source, result.t)
    buffer = io.BytesIO(Path(result_file).read_bytes())
    with h5py.File(buffer, "r+") as f:
        if "trajectory" in f:
            del f["trajectory"]
        write_trajectory(f, trajectory)
    write_atomically(output, buffer.getvalue())
    return output, trajectory
