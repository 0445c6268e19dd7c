#!/usr/bin/env python3
"""Runs pytest on the given arguments; exits 77 (CTest: skipped) when pytest is not installed."""
import sys

try:
    import pytest
except ImportError:
    print("python_module: skipped: pytest is not installed (Debian: python3-pytest; scripts/install-deps.sh)")
    sys.exit(77)

sys.exit(pytest.main(sys.argv[1:]))
