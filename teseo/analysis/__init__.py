"""Reading back and drawing what runs wrote: the run folder's format, plots, tables and metrics.

The lowest layer of :mod:`teseo`: it runs nothing over Zenoh. The run folder (``run_folder``), the
terminal tables (``tables``), the plots of a run (``plots``) and of the docs' figures
(``world_plot``, ``baseline_plots``, ``sensing_plots``, ``sensing_stats``, ``reinforcement_plots``),
free-space geometry for sampled starts (``free_space``), SPL (``navigation_metrics``) and the
suite's per-world table (``suite_tables``).
"""
