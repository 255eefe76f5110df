"""The progress bar of the long subcommands (set computation, closed loop): one line on stderr."""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


class Progress:
    """A one-line progress bar on stderr (no dependency).

    On a terminal the line is redrawn at most every 0.1 s; otherwise each new stage is printed
    once as ``[mpc-gantry] STAGE`` (a log file gets no carriage returns).

    Parameters
    ----------
    quiet : bool
        Print nothing.
    """

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.last = 0.0
        self.stage: str | None = None

    def __call__(self, stage: str, k: int = 0, K: int = 0) -> None:
        """Report step ``k`` of ``K`` of ``stage`` (``K = 0``: a stage without a count)."""
        if self.quiet:
            return
        now = time.monotonic()
        if stage != self.stage:
            if self.stage is not None and self.tty:
                sys.stderr.write("\n")
            self.stage = stage
            if not self.tty:
                sys.stderr.write(f"[mpc-gantry] {stage}\n")
        if self.tty and (now - self.last > 0.1 or (K and k == K)):
            self.last = now
            if K:
                w = 30
                f = int(w * k / K)
                sys.stderr.write(f"\r{stage:<24} [{'#' * f}{'.' * (w - f)}] {k}/{K}")
            else:
                sys.stderr.write(f"\r{stage}")
            sys.stderr.flush()

    def done(self) -> None:
        """End the progress line."""
        if self.tty and not self.quiet and self.stage is not None:
            sys.stderr.write("\n")
