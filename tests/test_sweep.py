"""The one sweep driver: per order solve -> write -> verify, as frozen outcomes."""

import dataclasses
import shutil
import types
from pathlib import Path

import pytest

from sosvv.errors import OrderError
from sosvv.kinds import Kind, KindOptions
from sosvv.sweep import OrderOutcome, sweep

VALID = Path(__file__).resolve().parent.parent / "certificates" / "valid"


def _fake_kind(log, found_at=(2, 3), bad="cubic1d-d3"):
    """A kind whose solve fails at order 1, finds a 'certificate' at ``found_at``
    (order 3's file is a rejected one), and writes a committed file as its result."""
    m = types.ModuleType("fake_kind")
    m.FILE_KIND, m.SUFFIX = "terminal_cost_bound", "-fake"

    def solve(problem, d, options):
        log.append(d)
        if d == 1:
            raise OrderError(f"order {d} is too low")
        return types.SimpleNamespace(order=d, found=d in found_at)

    m.solve = solve
    m.found = lambda r: r.found
    m.write = lambda problem, r, path, command=None: shutil.copy(
        VALID / f"{bad}.json" if r.order == 2 else
        VALID.parent / "invalid" / "rejected--X0-enlarged.json", path)
    m.problem_block = m.describe = None
    return Kind("fake", m)


def test_outcomes_per_order_errors_files_and_the_checkers_word(tmp_path):
    log = []
    problem = types.SimpleNamespace(name="p")
    outs = list(sweep(_fake_kind(log), problem, [1, 2, 3, 4], KindOptions(),
                      certificate_dir=tmp_path, verify=True))
    assert [o.order for o in outs] == log == [1, 2, 3, 4]
    o1, o2, o3, o4 = outs
    assert o1.error == "order 1 is too low" and o1.result is None and o1.proved is None
    assert o2.certificate == str(tmp_path / "p-fake-d2.json") and o2.checked.startswith("proved <= ")
    assert o2.proved is True
    assert o3.checked == "rejected" and o3.proved is False  # a rejected file is never "proved"
    assert o4.certificate is None and o4.checked is None  # nothing found: nothing written
    with pytest.raises(dataclasses.FrozenInstanceError):
        o2.checked = "proved"  # outcomes are values, not patched after the fact


def test_stop_when_found_solves_no_further_order(tmp_path):
    log = []
    outs = list(sweep(_fake_kind(log), types.SimpleNamespace(name="p"), [1, 2, 3],
                      KindOptions(), stop_when_found=True))
    assert log == [1, 2] and [o.order for o in outs] == [1, 2]
    assert outs[1].certificate is None  # no certificate_dir: nothing written
    assert isinstance(outs[0], OrderOutcome)
