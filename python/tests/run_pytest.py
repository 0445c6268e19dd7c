#!/usr/bin/env python3
"""Runs pytest on the given arguments; exits 77 (CTest: skipped) when pytest or numpy is not
installed (Debian: python3-pytest, python3-numpy; scripts/install-deps.sh installs both)."""
import sys

for module, package in (("pytest", "python3-pytest"), ("numpy", "python3-numpy")):
    try:
        __import__(module)
    except ImportError:
        print(f"python_module: skipped: {module} is not installed (Debian: {package}; scripts/install-deps.sh)")
        sys.exit(77)
import pytest  # noqa: E402

sys.exit(pytest.main(sys.argv[1:]))
