"""Fuzz-suite profiles and the count of generated cases.

Two profiles: the fast one runs in the default test run (a few hundred cases, about
20 s); the slow one (``@pytest.mark.slow``, run in CI) draws several times as many,
from other random seeds. At the end of the session the number of generated cases per
kind is printed, and written to ``$ERTI_FUZZ_COUNTS`` (JSON) if that is set.
"""

from __future__ import annotations

import json
import os

from harness import CASES


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    if not CASES:
        return
    total = sum(CASES.values())
    parts = ", ".join(f"{kind} {n}" for kind, n in sorted(CASES.items()))
    terminalreporter.write_sep("-", f"fuzz: {total} generated cases ({parts})")
    target = os.environ.get("ERTI_FUZZ_COUNTS")
    if target:
        with open(target, "w", encoding="utf-8") as fh:
            json.dump({"total": total, **CASES}, fh, indent=1)
