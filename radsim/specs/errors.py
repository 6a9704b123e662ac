"""The error of a spec with problems: every problem, each with its key path."""
from __future__ import annotations

from ..config import ConfigError


class SpecError(ConfigError):
    """A spec (a file, a dict) with one or more problems, each a :class:`~radsim.config.ConfigError`
    naming its key path. The message is one line: the first problem, and how many more there are
    (``radsim spec check FILE`` lists them all); :meth:`lines` gives every one. As a ConfigError
    its ``key`` and ``problem`` are the first problem's."""

    def __init__(self, problems: list[ConfigError], source: str = ""):
        self.problems = list(problems) or [ConfigError("", "no problems")]
        self.source = source
        first = self.problems[0]
        ValueError.__init__(self, self._message())
        self.key, self.problem = first.key, first.problem

    def _message(self) -> str:
        where = f"{self.source}: " if self.source else ""
        more = len(self.problems) - 1
        hint = f"radsim spec check {self.source}" if self.source and not self.source.startswith("<") \
            else "SpecError.lines()"
        tail = f" (and {more} more problem{'s' if more > 1 else ''}: {hint} lists every one)" if more > 0 else ""
        return f"{where}{self.problems[0]}{tail}"

    def __str__(self) -> str:
        return self._message()

    def under(self, prefix: str) -> "SpecError":
        return SpecError([p.under(prefix) for p in self.problems], self.source)

    def lines(self) -> list[str]:
        """Every problem as ``SOURCE: key.path: problem``."""
        where = f"{self.source}: " if self.source else ""
        return [f"{where}{p}" for p in self.problems]

    def __reduce__(self):  # picklable (worker processes, Ray tasks)
        return type(self), (self.problems, self.source)


__all__ = ["SpecError"]
