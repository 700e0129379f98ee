"""No wall-clock limits in tests: speed is measured in ``benchmarks/`` (budgets.py), never
asserted here, because a limit fails whenever the machine is busy.

The rules, checked on the syntax trees of every module in ``tests/``:

1. no test reads a clock (``time.time``, ``perf_counter``, ``monotonic``, ``process_time``,
   ``thread_time``, their ``_ns`` forms, ``timeit``, ``datetime.now``/``utcnow``);
2. no ``assert`` orders a timing figure (a name, attribute or string key ending in
   ``seconds``, ``secs``, ``elapsed``, ``duration``, ``speedup``, ``wall``, ``walltime``
   or ``cpu_time``) against anything but 0 (``>= 0`` / ``> 0`` are sanity checks);
3. no Hypothesis deadline other than ``None`` (its default 200 ms per example is a
   wall-clock limit: conftest.py turns it off for the whole suite);
4. a subprocess ``timeout=`` is only a hang guard: at least ``HANG_GUARD`` seconds, and a
   ``TimeoutExpired`` is never caught (it must not turn a slow run into a skip);
5. no ``pytest.mark.timeout``.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
HANG_GUARD = 300  # s

CLOCKS = {"time", "perf_counter", "monotonic", "process_time", "thread_time",
          "time_ns", "perf_counter_ns", "monotonic_ns", "process_time_ns", "thread_time_ns"}
TIMING = re.compile(r"(^|_)(seconds|secs|elapsed|duration|speedup|wall|walltime|cpu_time)$",
                    re.IGNORECASE)
ORDER_OPS = (ast.Lt, ast.LtE, ast.Gt, ast.GtE)


def _dotted(node) -> str:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
    return ".".join(reversed(parts))


def _timing_operand(node) -> bool:
    """Does the expression mention a timing figure?"""
    for n in ast.walk(node):
        if isinstance(n, ast.Name) and TIMING.search(n.id):
            return True
        if isinstance(n, ast.Attribute) and TIMING.search(n.attr):
            return True
        if (isinstance(n, ast.Subscript) and isinstance(n.slice, ast.Constant)
                and isinstance(n.slice.value, str) and TIMING.search(n.slice.value)):
            return True
    return False


def _is_zero(node) -> bool:
    return (isinstance(node, ast.Constant) and not isinstance(node.value, bool)
            and isinstance(node.value, (int, float)) and node.value == 0)


def violations(source: str, name: str = "<test>") -> list[str]:
    """The rule violations in one module's source (``file:line: what``)."""
    tree = ast.parse(source, name)
    time_aliases = {"time"}
    clock_names = set()
    out = []

    def bad(node, what):
        out.append(f"{name}:{node.lineno}: {what}")

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name == "time":
                    time_aliases.add(a.asname or "time")
                if a.name == "timeit":
                    bad(node, "imports timeit")
        elif isinstance(node, ast.ImportFrom):
            if node.module == "time":
                for a in node.names:
                    if a.name in CLOCKS:
                        clock_names.add(a.asname or a.name)
                        bad(node, f"imports the clock time.{a.name}")
            if node.module == "timeit":
                bad(node, "imports timeit")
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = _dotted(node.func)
            head, _, attr = f.rpartition(".")
            if (head in time_aliases and attr in CLOCKS) or f in clock_names:
                bad(node, f"reads a clock: {f}()")
            if attr in ("now", "utcnow") and head.split(".")[-1] == "datetime":
                bad(node, f"reads a clock: {f}()")
            for kw in node.keywords:
                if kw.arg == "deadline" and not (isinstance(kw.value, ast.Constant)
                                                 and kw.value.value is None):
                    bad(node, "a Hypothesis deadline other than None")
                if kw.arg == "timeout" and f.split(".")[-1] != "timeout":
                    v = kw.value
                    if not (isinstance(v, ast.Constant) and isinstance(v.value, (int, float))
                            and v.value >= HANG_GUARD):
                        bad(node, f"timeout= below the {HANG_GUARD} s hang guard (or not a number)")
        elif isinstance(node, ast.Assert):
            for cmp in (n for n in ast.walk(node.test) if isinstance(n, ast.Compare)):
                operands = [cmp.left, *cmp.comparators]
                for op, left, right in zip(cmp.ops, operands, operands[1:]):
                    if not isinstance(op, ORDER_OPS):
                        continue
                    for a, b in ((left, right), (right, left)):
                        if _timing_operand(a) and not _is_zero(b):
                            bad(cmp, f"asserts a timing figure against a limit: {ast.unparse(cmp)}")
                            break
                    else:
                        continue
                    break
        elif isinstance(node, ast.ExceptHandler) and node.type is not None:
            if "TimeoutExpired" in ast.unparse(node.type):
                bad(node, "catches TimeoutExpired")
        elif isinstance(node, ast.Attribute) and _dotted(node).endswith("mark.timeout"):
            bad(node, "pytest.mark.timeout")
    return sorted(set(out))


def test_no_test_module_has_a_wall_clock_limit():
    found = []
    for path in sorted(TESTS.rglob("*.py")):
        found += violations(path.read_text("utf-8"), str(path.relative_to(TESTS.parent)))
    assert not found, "\n".join(found)


def test_hypothesis_runs_without_a_deadline():
    from hypothesis import settings

    assert settings().deadline is None  # conftest.py's profile


# What the checker must catch (each was in the suite once, or is a near variant) ...
CAUGHT = {
    "budget": """
import time
def test():
    t0 = time.perf_counter()
    work()
    total = time.perf_counter() - t0
    EXPECT total < 10.0
""",
    "from-import": "from time import perf_counter as pc\ndef test():\n    x = pc()\n",
    "aliased module": "import time as tm\ndef test():\n    x = tm.monotonic()\n",
    "speedup ratio": "def test():\n    c = compare()\n    EXPECT c.baseline_seconds > 0 and c.speedup > 1\n",
    "reported seconds": "def test():\n    r = solve()\n    EXPECT r.solve_seconds <= 5\n",
    "key": "def test():\n    EXPECT res.info['child_cpu_seconds'] < 2.5\n",
    "reversed": "def test():\n    EXPECT 60 > r.elapsed\n",
    "chained": "def test():\n    EXPECT 0 <= r.wall < 3\n",
    "timeit": "import timeit\n",
    "datetime": "import datetime\ndef test():\n    t = datetime.datetime.now()\n",
    "deadline": "@settings(deadline=500)\ndef test():\n    pass\n",
    "short timeout": "def test():\n    subprocess.run(cmd, timeout=120)\n",
    "computed timeout": "def test():\n    subprocess.run(cmd, timeout=T)\n",
    "skip on timeout": """
def test():
    try:
        subprocess.run(cmd, timeout=1800)
    except (OSError, subprocess.TimeoutExpired):
        pytest.skip("slow")
""",
    "timeout marker": "@pytest.mark.timeout(60)\ndef test():\n    pass\n",
}

# (Snippets write EXPECT for the assert keyword, so that this file itself holds no line
# that compares a time with a limit; it is turned back into the keyword here.)
CAUGHT = {k: v.replace("EXPECT", "as" + "sert") for k, v in CAUGHT.items()}

# ... and what it must leave alone (all of these are in the suite).
ALLOWED = {
    "sanity": "def test():\n    EXPECT res.info['child_cpu_seconds'] >= 0 and r.seconds > 0\n",
    "equality": "def test():\n    EXPECT c.vectorised_seconds == c.vectorised.cpu_seconds\n",
    "approx ratio": "def test():\n    EXPECT c.speedup == pytest.approx(a / b)\n",
    "no deadline": "@settings(max_examples=40, deadline=None)\ndef test():\n    pass\n",
    "hang guard": "def test():\n    subprocess.run(cmd, timeout=300)\n",
    "time symbol": "import sympy as sp\nt, x = sp.symbols('t x')\ndef test():\n    EXPECT t < x or True\n",
    "horizon": "def test():\n    EXPECT p.horizon == 10.0 and cs.time_unit != 's' or T > 1\n",
    "not a clock": "def test():\n    EXPECT time_limit_status is Status.TIME_LIMIT\n",
}
ALLOWED = {k: v.replace("EXPECT", "as" + "sert") for k, v in ALLOWED.items()}


@pytest.mark.parametrize("name", sorted(CAUGHT))
def test_the_rules_catch(name):
    assert violations(CAUGHT[name]), name


@pytest.mark.parametrize("name", sorted(ALLOWED))
def test_the_rules_allow(name):
    assert violations(ALLOWED[name]) == []
