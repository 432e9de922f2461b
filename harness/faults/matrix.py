"""The fault matrix: one row per fault, as a table for people and as JSON for CI."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

from rich.console import Console
from rich.table import Table


@dataclass
class FaultRow:
    fault: str
    description: str
    kind: str
    arm: int
    injected_at: float | None  # onset: when the fault was really present
    detected_at: float | None
    bound: float
    expected: str  # the reactions that count, e.g. "state HOLD"
    reaction: str
    final_state: str
    unsafe_commands: int
    setpoints_checked: int
    violations: list[str] = field(default_factory=list)  # the first few, for the reader
    events_after: list[str] = field(default_factory=list)  # the controller's events from the onset on
    problem: str | None = None
    wall_time_s: float = 0.0

    @property
    def latency(self) -> float | None:
        if self.injected_at is None or self.detected_at is None:
            return None
        return self.detected_at - self.injected_at

    @property
    def passed(self) -> bool:
        latency = self.latency
        return (latency is not None and latency <= self.bound + 1e-9 and self.unsafe_commands == 0
                and self.problem is None)

    def to_json(self) -> dict:
        data = asdict(self)
        data["latency"] = self.latency
        data["outcome"] = "pass" if self.passed else "fail"
        return data


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value * 1e3:.0f} ms"


def _s(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def print_matrix(rows: list[FaultRow], console: Console | None = None) -> None:
    table = Table(title="Fault matrix", show_lines=False)
    for name in ("fault", "injected (s)", "detected (s)", "latency", "bound", "reaction", "final state",
                 "outcome", "unsafe"):
        table.add_column(name, overflow="fold")
    for row in rows:
        reaction = row.reaction if row.problem is None else f"{row.reaction} [{row.problem}]"
        table.add_row(row.fault, _s(row.injected_at), _s(row.detected_at), _ms(row.latency), _ms(row.bound),
                      reaction, row.final_state, "pass" if row.passed else "FAIL", str(row.unsafe_commands))
    (console or Console(width=200)).print(table)


def matrix_json(rows: list[FaultRow], seed: int, wall_time_s: float) -> dict:
    return {
        "seed": seed,
        "faults": len(rows),
        "passed": sum(r.passed for r in rows),
        "unsafe_commands": sum(r.unsafe_commands for r in rows),
        "wall_time_s": wall_time_s,
        "rows": [r.to_json() for r in rows],
    }
