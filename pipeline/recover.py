"""`colada recover FILE`: rewrite a truncated MCAP (a recorder killed mid-episode) into a valid indexed one.

Every complete record up to the truncation point is kept (the recorder flushes about once a second, so
at most about a second of data is lost) and a ``colada.recovered`` metadata record says what happened.
The outcome of such an episode stays unknown (no ``colada.outcome`` record).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pipeline.mcap_io import McapInputError, check_file
from recorders.mcap_rewrite import is_complete, rewrite

META_RECOVERED = "colada.recovered"


@dataclass
class RecoverReport:
    path: Path
    output: Path
    messages: int
    channels: int
    truncated: bool  # False: the input was already complete and was left untouched
    error: str = ""  # why reading stopped, for a truncated input

    def summary(self) -> str:
        if not self.truncated:
            return f"{self.path}: already a complete MCAP, nothing to do"
        return (f"{self.path}: truncated ({self.error or 'no footer'}); wrote {self.output} with "
                f"{self.messages} messages on {self.channels} channels")


def recover(path: str | Path, output: str | Path | None = None) -> RecoverReport:
    """Rewrite truncated ``path`` into ``output`` (default: replace ``path`` atomically)."""
    path = check_file(path)
    output = Path(output) if output is not None else path
    if is_complete(path):
        report = RecoverReport(path, path, 0, 0, truncated=False)
    else:
        staging = output.with_name(f".{output.name}.recovering")
        try:
            stats = rewrite(path, staging, add_metadata={META_RECOVERED: {"source": path.name}})
            if stats.messages == 0 and stats.channels == 0:
                raise McapInputError(path, f"nothing recoverable ({stats.error or 'no records'})")
            staging.replace(output)
        finally:
            staging.unlink(missing_ok=True)
        report = RecoverReport(path, output, stats.messages, stats.channels, truncated=True, error=stats.error)
    print(report.summary())
    return report
