"""``teseo run``'s progress: tqdm bars and a table with a header on a terminal, plain lines elsewhere."""

from __future__ import annotations

import io
import logging

from test_experiment import _spec, _trial

from teseo.experiment.book import TrialBook
from teseo.experiment.plan import TRIAL_TABLE, Progress, trial_line


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _two_trials(progress: Progress) -> list[dict]:
    records = []
    for t in (1, 2):
        book = TrialBook(_spec(max_steps=10, trial=t))
        for msg in _trial(t, steps=3):
            book.offer(msg)
            progress.step(book)
        records.append(book.summary("goal", 0.5))
        progress.trial_done(records[-1])
    progress.close()
    return records


def test_on_a_terminal_the_trials_have_bars_and_an_aligned_table_with_one_header():
    out = Terminal()
    _two_trials(Progress(2, out=out, err=out))
    text = out.getvalue()
    assert text.count(TRIAL_TABLE.header()) == 1
    assert "trials:" in text and "2/2" in text and "trial 2:" in text and "path 0.76 m" in text  # both bars
    shown = [line.split("\r")[-1] for line in text.split("\n")]  # what stays on screen of each line
    rows = [line for line in shown if line.lstrip().startswith(("1 ", "2 "))]
    assert len(rows) == 2 and len({len(r) for r in rows}) == 1  # one row per trial, aligned
    header = TRIAL_TABLE.header()
    assert rows[0].index("goal") == header.index("reason")


def test_off_a_terminal_plain_lines_only_and_no_bar():
    out, err = io.StringIO(), io.StringIO()
    records = _two_trials(Progress(2, out=out, err=err, every=2))
    assert out.getvalue() == "".join(trial_line(r, 2) + "\n" for r in records)
    assert "\r" not in out.getvalue() + err.getvalue() and "\x1b" not in err.getvalue()


def test_log_lines_go_through_tqdm_on_a_terminal_so_no_bar_breaks():
    import sys

    from tqdm.contrib.logging import _TqdmLoggingHandler

    root, console = logging.getLogger(), logging.StreamHandler(sys.stderr)  # what teseo's logging sets up
    root.addHandler(console)
    try:
        with Progress(1, out=Terminal()).logging():
            assert any(isinstance(h, _TqdmLoggingHandler) for h in root.handlers) and console not in root.handlers
        assert console in root.handlers
        with Progress(1, out=io.StringIO()).logging():
            assert console in root.handlers
    finally:
        root.removeHandler(console)
