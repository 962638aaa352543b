"""A policy module that calls ``sys.exit`` when imported (see tests/test_run_reliability.py)."""

import sys

sys.exit(0)


def policy():  # pragma: no cover - never reached
    raise AssertionError("unreachable")
