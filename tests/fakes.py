"""Fake solver back-ends: the pipeline (build -> solve -> certificate -> verify) without a
real solver.

Nothing here is registered with :mod:`sosvv.solvers` on import, so end users can never
select these back-ends; the ``fake_solvers`` fixture in ``conftest.py`` adds them to
``SOLVERS`` for the duration of one test (``monkeypatch.setitem``).

- ``test-replay``: returns the vectors recorded from a real Clarabel solve of the same
  conic program (looked up by a hash of A, b, c to 12 digits and the cones), read from
  ``tests/data/replay_*.json`` (written by ``tests/data/make_replay.py``). A program that
  was not recorded is a :class:`SolverError` naming the script to re-run.
- ``test-lie-zero``: says ``optimal`` and returns x = 0, y = 0.
- ``test-lie-low-gamma``: replays the recording, but claims a bound 60 % below the recorded
  gamma*; the margin re-solves then get the recorded margin vectors for a program whose
  gamma is fixed far too low (matched by shape, not by hash): "optimal" with a wrong bound.
- ``test-lie-flip``: replays the recording but negates every Gram block (the identity
  residual is then huge and the blocks are negative definite).
- ``test-lie-first``: negates the Gram blocks of the main (first) solve only, keeping its
  gamma*; margin re-solves get their true recorded vectors. The first solve's own
  solution is then wrong and a back-off has to make the certificate.
- ``test-interior``: answers the main program with the recorded margin solution (gamma
  fixed at the first rung, smallest Gram eigenvalue > 0) mapped back to the main program's
  variables: a first solve that is strictly inside the cone, which the checker proves as
  it stands. Margin re-solves are answered as ``test-replay`` does.

The liars answer a program that was not recorded (a margin re-solve at another gamma)
with the recorded vectors of the same shape, so bound() can try every back-off.

Every call is logged in ``FakeLog.calls`` (program kind, shape, fixed gamma, the settings
it got) so tests can see what ``bound()`` asked for. The fakes accept the settings ``tag``
and ``note`` (:data:`FAKE_SETTINGS`) and ignore them.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from sosvv.conic import ConicProgram
from sosvv.errors import SolverError
from sosvv.solvers.base import Backend, BackendResult, Status

DATA = Path(__file__).resolve().parent / "data"
REPLAY_FILE = DATA / "replay_cubic1d.json"
REGENERATE = "python3 tests/data/make_replay.py"


def _digits(v) -> bytes:
    """Numbers to 12 significant digits: the hash ignores last-bit differences."""
    return ",".join(f"{float(a):.12g}" for a in np.asarray(v, dtype=float).ravel()).encode()


def program_key(program: ConicProgram) -> str:
    """A hash of the conic data (A in CSR form, b, c to 12 digits; the cones)."""
    A = program.A.tocsr().copy()
    A.data[np.abs(A.data) < 1e-300] = 0.0
    A.eliminate_zeros()
    A.sort_indices()
    h = hashlib.sha256()
    for part in (A.indptr.astype(np.int64).tobytes(), A.indices.astype(np.int64).tobytes(),
                 _digits(A.data), _digits(program.b), _digits(program.c)):
        h.update(part)
        h.update(b"|")
    k = program.cones
    h.update(repr((A.shape, k.free, k.nonneg, tuple(k.psd))).encode())
    return h.hexdigest()


def shape_key(program: ConicProgram) -> str:
    k = program.cones
    margin = "margin" in program.meta
    return f"{program.A.shape[0]}x{program.A.shape[1]}:{k.free}:{k.nonneg}:{tuple(k.psd)}:{margin}"


# settings the fakes accept (and ignore; the log records them): which solve got which
FAKE_SETTINGS = frozenset({"tag", "note"})


def encode_vector(v) -> list[str]:
    return [float(a).hex() for a in np.asarray(v, dtype=float)]


def decode_vector(v) -> np.ndarray:
    return np.array([float.fromhex(a) for a in v], dtype=float)


def load_recording(path: Path = REPLAY_FILE) -> dict:
    doc = json.loads(path.read_text("utf-8"))
    return doc


@dataclass
class FakeLog:
    calls: list = field(default_factory=list)

    def note(self, program: ConicProgram, solver: str, settings: dict | None = None) -> None:
        mm = program.meta.get("margin")
        self.calls.append({"solver": solver, "kind": program.meta.get("kind"),
                           "shape": program.A.shape,
                           "gamma_fixed": None if mm is None else mm.gamma,
                           "settings": dict(settings or {})})


def _result(program, status, x, y, name, raw="fake") -> BackendResult:
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    return BackendResult(status=status, x=x, y=y, primal_objective=float(program.c @ x),
                         dual_objective=float(program.b @ y), solver=name,
                         solver_version="0-test", iterations=0, raw_status=raw, log="", info={})


def _psd_slices(program: ConicProgram):
    from sosvv.conic import svec_len

    for o, n in zip(program.cones.psd_offsets(), program.cones.psd):
        yield slice(o, o + svec_len(n))


class Replay:
    """Replays recorded solves (see the module docstring for the variants)."""

    def __init__(self, recording: dict, log: FakeLog, *, lie: str | None = None):
        self.by_hash = {s["program"]: s for s in recording["solves"]}
        self.by_shape = {}
        for s in recording["solves"]:
            self.by_shape.setdefault(s["shape"], s)
        self.log = log
        self.lie = lie
        self.name = {None: "test-replay", "low-gamma": "test-lie-low-gamma",
                     "flip": "test-lie-flip", "first": "test-lie-first",
                     "interior": "test-interior"}[lie]
        self.margin = next((s for s in recording["solves"] if s.get("margin_gamma") is not None),
                           None)

    def run(self, program: ConicProgram, settings: dict, verbose: bool) -> BackendResult:
        self.log.note(program, self.name, settings)
        if self.lie == "interior" and "margin" not in program.meta and self.margin is not None:
            mprog = program.with_margin(0, self.margin["margin_gamma"])
            x, _ = mprog.unmargin(decode_vector(self.margin["x"]))
            return _result(program, Status.OPTIMAL, x, np.zeros(program.A.shape[0]), self.name)
        rec = self.by_hash.get(program_key(program))
        if rec is None and self.lie not in (None, "first", "interior"):
            # a liar answers any program of a recorded shape (e.g. a margin re-solve at a
            # gamma that was never recorded) with the recorded vectors
            rec = self.by_shape.get(shape_key(program))
        if rec is None:
            raise SolverError(f"{self.name}: no recorded solve of this {program.A.shape} program "
                              f"in {REPLAY_FILE.name} (the builder's program changed?): "
                              f"re-run {REGENERATE}")
        x, y = decode_vector(rec["x"]), decode_vector(rec["y"])
        if self.lie == "flip" or (self.lie == "first" and "margin" not in program.meta):
            for sl in _psd_slices(program):
                x[sl] = -x[sl]
        # a liar always says optimal
        res = _result(program, Status.OPTIMAL, x, y, self.name, rec["raw_status"])
        if self.lie == "low-gamma" and "margin" not in program.meta:
            # claim a bound 60 % below the true optimum (the vectors are the true ones)
            res = replace(res, primal_objective=0.4 * res.primal_objective)
        return res


def lie_zero(log: FakeLog):
    def run(program: ConicProgram, settings: dict, verbose: bool) -> BackendResult:
        log.note(program, "test-lie-zero", settings)
        m, n = program.A.shape
        return _result(program, Status.OPTIMAL, np.zeros(n), np.zeros(m), "test-lie-zero")
    return run


def backends(log: FakeLog, recording: dict | None = None) -> dict[str, Backend]:
    """The fake back-ends, by name (not registered anywhere: see conftest.fake_solvers)."""
    rec = load_recording() if recording is None else recording
    out = {"test-lie-zero": lie_zero(log)}
    for lie in (None, "low-gamma", "flip", "first", "interior"):
        r = Replay(rec, log, lie=lie)
        out[r.name] = r.run
    return {name: Backend(name=name, module="numpy", install_hint="(test back-end)", run=run,
                          settings=FAKE_SETTINGS, description="fake back-end for tests")
            for name, run in out.items()}
