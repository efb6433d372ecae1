"""One trial of the experiment over Zenoh: the thin driver around the pure :class:`TrialBook` (``book.py``).

:class:`TrialRunner` drives the control-step protocol's runner side over a
:class:`runtime.bus.Bus`: it waits until no service reports a not-ready state
(safety not having seen the learner yet), then TrialControl(start), the status
barrier, the body's reset; then it feeds the book until it says the trial is over (or nothing has
progressed for ``stall_timeout_s``: "aborted"), and publishes TrialControl(end).
The next trial's barrier waits until every service reports the new trial; since
TrialControl end and start travel in order on one key from one publisher, the
learner has finished (and checkpointed) trial t before it reports t + 1.
"""

from __future__ import annotations

import logging
import queue
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from pydantic import BaseModel

from schemas import (
    Empty,
    Header,
    SafetyState,
)
from schemas import topics as T
from schemas.topics import status_topic
from teseo.experiment.book import BARRIER_SERVICES, Clearance, TrialBook, TrialSpec

log = logging.getLogger("teseo.trial")

# -- the Zenoh driver ---------------------------------------------------------------------------

_FOLLOWED = (T.TRUTH, T.STEP, T.REINFORCEMENT, T.ACTION, T.LEARNER_EVENT, T.SAFETY_STATE, T.SITUATION)


class RunError(RuntimeError):
    """The experiment cannot go on (a service missing from the barrier, a refused reset)."""


@dataclass
class TrialSink:
    """Where a trial's rows go as they happen (the run folder's writers); every callback is optional."""

    trajectory_row: Callable[[TrialSpec, dict], None] = lambda spec, row: None
    step_record: Callable[[dict], None] = lambda record: None
    progress: Callable[[TrialBook], None] = lambda book: None


@dataclass
class RunnerConfig:
    """Time limits of the runner (seconds). None of them affects a trial's result, only when to give up."""

    barrier_timeout_s: float = 30.0  # every service must report the new trial within this
    reset_timeout_s: float = 30.0  # the body's reset (loading another world can take a while)
    stall_timeout_s: float = 30.0  # no new message for this long: the trial is "aborted"
    final_event_timeout_s: float = 10.0  # the LearnerEvent and the final Situation after the last step
    barrier_services: tuple[str, ...] = BARRIER_SERVICES
    #: States in which a service cannot take part in a trial (safety's gate forwards nothing while it
    #: has not seen the learner). A trial starts only once no barrier service reports one, so a state
    #: change that start-up timing decides (safety seeing the learner's token) never falls in a trial.
    not_ready_states: tuple[str, ...] = ("learner_lost",)
    #: The body's liveliness name. It coming back after the reset ends the trial as "aborted": a
    #: restarted body has lost the trial (pose, step); the next trial's reset starts afresh.
    body_service: str = "simulator"


@dataclass
class TrialRunner:
    """Runs trials over ``bus`` (the runner's own Bus, e.g. ``System.bus``)."""

    bus: Any
    config: RunnerConfig = field(default_factory=RunnerConfig)
    clearance_for: Callable[[TrialSpec], Clearance | None] = lambda spec: None

    def __post_init__(self) -> None:
        self._inbox: queue.Queue[BaseModel] = queue.Queue()
        for topic in _FOLLOWED:
            # serial=False: straight from Zenoh's thread into the queue, in arrival order
            self.bus.subscribe(topic, self._inbox.put, serial=False)
        self._liveliness: queue.Queue[tuple[str, bool]] = queue.Queue()
        self._lost: set[str] = set()
        self._current: TrialBook | None = None  # the trial in progress
        self._reset_done = False  # its body was reset
        self._beacon: bool | None = None  # the body has a beacon sensor (_body_has_beacon), once asked
        self.bus.watch_alive(lambda service, alive: self._liveliness.put((service, alive)))

    @property
    def robot(self) -> str:
        return self.bus.robot

    # -- one trial --------------------------------------------------------------------------
    def run_trial(self, spec: TrialSpec, sink: TrialSink | None = None) -> dict:
        """Run trial ``spec.trial`` to its end; returns its trials.jsonl record."""
        sink = sink or TrialSink()
        if spec.beacon and not self._body_has_beacon():
            spec = replace(spec, beacon=False)  # a body without the sensor: sensing must not wait for readings
        book = TrialBook(spec, self.clearance_for(spec))
        t0 = time.monotonic()
        self.wait_ready(spec.trial)
        self.bus.put(T.TRIAL, spec.control(self.robot, "start"))
        reason = "aborted"
        self._current, self._reset_done = book, False
        try:
            self.barrier(spec.trial)
            self.reset(spec)
            self._reset_done = True
            reason = self._follow(book, sink)
        finally:  # also on errors and Ctrl-C: the services must not stay in the trial
            self.bus.put(T.TRIAL, spec.control(self.robot, "end", reason, step=book.steps))
            self._current = None
            for record in book.pop_step_records(force=True):
                sink.step_record(record)
        return book.summary(reason, time.monotonic() - t0)

    def _body_has_beacon(self) -> bool:
        """Whether the body says it has a beacon sensor (WorldInfo.beacon_range_m), asked once; a body that
        does not answer ``body/info`` is taken at the plan's word."""
        if self._beacon is None:
            replies = self.bus.query(T.INFO, Empty(header=Header(robot=self.robot, trial=0, step=0)),
                                     timeout=min(5.0, self.config.reset_timeout_s))
            self._beacon = bool(replies[0].beacon_range_m is not None) if replies else True
        return self._beacon

    # -- services that go away and come back (docs/faults.md) -------------------------------
    def _watch_liveliness(self) -> bool:
        """Handle the liveliness changes seen so far; True if the trial in progress must be aborted.

        A service whose token comes back (restarted, respawned, or its link back) missed the trial's
        start: the runner publishes it again, with ``header.step`` = the step to join at, waits until
        the service reports the trial, and publishes it once more. The others take it for a duplicate
        and resend their last message of the trial, which gives the returning service what it missed;
        duplicates are dropped as always (:meth:`_rejoin`). The body is the exception: after the
        reset, a body that comes back has lost the trial, which is then aborted.
        """
        abort = False
        while True:
            try:
                service, alive = self._liveliness.get_nowait()
            except queue.Empty:
                return abort
            book = self._current
            if not alive:
                if service not in self._lost:
                    log.warning("service %s lost (its liveliness token is gone)%s", service,
                                f" during trial {book.spec.trial} at step {book.steps}" if book else "")
                self._lost.add(service)
                if book is not None:
                    book.services_lost[service] += 1
                continue
            if service not in self._lost:
                continue  # up from the start (the token's history)
            self._lost.discard(service)
            if book is None:
                log.warning("service %s is back", service)
            elif service == self.config.body_service and self._reset_done:
                log.error("trial %d: the body (%s) came back at step %d and has lost the trial: aborting it",
                          book.spec.trial, service, book.steps)
                abort = True
            elif book.terminal is not None:
                log.warning("trial %d: %s is back after the last step; the trial ends", book.spec.trial, service)
            else:
                self._rejoin(book, service)

    def _rejoin(self, book: TrialBook, service: str) -> None:
        """The trial's start twice: once for ``service`` to join, once (after its status says it has)
        for the others to resend their last messages. Samples of different publishers may overtake
        each other, so a resend triggered by the first one could reach ``service`` before the start."""
        step = book.resume_step() if self._reset_done else 0
        trial = book.spec.trial
        log.warning("trial %d: %s is back: the trial's start again, to join at step %d", trial, service, step)
        start = book.spec.control(self.robot, "start", step=step)
        self.bus.put(T.TRIAL, start)
        deadline = time.monotonic() + self.config.barrier_timeout_s
        while time.monotonic() < deadline:
            if any(r.header.trial == trial for r in self._status_of(service, trial, timeout=1.0)):
                break
            time.sleep(0.005)
        else:
            log.warning("trial %d: %s does not report the trial; asking for the resend anyway", trial, service)
        self.bus.put(T.TRIAL, start)

    def _status_of(self, service: str, trial: int, timeout: float) -> list:
        """The replies to ``service``'s status query (ServiceStatus; none if it does not answer)."""
        return self.bus.query(status_topic(service), Empty(header=Header(robot=self.robot, trial=trial, step=0)),
                              timeout=timeout)

    def _poll_status(self, trial: int, why_not: Callable[[list], str | None]) -> dict[str, str]:
        """Query the barrier services' status until ``why_not(replies)`` is None for each, or the barrier
        timeout passes; returns what ``why_not`` last said of those still waited for ({} if none)."""
        deadline = time.monotonic() + self.config.barrier_timeout_s
        pending = {name: "" for name in self.config.barrier_services}
        while True:
            self._watch_liveliness()
            for name in list(pending):
                remaining = deadline - time.monotonic()
                why = why_not(self._status_of(name, trial, timeout=max(0.05, min(1.0, remaining))))
                if why is None:
                    del pending[name]
                else:
                    pending[name] = why
            if not pending or time.monotonic() >= deadline:
                return pending
            time.sleep(0.005)

    def wait_ready(self, trial: int) -> None:
        """Before trial ``trial``'s start: wait until no barrier service reports a not-ready state.

        A service that does not answer is left to the barrier, which names it.
        """
        def why_not(replies: list) -> str | None:
            ready = not replies or replies[0].state not in self.config.not_ready_states
            return None if ready else f"reports {replies[0].state}"

        if waiting := self._poll_status(trial, why_not):
            who = ", ".join(f"{name} {why}" for name, why in waiting.items())
            raise RunError(f"trial {trial}: not ready after {self.config.barrier_timeout_s:g} s: {who}")

    def barrier(self, trial: int) -> None:
        """Wait until every barrier service's status query reports ``trial``; RunError names who did not."""
        def why_not(replies: list) -> str | None:
            if any(r.header.trial == trial for r in replies):
                return None
            return f"reports trial {replies[0].header.trial}" if replies else "no reply"

        if waiting := self._poll_status(trial, why_not):
            who = ", ".join(f"{name} ({why})" for name, why in waiting.items())
            raise RunError(f"trial {trial}: barrier timed out after {self.config.barrier_timeout_s:.0f} s; "
                           f"not at trial {trial}: {who}")

    def reset(self, spec: TrialSpec) -> None:
        replies = self.bus.query(T.RESET, spec.reset_request(self.robot), timeout=self.config.reset_timeout_s)
        if not replies:
            raise RunError(f"trial {spec.trial}: no reply to body/reset within {self.config.reset_timeout_s:.0f} s "
                           "(is the simulator up?)")
        if not all(r.ok for r in replies):
            detail = "; ".join(r.detail for r in replies if not r.ok)
            raise RunError(f"trial {spec.trial}: the body refused the reset: {detail}")

    def _follow(self, book: TrialBook, sink: TrialSink) -> str:
        last_progress = time.monotonic()
        last_step_done_since: float | None = None
        while True:
            reason = book.end_reason()
            if reason is not None:
                return reason
            if self._watch_liveliness():
                return "aborted"
            try:
                msg = self._inbox.get(timeout=0.2)
            except queue.Empty:
                msg = None
            now = time.monotonic()
            if msg is not None and book.offer(msg):
                last_progress = now
                if isinstance(msg, SafetyState) and msg.state == "learner_lost":
                    log.warning("trial %d: safety reports %s (%s)", book.spec.trial, msg.state, msg.detail)
                for row in book.pop_trajectory_rows():
                    sink.trajectory_row(book.spec, row)
                for record in book.pop_step_records():
                    sink.step_record(record)
                sink.progress(book)
            if book.waiting_after_last_step:
                last_step_done_since = last_step_done_since or now
                if now - last_step_done_since > self.config.final_event_timeout_s:
                    log.warning("trial %d: no %s within %.0f s after the last step; ending the trial anyway",
                                book.spec.trial, book.waiting_for(), self.config.final_event_timeout_s)
                    return book.terminal[1]
            if now - last_progress > self.config.stall_timeout_s:
                log.error("trial %d aborted: nothing new for %.0f s at step %d; waiting for %s. Services: %s",
                          book.spec.trial, self.config.stall_timeout_s, book.steps, book.waiting_for(),
                          self.describe_services())
                return "aborted"

    # -- diagnostics ------------------------------------------------------------------------
    def service_status(self, names: Sequence[str]) -> dict[str, dict]:
        """Each service's status (state, trial, received and rejected counters); {} for those that do not answer."""
        out: dict[str, dict] = {}
        for name in names:
            replies = self._status_of(name, 0, timeout=2.0)
            out[name] = ({"state": replies[0].state, "trial": replies[0].header.trial,
                          "received": dict(replies[0].received), "rejected": dict(replies[0].rejected)}
                         if replies else {})
        return out

    def describe_services(self) -> str:
        names = (self.config.body_service, *self.config.barrier_services)
        parts = []
        for name, status in self.service_status(names).items():
            if not status:
                parts.append(f"{name}: no reply")
            else:
                rejected = ", ".join(f"{k}={v}" for k, v in sorted(status["rejected"].items())) or "none"
                parts.append(f"{name}: trial {status['trial']}, state {status['state']}, rejected {rejected}")
        return "; ".join(parts)

    def settle(self, trial: int) -> None:
        """After the last trial's end: a status round trip to each service, so each has handled the end
        (the learner has written its final checkpoint) before the system is stopped."""
        self.barrier(trial)
