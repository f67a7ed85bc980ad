"""The cranes' own rules (pure, no SUMO): a quay crane's queue, cycle and sequence, and the
stacking crane of a yard block serving its carriers in docking order.

`TerminalOps` (portsim.terminal.ops) owns the jobs, tasks and carriers; it tells a crane who is
docked and applies what the crane reports (a move started or done, a carrier's handover windows).
The model is the one in ops' docstring ("Crane", "Sequence", "Block").
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

from portsim.terminal.workload import BlockSpec, CraneSpec

EPS_S = 1e-9  # [s] times this close count as equal


@dataclass
class QuayCrane:
    """One quay crane: its queue (the job list's moves for it, in service order) and timers."""

    spec: CraneSpec
    order: int  # the crane's place in the scenario (ties in the dispatcher's urgency order)
    jobs: list[str]  # original queue order
    queue: list[str]  # not yet handled, current service order
    next_dispatch: int = 0  # the dispatcher's cursor into `jobs` (TerminalOps)
    ready_s: float = 0.0  # [s] when it is ready for its next move
    current: str | None = None  # the job in its handover
    current_start_s: float = float("nan")
    current_end_s: float = float("nan")
    moves: list[tuple[float, float, float, float]] = field(default_factory=list)  # (ready, start, end, next_ready)
    resequenced: int = 0
    out_of_sequence: int = 0
    docked: dict[str, float] = field(default_factory=dict)  # job id -> docked_s of carriers at the point

    @property
    def rest_s(self) -> float:
        """[s] from a handover's end to the next move's ready time (the cycle less the handover)."""
        return self.spec.cycle_s - self.spec.handling_s

    def advance(self, t: float, category: Callable[[str], tuple], resequence_after_s: float) -> list[tuple]:
        """Run the crane to time t [s]; what happened, in order: ("done", job, end_s) and
        ("start", job, seq, ready_s, start_s). `category(job)`: (kind, size) of a job (category
        stowage serves a docked carrier of the head's category in its place)."""
        events: list[tuple] = []
        while True:
            if self.current is not None:
                if t + EPS_S < self.current_end_s:
                    return events
                events.append(("done", self.current, self.current_end_s))
                next_ready = self.current_end_s + self.rest_s
                self.moves.append((self.ready_s, self.current_start_s, self.current_end_s, next_ready))
                self.docked.pop(self.current, None)
                self.ready_s, self.current = next_ready, None
            if not self.queue or t + EPS_S < self.ready_s:
                return events
            picked = self._pick(t, category, resequence_after_s)
            if picked is None:
                return events
            jid, start = picked
            self.queue.remove(jid)
            events.append(("start", jid, len(self.moves), self.ready_s, start))
            self.current, self.current_start_s, self.current_end_s = jid, start, start + self.spec.handling_s

    def _pick(self, t: float, category: Callable[[str], tuple], resequence_after_s: float) -> tuple[str, float] | None:
        """(job, handover start) the crane serves next, or None (waiting for a carrier)."""
        if not self.docked:
            return None
        head = self.queue[0]
        if head in self.docked:
            return head, max(self.ready_s, self.docked[head])
        head_category = category(head)
        for jid in self.queue[1:]:
            if jid in self.docked and category(jid) == head_category:
                self.resequenced += 1
                return jid, max(self.ready_s, self.docked[jid])
        first = next(j for j in self.queue if j in self.docked)
        decide = max(self.ready_s, self.docked[first]) + resequence_after_s
        if t + EPS_S >= decide:
            self.out_of_sequence += 1
            return first, decide
        return None


@dataclass
class YardCrane:
    """The stacking crane of one block: one container at a time, carriers in docking order.
    `service_s` (job -> [s] the crane is busy with its container; None: no yard crane, the block
    serves any number of carriers at once, each box `handover_s`)."""

    block: BlockSpec
    service_s: Mapping[str, float] | None
    free_s: float = 0.0  # [s] when the crane is free for the next container
    queue: list[str] = field(default_factory=list)  # tasks docked and not yet served, in docking order

    def due(self, t: float) -> str | None:
        """The next docked task the crane is free for by t (taken off the queue), or None."""
        if self.queue and self.free_s <= t + EPS_S:
            return self.queue.pop(0)
        return None

    def serve(self, job_ids: Sequence[str], start_s: float) -> tuple[tuple[float, float], ...]:
        """A carrier's boxes from `start_s` [s], one after another: each box's handover window
        (start, end), `handover_s` long; with a yard crane the next box only once the crane is
        back from the last (its service time, at least the handover). The crane is free after."""
        s, windows = start_s, []
        for jid in job_ids:
            done = s + self.block.handover_s
            windows.append((s, done))
            s = done if self.service_s is None else s + max(self.service_s[jid], self.block.handover_s)
        self.free_s = s
        return tuple(windows)


__all__ = ["QuayCrane", "YardCrane"]
