"""Exit codes of ``mpc-gantry``: what a script can rely on.

0 success / PASS; 1 certification FAIL (or a set that fails verification, or a campaign run that
broke the bound or failed); 2 bad input (unknown key, bad value, corrupted or stale set file, a
tolerance that is not certifiable); 130 interrupted (Ctrl-C).
"""

from __future__ import annotations

__all__ = ["EXIT_FAIL", "EXIT_INPUT", "EXIT_INTERRUPTED", "EXIT_OK"]

EXIT_OK = 0
EXIT_FAIL = 1
EXIT_INPUT = 2
EXIT_INTERRUPTED = 130
