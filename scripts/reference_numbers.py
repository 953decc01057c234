"""The reference numbers of every shipped problem, and how far rounding moves them.

``tests/test_reference.py`` compares the current code with ``tests/data/reference_numbers.json``
(what each shipped problem gives with its own settings, "/flow", and by ``steady`` on
differences, "/steady") to the per-case, per-number tolerances of
``tests/data/reference_tolerances.json``.  The modes::

    python scripts/reference_numbers.py            # record the numbers (a deliberate change)
    python scripts/reference_numbers.py --spread   # measure the spread, derive the tolerances
    python scripts/reference_numbers.py --derive   # only derive them again (the rule changed)
    python scripts/reference_numbers.py --worker OUT.json [--perturb k|start]   # one view
    python scripts/reference_numbers.py --only panda_joints/flow panda_joints/steady
    python scripts/reference_numbers.py --spread --only panda_joints/flow panda_joints/steady

With ``--only`` (a problem added) recording and measuring touch only the cases named: their
numbers are recorded beside the others' (which stay byte-identical), and their deviations are
measured under the same views and merged into the spread file, whose other cases' deviations
stay valid (they were measured against numbers that did not change); the tolerances are then
derived again for all.

Record only to keep a deliberate change of numbers, say why in the commit, and then run
``--spread`` (~25 min on 2 cores): its deviations are measured from the recorded numbers, and
the test refuses tolerances measured against other numbers than those recorded.

Why a spread and not a platform fingerprint: the last bits of a solve are decided by the BLAS
kernel OpenBLAS picks at run time (``OPENBLAS_CORETYPE``, the processor), numpy's SIMD kernels,
the C compiler and whether it contracts ``a*b + c`` into FMAs (or the numpy path where no
compiler is found), Pinocchio's version -- most of which no fingerprint sees: on the recording
machine itself OpenBLAS's Sandybridge kernels move brockett/flow's final-state error
by 5.5e-12 relative, panda_obstacle/steady's pure one by 2.2e-5.  So ``--spread`` solves
everything again under every such variation this machine can run and under a rounding-level
change of metric.k (the case's own amplification of a perturbation of all its terms, which no
list of kernels bounds) -- the *views* of :func:`views`, written with their per-case deviations
to ``tests/data/reference_spread.json`` -- and keeps per case and number the largest deviation
from the recorded value.  The tolerance is that times :data:`SAFETY`, floored at what the
method itself guarantees (:data:`FLOORS`); the reasons are written into
``reference_tolerances.json`` beside the tolerances.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
# this tree's package (as the other scripts), not whichever one is installed: the --spread
# workers are this file run again, and they must solve with the code whose numbers are kept
sys.path.insert(0, str(ROOT))

from motionsketch_cli import load_problem, solve  # noqa: E402
from motionsketch_cli.spec.scene import SCENE_SUFFIX  # noqa: E402

DATA = ROOT / "tests" / "data"
NUMBERS = DATA / "reference_numbers.json"
TOLERANCES = DATA / "reference_tolerances.json"
SPREAD = DATA / "reference_spread.json"
#: The solves the test suite runs anyway (tests/conftest.py's `shipped` fixture).
METHODS = ("flow", "steady")
#: The number compared absolutely: the corrected (landed) final-state error is a rounding-level
#: number (1e-14 .. 1e-7), so its relative deviation says nothing.
ABSOLUTE = ("final_state_error_corrected",)

#: OpenBLAS kernels to try; one run per distinct kernel that actually takes effect here (as
#: threadpoolctl reports it: several names share a kernel, and the library picks another when
#: a name is not built in) and that this processor can execute (SkylakeX's AVX-512 kernels
#: die of SIGILL on a processor without AVX-512: not runnable, skipped).
CORETYPES = ("Prescott", "Nehalem", "Sandybridge", "Haswell", "Zen", "SkylakeX", "Cooperlake",
             "SapphireRapids", "Core2", "Penryn", "Atom", "Barcelona", "Bulldozer", "Piledriver",
             "Steamroller", "Excavator")
#: numpy's dispatched SIMD groups switched off (numpy >= 2.4 dispatches by the x86-64 levels;
#: older ones by feature names; names it does not know it ignores with a warning).
NUMPY_OFF = "X86_V3 X86_V4 AVX512F AVX512_SKX AVX2 FMA3"
#: Rounding-level perturbations of the data: metric.k by this relative amount, the start by this
#: relative amount (of max(|x|, 1), signs alternating over the state).
PERTURB_K = 1e-12
PERTURB_START = 1e-13

#: The factor between the largest deviation measured and the tolerance.  The views are ~8
#: samples a case of a heavy-tailed distribution: mostly a smooth response to rounding, now
#: and then a discrete event (an adaptive step rejected instead of accepted, a Newton
#: iteration more, the barrier's active points) that moves a number by much more.  How far a
#: new platform can land beyond the others is measured by leaving each view out in turn
#: (:func:`calibrate`, written to the data file as "calibration"): of the 2142 (case, number,
#: view) triples, the tolerance of the other views misses 14 at 1x (the car's flow, still
#: moving at its s_max), 2 at 3x, 1 at 10x (panda_obstacle/steady's max_mean_abs under
#: OpenBLAS's Nehalem kernels, 29x the others' largest: its plan touches the inflated sphere,
#: where the barrier's condition is 1e8), none at 30x -- with no margin left.  100 leaves 3.4x
#: over the worst seen, keeps every steady solve's energy within 1e-8 relative and every
#: flow's numbers within 1e-4 but the car's (tests/test_reference.py checks both).
SAFETY = 100.0
#: What each method guarantees at best, as a relative floor on a number (the corrected error:
#: absolute): a tolerance is never below it even where every view here gave the same bits.
#: The method is the one a case is solved by (a "/flow" case is the problem's own settings:
#: several problems' own method is steady).
#: - steady: Newton stops at a relative step of 1e-11 (steady.XTOL), so a platform that takes
#:   one iteration more or less lands up to 1e-11 of the curve away: 1e-10 relative (10x that)
#:   on a smooth functional of the curve (the energies, the length).  The other three are
#:   residuals -- the pure controls' miss, the admissibility residual, the mean distance of
#:   the followed path from the planned one -- small differences of O(1) values of the curve
#:   (1e-3 .. 1e-1 of them in the shipped problems), so 1e-11 of the curve is up to 1e-8 of
#:   them: 1e-8 relative.  The followed path is integrated by DOP853 at rtol 1e-10
#:   (controls.follow), inside both.
#: - flow: an adaptive BDF integration at rtol 1e-6 (the solver's default, every shipped
#:   flow's) whose step sequence shifts with rounding: two step sequences agree to about rtol.
#: - final_state_error_corrected (both methods): the landing stops at 1e-11 of the goal's scale
#:   (landing.LANDING_TOL) and the error is that of a DOP853 integration at rtol 1e-10,
#:   atol 1e-12 -- a number at rounding level; 1e-10 absolutely, its rtol.
RESIDUALS = ("final_state_error", "max_admissibility", "max_mean_abs")
FLOORS = {"steady": 1e-10, "steady residuals": 1e-8, "flow": 1e-6,
          "final_state_error_corrected": 1e-10}
#: The view measured and kept in the spread file but left out of the tolerances, and why.
UNUSED = {"start": (
    "measured, not used: the start's response does not scale with the perturbation "
    "(1e-15, 1e-13 and 1e-11 move brockett/flow's pure final-state error by the same "
    "4.6e-6 relative, unicycle_obstacle/steady's by the same 3.2e-6): a discrete switch "
    "set off by any change of the start's bits, not an amplification of rounding; and "
    "rounding never changes the start, which is parsed to the same bits everywhere and "
    "pinned exactly as the curve's first point")}
#: Measured elsewhere (not re-measurable here), kept as a check on the derived tolerances:
#: `--spread` and `--derive` warn where a tolerance would not cover one.  Relative;
#: "keys": the numbers it may be (the reviewer did not name panda_plane/steady's: the two
#: that move at 1e-8 here).
OUTSIDE = {
    "note": ("Measured on an Intel Xeon with AVX-512 (numpy's AVX-512 kernels, OpenBLAS's "
             "SkylakeX kernels, not runnable here), the same wheels: the reviewer's "
             "panda_plane/steady (2.1e-8 relative, the number not named), and the first "
             "recording's largest deviations (steady 6e-10, flows 8e-7, corrected errors "
             "2.3e-8 absolutely, all but: car_parking/flow's max_admissibility 1.1e-2, "
             "panda_obstacle/steady's final_state_error 3.1e-4)."),
    "checks": [
        {"case": "panda_plane/steady", "keys": ["final_state_error", "max_mean_abs"],
         "relative": 2.1e-8},
        {"case": "car_parking/flow", "keys": ["max_admissibility"], "relative": 1.1e-2},
        {"case": "panda_obstacle/steady", "keys": ["final_state_error"], "relative": 3.1e-4},
    ],
}


def numbers(solution) -> dict:
    pure, corrected = solution.controls.errors, solution.corrected.errors
    return {
        "status": str(solution.status),
        "final_state_error": pure.final_state_error,
        "final_state_error_corrected": corrected.final_state_error,
        "energy": pure.energy,
        "energy_corrected": corrected.energy,
        "max_admissibility": pure.max_admissibility,
        "length": pure.length,
        "max_mean_abs": float(pure.mean_abs.max()),
    }


def numbers_digest(reference: dict) -> str:
    """The SHA-256 of the recorded numbers as canonical JSON (not of the file's bytes: a
    checkout's line endings do not matter)."""
    text = json.dumps(reference, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def cases() -> list[tuple[str, Path, str]]:
    """(case, problem file, method) of every shipped problem and method, in order."""
    return [(f"{path.stem}/{method}", path, method)
            for path in sorted((ROOT / "problems").glob("*.yaml"))
            if not path.name.endswith(SCENE_SUFFIX) for method in METHODS]


def options_of(method: str) -> dict:
    # the recorded steady numbers are those of second-order differences on the points
    return {} if method == "flow" else {"method": method, "discretisation": "differences"}


def solve_case(path: Path, method: str, perturb: str | None = None):
    problem, options = load_problem(path), options_of(method)
    if perturb == "k":
        options["k"] = problem.k * (1 + PERTURB_K)
    elif perturb == "start":
        x = np.asarray(problem.start, float)
        signs = np.where(np.arange(x.size) % 2 == 0, 1.0, -1.0)
        problem = dataclasses.replace(
            problem, start=x + PERTURB_START * np.maximum(np.abs(x), 1.0) * signs)
    elif perturb is not None:
        raise ValueError(f"unknown perturbation {perturb!r}")
    return solve(problem, **options)


def compiler_version() -> str | None:
    """The C compiler of the native terms (None where they are off or no compiler is found)."""
    from motionsketch_cli.native.lib import compiler_version as version
    from motionsketch_cli.spec.settings import native_options

    return version(native_options().enabled)


def platform_fingerprint() -> dict:
    """Where a run was made: Python, numpy, scipy, the processor, numpy's SIMD features in use,
    OpenBLAS's kernels (threadpoolctl), the C compiler.  A description only: it does not decide
    how the numbers are compared (it cannot see all that rounds them: Pinocchio's version, the
    C compiler's flags, ...)."""
    import scipy

    features = getattr(getattr(np, "_core", None), "_multiarray_umath", None)
    features = getattr(features, "__cpu_features__", {})
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f
                        if line.startswith("model name")), cpu)
    except OSError:
        pass
    try:
        from threadpoolctl import threadpool_info

        blas = sorted({f"{i.get('internal_api')} {i.get('version')} "
                       f"{i.get('architecture')}" for i in threadpool_info()
                       if i.get("user_api") == "blas"})
    except Exception:  # noqa: BLE001 - a description only
        blas = []
    return {"python": ".".join(map(str, sys.version_info[:2])), "numpy": np.__version__,
            "scipy": scipy.__version__, "machine": platform.machine(), "cpu": cpu,
            "simd": sorted(name for name, present in features.items() if present),
            "blas": blas, "native": compiler_version()}


# -- recording ----------------------------------------------------------------------------

def record(only: list[str] | None = None) -> None:
    """Record every case's numbers, or with ``only`` those cases' beside the others'."""
    out = json.loads(NUMBERS.read_text()) if only else {}
    _check_only(only)
    for case, path, method in cases():
        if only and case not in only:
            continue
        out[case] = numbers(solve_case(path, method))
        print(case, out[case]["status"], flush=True)
    NUMBERS.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"wrote {NUMBERS}; now run --spread to measure its tolerances again")


def _check_only(only: list[str] | None) -> None:
    unknown = sorted(set(only or ()) - {case for case, _, _ in cases()})
    if unknown:
        raise SystemExit(f"no such case: {', '.join(unknown)} (cases are PROBLEM/flow, "
                         "PROBLEM/steady)")


def worker(out: Path, perturb: str | None, only: list[str] | None) -> None:
    """One set of numbers under this process's environment (a view of --spread)."""
    got, seconds = {}, {}
    for case, path, method in cases():
        if only and case not in only:
            continue
        start = time.perf_counter()
        got[case] = numbers(solve_case(path, method, perturb))
        seconds[case] = round(time.perf_counter() - start, 3)
        print(case, got[case]["status"], seconds[case], flush=True)
    out.write_text(json.dumps({"platform": platform_fingerprint(), "numbers": got,
                               "seconds": seconds}, indent=1) + "\n")


# -- measuring the spread ---------------------------------------------------------------

#: What the views set, cleared from the environment first (and MSKETCH_BLAS_THREADS: a solve
#: runs BLAS on one thread by default, threads.py, as the test's solves do).
VIEW_ENVIRONMENT = ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES", "MSKETCH_NATIVE", "CC",
                    "MSKETCH_BLAS_THREADS", "MSKETCH_CACHE_DIR")


def _clean_environment() -> dict:
    return {k: v for k, v in os.environ.items() if k not in VIEW_ENVIRONMENT}


def _probe(env: dict) -> dict | None:
    """What a Python process started with ``env`` runs on, or None where it cannot run."""
    code = ("import json, numpy, scipy.linalg; from threadpoolctl import threadpool_info; "
            "a = numpy.random.default_rng(1).random((64, 64)); scipy.linalg.lu_factor(a @ a); "
            "f = getattr(numpy._core._multiarray_umath, '__cpu_features__', {}); "
            "print(json.dumps({'blas': sorted({i.get('architecture') or '?' "
            "for i in threadpool_info() if i.get('user_api') == 'blas'}), "
            "'simd': sorted(k for k, v in f.items() if v)}))")
    run = subprocess.run([sys.executable, "-c", code], env={**_clean_environment(), **env},
                         capture_output=True, text=True, timeout=120)
    return json.loads(run.stdout.strip().splitlines()[-1]) if run.returncode == 0 else None


def _fma_compiler(folder: Path) -> str | None:
    """A wrapper of the C compiler that contracts a*b + c into FMAs (what gcc does by default
    on aarch64 or with -march=native): another compiler's rounding of the native terms."""
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None or platform.machine() not in ("x86_64", "AMD64"):
        return None
    if "fma" not in Path("/proc/cpuinfo").read_text(errors="replace").split():
        return None
    wrapper = folder / "cc-fma"
    wrapper.write_text(f'#!/bin/sh\nexec {cc} -mfma -ffp-contract=fast "$@"\n')
    wrapper.chmod(0o755)
    return str(wrapper)


def views(folder: Path) -> tuple[list[dict], list[dict]]:
    """The runs of --spread: (name, environment, perturbation, why) of each, and the kernels
    tried and not run (with why not)."""
    base = _probe({})
    runs = [{"name": "as recorded", "env": {}, "perturb": None,
             "why": "this machine as it is (the recording's own bits where it is the same)"}]
    skipped, seen = [], {tuple(base["blas"])}
    for core in CORETYPES:
        env = {"OPENBLAS_CORETYPE": core}
        got = _probe(env)
        if got is None:
            skipped.append({"OPENBLAS_CORETYPE": core, "why": "dies here (no such instructions)"})
        elif tuple(got["blas"]) in seen:
            skipped.append({"OPENBLAS_CORETYPE": core,
                            "why": f"the kernel of another run ({', '.join(got['blas'])})"})
        else:
            seen.add(tuple(got["blas"]))
            runs.append({"name": f"OpenBLAS {core}", "env": env, "perturb": None,
                         "why": f"OpenBLAS's {', '.join(got['blas'])} kernels"})
    env = {"NPY_DISABLE_CPU_FEATURES": NUMPY_OFF}
    got = _probe(env)
    if got is not None and got["simd"] != base["simd"]:
        off = sorted(set(base["simd"]) - set(got["simd"]))
        runs.append({"name": "numpy baseline SIMD", "env": env, "perturb": None,
                     "why": f"numpy's kernels without {', '.join(off)}"})
    runs.append({"name": "numpy path", "env": {"MSKETCH_NATIVE": "0"}, "perturb": None,
                 "why": "no native terms (a machine without a C compiler)"})
    cc = _fma_compiler(folder)
    if cc is not None:
        runs.append({"name": "native with FMA", "env": {"CC": cc}, "perturb": None,
                     "why": "the native terms compiled with -mfma -ffp-contract=fast"})
    oldest = next((r["env"] for r in runs if "OPENBLAS_CORETYPE" in r["env"]), {})
    runs.append({"name": "all at once", "perturb": None,
                 "env": {**oldest, "NPY_DISABLE_CPU_FEATURES": NUMPY_OFF, "MSKETCH_NATIVE": "0"},
                 "why": "the first other kernel, numpy's baseline SIMD and the numpy path"})
    runs.append({"name": f"k x (1 + {PERTURB_K:g})", "env": {}, "perturb": "k",
                 "why": "the problem's response to a rounding-level change of metric.k"})
    runs.append({"name": f"start + {PERTURB_START:g}", "env": {}, "perturb": "start",
                 "why": "the problem's response to a rounding-level change of the start"})
    return runs, skipped


def _deviations(reference: dict, got: dict) -> dict:
    """|got - recorded| per case and number (statuses: whether they are equal)."""
    out = {}
    for case, want in reference.items():
        if case in got:
            out[case] = {key: (got[case][key] == value if key == "status"
                               else abs(got[case][key] - value)) for key, value in want.items()}
    return out


def measure(jobs: int, only: list[str] | None = None) -> None:
    """Solve everything (or the cases ``only``) under every view (``jobs`` at a time) and
    write SPREAD (with ``only``: those cases' deviations merged into it)."""
    _check_only(only)
    reference = json.loads(NUMBERS.read_text())
    folder = Path(tempfile.mkdtemp(prefix="reference-spread-"))
    runs, skipped = views(folder)
    if only:
        before = json.loads(SPREAD.read_text())
        if [v["name"] for v in before["views"]] != [r["name"] for r in runs]:
            raise SystemExit("this machine's views differ from the spread file's "
                             f"({[v['name'] for v in before['views']]}): measure all cases")
    print(f"{len(runs)} runs ({jobs} at a time) in {folder}:", flush=True)
    for run in runs:
        print(f"  {run['name']}: {run['why']}  {run['env']}", flush=True)
    # a private compile cache, filled by the first run alone (the others then share it)
    cache = {"MSKETCH_CACHE_DIR": str(folder / "cache")}
    queue, running, done = list(enumerate(runs)), [], []
    while queue or running:
        while queue and len(running) < (jobs if done else 1):
            i, run = queue.pop(0)
            out = folder / f"view{i}.json"
            cmd = [sys.executable, __file__, "--worker", str(out)]
            if only:
                cmd += ["--only", *only]
            if run["perturb"]:
                cmd += ["--perturb", run["perturb"]]
            env = {**_clean_environment(), **cache, **run["env"]}
            log = open(folder / f"view{i}.log", "w")  # noqa: SIM115
            running.append((i, run, out, subprocess.Popen(cmd, env=env, stdout=log,
                                                          stderr=subprocess.STDOUT), log))
        time.sleep(1)
        for item in list(running):
            i, run, out, proc, log = item
            if proc.poll() is None:
                continue
            running.remove(item)
            log.close()
            if proc.returncode != 0:
                raise SystemExit(f"{run['name']} failed: see {folder / f'view{i}.log'}")
            result = json.loads(out.read_text())
            done.append((i, {**run, "used": run["perturb"] not in UNUSED,
                             **({"why_not_used": UNUSED[run["perturb"]]}
                                if run["perturb"] in UNUSED else {}),
                             "seconds": round(sum(result["seconds"].values()), 1),
                             "blas": result["platform"]["blas"],
                             "native": result["platform"]["native"],
                             "simd": result["platform"]["simd"],
                             "deviations": _deviations(reference, result["numbers"])}))
            print(f"done: {run['name']} ({done[-1][1]['seconds']} s)", flush=True)
    if only:  # the new cases' deviations beside the others', which stay as measured
        for (_, view), kept in zip(sorted(done, key=lambda d: d[0]), before["views"],
                                   strict=True):
            view["deviations"] = {**kept["deviations"], **view["deviations"]}
            view["seconds"] = kept["seconds"]
            # the kernels that round: OpenBLAS's and the C compiler (numpy's SIMD features
            # may list more here, VAES and the like, that no float kernel uses)
            for key in ("blas", "native"):
                if view[key] != kept[key]:
                    raise SystemExit(f"{view['name']}: {key} {view[key]} differs from the "
                                     f"spread file's {kept[key]}: measure all cases")
            if view["simd"] != kept["simd"]:
                print(f"note: {view['name']}: numpy's SIMD features here add "
                      f"{sorted(set(view['simd']) - set(kept['simd']))} and lack "
                      f"{sorted(set(kept['simd']) - set(view['simd']))}", flush=True)
            view["simd"] = kept["simd"]
        skipped, measured_on = before["not_run"], before["measured_on"]
    else:
        measured_on = platform_fingerprint()
    doc = {
        "about": ("Every shipped case solved again under each view (by `python "
                  "scripts/reference_numbers.py --spread`): per case and number the absolute "
                  "deviation from reference_numbers.json (statuses: whether equal). "
                  "reference_tolerances.json is derived from this file (--derive)."),
        "numbers_sha256": numbers_digest(reference),
        "measured_on": measured_on,
        "not_run": skipped,
        "views": [m for _, m in sorted(done, key=lambda d: d[0])],
    }
    SPREAD.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {SPREAD}")


def solved_by() -> dict:
    """The method each case is solved by (a "/flow" case: the problem's own settings)."""
    return {case: (method if method == "steady" else load_problem(path).solver.method)
            for case, path, method in cases()}


def _floor(method: str, key: str, value: float) -> float:
    if key in ABSOLUTE:
        return FLOORS[key]
    if method == "steady" and key in RESIDUALS:
        return FLOORS["steady residuals"] * abs(value)
    return FLOORS[method] * abs(value)


def _tolerance(spread: float, floor: float, safety: float) -> float:
    return max(safety * spread, floor)


def calibrate(reference: dict, used: list[dict], methods: dict,
              factors=(1, 3, 10, 30, 100, 300)) -> dict:
    """Leave each view out in turn: for each factor, the (case, number, view) triples whose
    deviation the tolerance derived from the other views would not have covered."""
    out = {}
    for factor in factors:
        misses = []
        for case, want in reference.items():
            for key, value in want.items():
                if key == "status":
                    continue
                devs = [(m["deviations"][case][key], m["name"]) for m in used]
                for i, (dev, name) in enumerate(devs):
                    others = max((d for j, (d, _) in enumerate(devs) if j != i), default=0.0)
                    tol = _tolerance(others, _floor(methods[case], key, value), factor)
                    if dev > tol:
                        misses.append(f"{case} {key} {name}: {dev:.3g} > {tol:.3g}")
        out[f"{factor:g}"] = {"missed": len(misses), "of": sum(
            len(want) - 1 for want in reference.values()) * len(used), "which": misses[:20]}
    return out


def _up(x: float) -> float:
    """x rounded up to 3 significant digits (a readable tolerance never below the rule's)."""
    if x == 0:
        return 0.0
    text = f"{x:.2e}"
    rounded = float(text)
    return rounded if rounded >= x else float(f"{float(text[:4]) + 0.01:.2f}e{text[5:]}")


def derive() -> None:
    """reference_tolerances.json from reference_spread.json and the rule above."""
    reference = json.loads(NUMBERS.read_text())
    measured = json.loads(SPREAD.read_text())
    if measured["numbers_sha256"] != numbers_digest(reference):
        raise SystemExit(f"{SPREAD.name} was measured against other numbers: run --spread")
    used = [m for m in measured["views"] if m["used"]]
    methods = solved_by()
    table, warnings = {}, []
    for case, want in sorted(reference.items()):
        method = methods[case]
        row = {"solved_by": method}
        for key, value in sorted(want.items()):
            if key == "status":
                changed = [m["name"] for m in measured["views"]
                           if not m["deviations"][case][key]]
                row[key] = {"compare": "exactly", "changed_in": changed}
                if changed:
                    warnings.append(f"{case}: the status changed in {', '.join(changed)}")
                continue
            spread, where = max((m["deviations"][case][key], m["name"]) for m in used)
            floor = _floor(method, key, value)
            tol = _up(_tolerance(spread, floor, SAFETY))
            entry = {"tolerance": tol, "spread": spread, "spread_by": where if spread else None,
                     "decided_by": "spread" if SAFETY * spread > floor else "floor"}
            if key not in ABSOLUTE and value:
                entry.update(tolerance_rel=float(f"{tol / abs(value):.3g}"),
                             spread_rel=float(f"{spread / abs(value):.3g}"))
            row[key] = entry
        table[case] = row
    for check in OUTSIDE["checks"]:
        for key in check["keys"]:
            tol = table[check["case"]][key].get("tolerance_rel", 0.0)
            if tol <= check["relative"]:
                warnings.append(f"{check['case']} {key}: tolerance {tol:.3g} relative does not "
                                f"cover the {check['relative']:.3g} measured elsewhere")
    calibration = calibrate(reference, used, methods)
    if calibration[f"{SAFETY:g}"]["missed"]:
        warnings.append(f"leaving one view out, {SAFETY:g}x misses "
                        f"{calibration[f'{SAFETY:g}']['missed']}: see calibration")
    doc = {
        "about": (
            "Tolerances of tests/test_reference.py, one per case and number, derived by "
            "`python scripts/reference_numbers.py --spread` (or --derive) from the deviations "
            "of reference_spread.json. 'spread': the largest absolute deviation from the "
            "recorded number over the views used ('spread_by': which view); 'tolerance' = "
            "max(safety x spread, floor), absolute, rounded up to 3 digits; the '_rel' "
            "figures are the same over |recorded value|. final_state_error_corrected is a "
            "rounding-level number, compared absolutely. Statuses compare exactly. "
            "numbers_sha256: of reference_numbers.json as canonical JSON (the test refuses "
            "tolerances measured against other numbers)."),
        "rule": {
            "tolerance": "max(safety x spread, floor)",
            "safety": SAFETY,
            "why_safety": (
                "leaving each view out in turn ('calibration'), the tolerance the other views "
                "give misses the left-out view's deviation at 1x, 3x and 10x (barrier- and "
                "step-sequence-driven numbers jump by more than rounding; the worst, "
                "panda_obstacle/steady's max_mean_abs, by 29x) and at 30x no longer: 100x "
                "leaves 3.4x over the worst seen"),
            "floors": FLOORS,
            "floors_are": {"steady": "relative: energy, energy_corrected, length",
                           "steady residuals": "relative: " + ", ".join(RESIDUALS),
                           "flow": "relative", "final_state_error_corrected": "absolute"},
            "why_floors": {
                "steady": ("Newton stops at a relative step of 1e-11 (steady.XTOL), the "
                           "followed path is DOP853 at rtol 1e-10: a platform taking one "
                           "iteration more or less moves the curve by up to ~1e-11; 10x that "
                           "on a smooth functional of it"),
                "steady residuals": (
                    "the same 1e-11 of the curve on a residual, a small difference of O(1) "
                    "values of the curve (1e-3 .. 1e-1 of them here): up to 1e-8 of it"),
                "flow": ("adaptive BDF at rtol 1e-6 whose step sequence shifts with "
                         "rounding: two step sequences agree to about rtol"),
                "final_state_error_corrected": (
                    "a landed error at rounding level (landing to 1e-11 of the goal's scale, "
                    "DOP853 at rtol 1e-10): 1e-10 absolutely"),
            },
            "views_used": [m["name"] for m in used],
            "views_not_used": {m["name"]: m.get("why_not_used") for m in measured["views"]
                               if not m["used"]},
        },
        "numbers_sha256": measured["numbers_sha256"],
        "measured_on": measured["measured_on"],
        "calibration": calibration,
        "outside": OUTSIDE,
        "warnings": warnings,
        "cases": table,
    }
    TOLERANCES.write_text(json.dumps(doc, indent=1) + "\n")
    for line in warnings:
        print("warning:", line)
    print(f"wrote {TOLERANCES}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--spread", action="store_true",
                      help="measure the spread (reference_spread.json), then --derive")
    mode.add_argument("--derive", action="store_true",
                      help="derive reference_tolerances.json from reference_spread.json")
    mode.add_argument("--worker", type=Path, help="write one run's numbers here")
    parser.add_argument("--jobs", type=int, default=2, help="runs at a time (--spread)")
    parser.add_argument("--perturb", choices=("k", "start"), help="(--worker) perturb the data")
    parser.add_argument("--only", nargs="*",
                        help="only these cases (PROBLEM/flow, PROBLEM/steady): a problem added")
    args = parser.parse_args(argv)
    if args.worker:
        worker(args.worker, args.perturb, args.only)
    elif args.spread:
        measure(args.jobs, args.only)
        derive()
    elif args.derive:
        derive()
    else:
        record(args.only)


if __name__ == "__main__":
    main()
