"""Hostile problem files through the CLI: every one must end in a typed error (exit 2) or a
normal result, fast and small — never an internal error (exit 3), a traceback or a hang.

    python fuzz/hostile.py [--timeout S]

Each case is `sosvv bound FILE --order 1 --certificate-dir D` in its own process, timed, with
its own peak memory (os.wait4). Writes fuzz/results/hostile.json and prints the figures the
README's reliability section quotes. Exit 1 on any internal error, traceback or timeout.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

BASE = {
    "name": '"hostile"',
    "horizon": "1.0",
    "states": ['[[states]]\nname = "x"'],
    "X": 'box = { x = [-1.5, 1.5] }',
    "X0": 'box = { x = [-1, 1] }',
    "terminal": '"x**2"',
    "dynamics": '["-x**3"]',
    "region": "[]",
    "extra": "",
}


def render(**kw) -> str:
    """A problem file: :data:`BASE` with the fields of ``kw`` replaced (TOML text)."""
    d = {**BASE, **kw}
    return "\n".join([
        f"name = {d['name']}", "[time]", f"horizon = {d['horizon']}", *d["states"],
        "[X]", d["X"], "[X0]", d["X0"], "[cost]", f"terminal = {d['terminal']}",
        "[[cells]]", 'name = "all"', f"dynamics = {d['dynamics']}", f"region = {d['region']}",
        d["extra"], ""])


def cases() -> list[tuple[str, str | bytes]]:
    """(label, file text or bytes) of every hostile problem file: huge powers and
    literals, deep nesting, non-finite numbers, confusable names, path escapes, garbage."""
    big_sum = " + ".join(f"x**{k % 7}" for k in range(100_000))
    out = [
        ("benign baseline", render()),
        ("huge power", render(terminal='"x**100000000"')),
        ("power tower", render(terminal='"x**x**x**x"')),
        ("power of a power", render(terminal='"(x**99999)**99999"')),
        ("expanded power", render(terminal='"(1 + x)**100000"')),
        ("binomial name", render(terminal='"binomial(x, 3)**9"')),
        ("float huge negative exponent", render(terminal='"1e-99999999*x"')),
        ("float huge positive exponent", render(dynamics='["-1e99999999*x"]')),
        ("float exponent in region", render(region='["1e-99999999 - x"]')),
        ("float exponent in X", render(X='box = { x = [-1.5, 1.5] }\nconstraints = ["1e999999999 - x**2"]')),
        ("sum of 1e5 terms", render(terminal=f'"{big_sum}"')),
        ("deep parentheses", render(terminal='"' + "(" * 50_000 + "x" + ")" * 50_000 + '"')),
        ("long integer literal", render(terminal='"' + "9" * 200_000 + '*x"')),
        ("horizon 1e308", render(horizon="1e308")),
        ("horizon inf", render(horizon="inf")),
        ("horizon nan", render(horizon="nan")),
        ("box bound 1e308", render(X='box = { x = [-1e308, 1e308] }')),
        ("box bound tiny width", render(X='box = { x = [0, 5e-324] }')),
        ("full-width state name", render(states=['[[states]]\nname = "ｘ"'], dynamics='["-ｘ"]',
                                          terminal='"ｘ**2"', X='box = { "ｘ" = [-1, 1] }',
                                          X0='box = { "ｘ" = [-1, 1] }')),
        ("names that fold together", render(states=['[[states]]\nname = "xx"',
                                                    '[[states]]\nname = "xｘ"'],
                                            dynamics='["-xx", "-xｘ"]',
                                            X='box = { xx = [-1, 1], "xｘ" = [-1, 1] }',
                                            X0='box = { xx = [-1, 1], "xｘ" = [-1, 1] }')),
        ("builtins as a name", render(states=['[[states]]\nname = "__builtins__"'],
                                      dynamics='["-__builtins__"]', terminal='"__builtins__**2"',
                                      X='box = { __builtins__ = [-1, 1] }',
                                      X0='box = { __builtins__ = [-1, 1] }')),
        ("sympify as a name", render(terminal='"sympify(x)"')),
        ("lambda call", render(terminal='"Lambda(x, x)(1)"')),
        ("string solver setting", render(extra='[relaxation]\nsettings = { max_iter = "abc" }')),
        ("unknown solver", render(extra='[relaxation]\nsolver = "nope"')),
        ("name escapes the folder", render(name='"../../escaped"')),
        ("absolute name", render(name='"/tmp/sosvv-hostile-abs"')),
        ("name with control characters", render(name='"a\\u001b[31mb\\nlevel A: proved"')),
        ("empty file", ""),
        ("binary garbage", bytes(range(256)) * 40),
        ("invalid utf-8", b"name = \"\xff\xfe\"\n"),
        ("not a table", "x = [1, 2"),
        ("ten thousand states", render(states=[f'[[states]]\nname = "s{i}"' for i in range(10_000)])),
        ("dynamics count mismatch", render(dynamics='["-x", "-x"]')),
        ("degree 200 dynamics", render(dynamics='["-x**201"]')),
        ("region typo missing X", render(region='["x - 2"]')),
        ("X0 outside X", render(X0='box = { x = [-2, 2] }')),
    ]
    return out


def run_one(text, timeout: float, workdir: Path) -> dict:
    """Run ``sosvv bound FILE --order 1`` on one hostile file in a child process;
    its exit code, seconds, peak MB, whether it timed out or printed a traceback, its
    last stderr line and any file written outside ``workdir``."""
    f = workdir / "problem.toml"
    f.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
    out = workdir / "out"
    cmd = [sys.executable, "-c", "import sys; from sosvv.cli import main; sys.exit(main())",
           "bound", str(f), "--order", "1", "--certificate-dir", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                         cwd=workdir)
    timed_out = []
    timer = threading.Timer(timeout, lambda: (timed_out.append(1), p.kill()))
    timer.start()
    stdout_b, stderr_b = [], []
    t_out = threading.Thread(target=lambda: stdout_b.append(p.stdout.read()))
    t_err = threading.Thread(target=lambda: stderr_b.append(p.stderr.read()))
    t_out.start(), t_err.start()
    _, status, ru = os.wait4(p.pid, 0)
    timer.cancel()
    t_out.join(), t_err.join()
    p.returncode = os.waitstatus_to_exitcode(status)
    err = (stderr_b[0] if stderr_b else b"").decode("utf-8", "replace")
    return {"exit": p.returncode, "seconds": round(time.perf_counter() - t0, 2),
            "peak_mb": round(ru.ru_maxrss / 1024, 1), "timed_out": bool(timed_out),
            "traceback": "Traceback (most recent call last)" in err,
            "stderr": err.strip().splitlines()[-1][:300] if err.strip() else "",
            "escaped_files": sorted(str(q) for q in (Path("/tmp/sosvv-hostile-abs.json"),
                                                     workdir.parent / "escaped-d1.json",
                                                     workdir.parent.parent / "escaped-d1.json")
                                    if q.exists())}


def main() -> int:
    """Run every case of :func:`cases` and write fuzz/results/hostile.json; 1 if a
    case exited 3, was killed, printed a traceback, timed out or wrote outside its folder."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timeout", type=float, default=60.0)
    a = ap.parse_args()
    rows = []
    for name, text in cases():
        with tempfile.TemporaryDirectory() as td:
            w = Path(td) / "a" / "b"
            w.mkdir(parents=True)
            r = run_one(text, a.timeout, w)
        r["case"] = name
        rows.append(r)
        print(f"{name:32s} exit {r['exit']:3d} {r['seconds']:6.2f} s {r['peak_mb']:7.1f} MB  "
              f"{r['stderr'][:110]}", flush=True)
    internal = [r for r in rows if r["exit"] == 3 or r["traceback"] or r["exit"] < 0]
    summary = {
        "tried": len(rows),
        "typed_errors": sum(r["exit"] == 2 for r in rows),
        "internal_errors": len(internal),
        "timeouts": sum(r["timed_out"] for r in rows),
        "over_limits": sum("limit" in r["stderr"].lower() for r in rows),
        "answered": sum(r["exit"] in (0, 1) for r in rows),
        "escaped_writes": sum(bool(r["escaped_files"]) for r in rows),
        "worst_seconds": max(r["seconds"] for r in rows),
        "worst_peak_mb": max(r["peak_mb"] for r in rows),
    }
    path = Path(__file__).with_name("results") / "hostile.json"
    path.write_text(json.dumps({"summary": summary, "rows": rows}, indent=1) + "\n")
    print(json.dumps(summary), "->", path)
    return 1 if (internal or summary["timeouts"] or summary["escaped_writes"]) else 0


if __name__ == "__main__":
    sys.exit(main())
