"""Running trials: what ``teseo run``, ``teseo eval`` and ``teseo suite`` do.

``plan`` (the experiment: options to trials, executed over Zenoh, its outputs), ``book`` (one trial
book-kept, pure) and ``runner`` (its Zenoh driver), ``launch`` (a robot's services brought up, in
separate processes or one), ``attach`` (trials against services already running), ``runfile`` (a
run's flags from a file), ``greedy_eval`` (a checkpoint's greedy policy from random starts),
``suite_runner`` (the learner or a baseline over worlds x seeds, without Zenoh), and ``seed_runs`` and
``route_diagnosis`` (what the bench scripts share).
"""
