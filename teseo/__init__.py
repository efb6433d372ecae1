"""TESEO, Millán's reinforcement-learning navigator, as Zenoh-distributed services.

This package is what sits above the services (``runtime < schemas < services < teseo``):

* :mod:`teseo.cli` and :mod:`teseo.commands`: the ``teseo`` command, one module per subcommand;
* :mod:`teseo.experiment`: running trials (the plan, the trial book and its Zenoh runner, bringing up
  a robot's services, the suite, the greedy evaluation);
* :mod:`teseo.tools`: record, replay, export, conformance, fuzzing, the Foxglove views;
* :mod:`teseo.analysis`: reading run folders back, plots, tables and metrics;
* :mod:`teseo.gym`: the Gymnasium environments (``import teseo.gym`` registers them).

Importing ``teseo`` loads none of them (no gymnasium, no matplotlib until used).
"""

__version__ = "0.1.0"
