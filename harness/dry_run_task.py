"""What a dry run follows of the suture: its throw sequence, the online surgemes, lambda, and
the online accuracy against `emulate`'s ground truth.

The run ends when the controller's own throw sequence reports the suture done. With C-IAC
that is the sequence C-IAC aims by (`CiacBlender.throws`, fed by the recogniser). A
traditional bench with a `recognition` and a `task` section has no such sequence inside
the controller, so the dry run runs one beside it on the recogniser's output, with C-IAC's
default dwell: both controllers then stop the same way.

Per tick only numbers are added up and a list grows only when something changes (the
recogniser's output, the throw or the confirmed surgeme), so the watch allocates nothing on
a quiet tick beyond what C-IAC's own record holds. The accuracy is scored afterwards, on the
recognition's 20 Hz grid: the controller's times map onto the scenario's through the host's
monotonic clock, which both processes read (`started_monotonic` in the timeline).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from controller.bench import BenchConfig
from controller.ciac import CiacConfig
from controller.ciac_assist import CiacAssistance
from controller.controller import Controller
from controller.surgeme import Surgeme
from controller.throws import ThrowSequence
from harness.exit_status import BadInput

#: the recogniser's step, s (the bundled models sample at 20 Hz): the grid accuracy is scored on
_SCORE_STEP = 0.05
#: slack under lambda's floor for float rounding
_FLOOR_TOLERANCE = 1e-9


def _label(surgeme: int | None) -> str | None:
    return None if surgeme is None else Surgeme(surgeme).label


def load_timeline(path: Path) -> dict:
    """emulate's ground-truth surgeme timeline; BadInput naming the file and what is missing."""
    try:
        timeline = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise BadInput(f"--timeline {path}: cannot read it as JSON ({error})") from None
    if not isinstance(timeline, dict) or not isinstance(timeline.get("transitions"), list):
        raise BadInput(f"--timeline {path}: expected emulate's timeline (an object with transitions)")
    return timeline


class TaskWatch:
    """The throw sequence, the online surgeme stream and lambda of one dry run."""

    def __init__(self, controller: Controller, bench: BenchConfig) -> None:
        assist = controller.assistance.get(1)
        self.assist = assist if isinstance(assist, CiacAssistance) else None
        self.recogniser = controller.recogniser
        self.own_sequence = False
        if self.assist is not None:
            self.throws: ThrowSequence | None = self.assist.blender.throws
            self.floor = float(self.assist.blender.confidence.floor)
        else:
            self.throws = None
            self.floor = 0.0
            if self.recogniser is not None and bench.task is not None:
                self.throws = ThrowSequence(bench.task.throws, CiacConfig.model_fields["dwell"].default)
                self.own_sequence = True
        self.lambda_sum = [0.0, 0.0, 0.0]
        self.lambda_at_floor = [0, 0, 0]
        self.scalar_sum, self.scalar_at_floor, self.lambda_ticks = 0.0, 0, 0
        self.lam: float | None = None  # the newest lambda, for the status line
        self.emitted: list[tuple[float, int | None]] = []  # the recogniser's output at each change
        self.progress: list[tuple[float, int, int | None, bool]] = []  # (t, throw j, confirmed, done) at each change
        self._raw: object = object()
        self._progress: tuple[int, int | None, bool] | None = None

    @property
    def done(self) -> bool:
        """Whether the throw sequence reports the suture done (never, without one)."""
        return self.throws is not None and self.throws.done

    def tick(self, now: float) -> None:
        recogniser = self.recogniser
        raw = recogniser.current(now) if recogniser is not None else None
        if raw is not self._raw:
            self._raw = raw
            self.emitted.append((now, None if raw is None else int(raw)))
        throws = self.throws
        if throws is not None:
            if self.own_sequence:
                throws.update(now, raw)
            confirmed, last = throws.confirmed, self._progress
            if last is None or throws.j != last[0] or confirmed != last[1] or throws.done != last[2]:
                self._progress = (throws.j, None if confirmed is None else int(confirmed), throws.done)
                self.progress.append((now, *self._progress))
        if self.assist is not None:
            record = self.assist.record()
            if record:
                self._add_lambda(record["lambda"], record["lambda_axis"])

    def _add_lambda(self, lam: float, axes: list[float]) -> None:
        floor = self.floor + _FLOOR_TOLERANCE
        self.lam = lam
        self.lambda_ticks += 1
        self.scalar_sum += lam
        self.scalar_at_floor += lam <= floor
        sums, at_floor = self.lambda_sum, self.lambda_at_floor
        for i in range(3):
            sums[i] += axes[i]
            at_floor[i] += axes[i] <= floor

    def status(self) -> str:
        """For the status line: lambda, the recogniser's surgeme, the throw."""
        parts = []
        if self.lam is not None:
            parts.append(f"lambda {self.lam:.3f}")
        if self.recogniser is not None:
            parts.append(f"surgeme {_label(self.emitted[-1][1]) if self.emitted else None}")
        if self.throws is not None:
            parts.append("suture done" if self.throws.done else f"throw {self.throws.j}")
        return "  ".join(parts)

    def figures(self, end: float, timeline: dict | None, clock_origin: float) -> dict:
        """The task's report at controller time `end`; `clock_origin` is the controller's time 0
        on the host's monotonic clock."""
        n = self.lambda_ticks
        lam = None if self.assist is None else {
            "floor": self.floor, "ticks": n,
            "mean": self.scalar_sum / n if n else None, "at_floor": self.scalar_at_floor / n if n else None,
            "axis_mean": [s / n for s in self.lambda_sum] if n else None,
            "axis_at_floor": [k / n for k in self.lambda_at_floor] if n else None}
        throws = self._throws(end)
        accuracy, scored = self._accuracy(end, timeline, clock_origin)
        return {
            "throws_completed": throws["completed"], "suture_done": self.done,
            "throw_sequence": None if self.throws is None else ("ciac" if not self.own_sequence else "dry run"),
            "throw_times_s": throws["times"], "surgeme_times_s": throws["surgemes"],
            "lambda": lam,
            "online_surgemes": [{"t": t, "surgeme": _label(s)} for t, s in self.emitted],
            "online_surgemes_seen": sorted({_label(s) for _, s in self.emitted if s is not None}),
            "online_accuracy": accuracy, "online_accuracy_scored_s": scored,
        }

    def _throws(self, end: float) -> dict:
        """Throws completed, each throw's time (from its first confirmed surgeme to the next
        throw's, or the end) and the time in each confirmed surgeme, from the changes seen."""
        if self.throws is None:
            return {"completed": None, "times": [], "surgemes": {}}
        surgemes: dict[str, float] = {}
        starts: dict[int, float] = {}
        finished: dict[int, float] = {}
        changes = self.progress + [(end, -1, None, True)]
        for (t, j, confirmed, done), (t_next, j_next, _, done_next) in zip(changes, changes[1:]):
            if confirmed is not None and not done:
                surgemes[_label(confirmed)] = surgemes.get(_label(confirmed), 0.0) + (t_next - t)
                starts.setdefault(j, t)
            if j_next != j or (done_next and not done):
                finished.setdefault(j, t_next)
        completed = self.throws.n_throws if self.throws.done else self.throws.j - 1
        times = [{"throw": j, "start": starts[j], "end": finished.get(j),
                  "seconds": finished[j] - starts[j] if j in finished and j <= completed else None}
                 for j in sorted(starts)]
        return {"completed": completed, "times": times, "surgemes": surgemes}

    def _accuracy(self, end: float, timeline: dict | None, clock_origin: float) -> tuple[float | None, float]:
        """The fraction of 20 Hz steps, from the operator's start to its end (or the run's),
        at which the recogniser's output was the operator's true surgeme (None counts wrong)."""
        if timeline is None or self.recogniser is None or not self.emitted:
            return None, 0.0
        started, transitions = timeline.get("started_monotonic"), timeline["transitions"]
        if started is None or not transitions:
            return None, 0.0
        shift = clock_origin - float(started)  # scenario time = controller time + shift
        stop = end + shift
        if timeline.get("end") is not None:
            stop = min(stop, float(timeline["end"]))
        grid = np.arange(max(0.0, self.emitted[0][0] + shift), stop, _SCORE_STEP)
        if not len(grid):
            return None, 0.0
        truth_t = np.array([float(x["time"]) for x in transitions])
        truth = np.array([int(x["surgeme_id"]) for x in transitions])[np.searchsorted(truth_t, grid, "right") - 1]
        online_t = np.array([t + shift for t, _ in self.emitted])
        online = np.array([-1 if s is None else s for _, s in self.emitted])[np.searchsorted(online_t, grid, "right") - 1]
        known = grid >= truth_t[0]
        return float(np.mean(online[known] == truth[known])) if known.any() else None, float(known.sum() * _SCORE_STEP)
