"""The loop escape (services/learner/loops.py): back where it was, the reflexes get the next steps."""

from services.learner.loops import LoopEscape


def test_coming_back_starts_an_escape_of_escape_steps_reflex_steps():
    loops = LoopEscape(radius_m=0.25, min_steps=6, escape_steps=3)
    path = [(0.25 * k, 0.0) for k in range(6)] + [(0.1, 0.05)]  # out and straight back to the start
    for xy in path[:-1]:
        loops.watch(xy)
        assert not loops.leads
    loops.watch(path[-1])
    assert loops.leads and loops.left == 3 and loops.visits == [path[-1]]  # the watch starts afresh
    for _ in range(5):
        loops.spend()
    assert not loops.leads and loops.left == 0  # never below zero


def test_a_recent_place_is_not_a_loop():
    loops = LoopEscape(radius_m=0.25, min_steps=6, escape_steps=3)
    for xy in [(0.0, 0.0), (0.2, 0.0), (0.0, 0.0), (0.2, 0.0)]:  # back and forth within 6 steps
        loops.watch(xy)
    assert not loops.leads
