"""JUnit XML for ``sosvv verify --junit FILE``: one test case per file, so that a CI system
(GitHub Actions test reporters, GitLab, Jenkins) shows which certificate failed and why.

proved -> passed; skipped -> skipped; rejected, stale-pin, unpinned, unchecked -> failure;
malformed -> error. Text from certificate files is escaped (no control characters, which XML
1.0 cannot carry). Written to a unique temporary file and renamed: never half-written.
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

from .report import Report, escape

_FAILURES = ("rejected", "stale-pin", "unpinned", "unchecked")


def junit_xml(reports: Sequence[Report], *, name: str = "sosvv verify") -> bytes:
    """A JUnit XML test suite of the reports: rejected / stale-pin / unpinned /
    unchecked are failures, malformed and internal-error are errors."""
    cases = []
    counts = {"failures": 0, "errors": 0, "skipped": 0}
    total_s = 0.0
    for r in reports:
        total_s += float(r.seconds or 0.0)
        tc = ET.Element("testcase", {
            "classname": escape(r.kind or "certificate"),
            "name": escape(r.file),
            "time": f"{float(r.seconds or 0.0):.3f}",
        })
        msg = escape(f"{r.category.upper()}: {r.message}")
        if r.category in _FAILURES:
            counts["failures"] += 1
            ET.SubElement(tc, "failure", {"type": r.category, "message": msg}).text = \
                r.to_text()  # escaped line by line by the report itself
        elif r.category in ("malformed", "internal-error"):
            counts["errors"] += 1
            ET.SubElement(tc, "error", {"type": r.category, "message": msg}).text = msg
        elif r.category == "skipped":
            counts["skipped"] += 1
            ET.SubElement(tc, "skipped", {"message": msg})
        else:
            ET.SubElement(tc, "system-out").text = r.to_text()
        cases.append(tc)
    suite = ET.Element("testsuite", {"name": name, "tests": str(len(reports)),
                                     **{k: str(v) for k, v in counts.items()},
                                     "time": f"{total_s:.3f}"})
    suite.extend(cases)
    root = ET.Element("testsuites", {"name": name})
    root.append(suite)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def write_junit(reports: Sequence[Report], path) -> Path:
    """Write :func:`junit_xml` of the reports to ``path`` atomically."""
    path = Path(path)
    data = junit_xml(reports)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


__all__ = ["junit_xml", "write_junit"]
