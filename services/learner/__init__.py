"""The learner service: TESEO's network of exemplars and modules, its reflexes and its learning rules.

``core`` (:class:`Learner`, one control step: sections IV-VI of the paper), ``network`` (exemplars and
modules), ``reflexes`` (the basic reflexes, section III), ``config`` (every constant), and the
mechanisms of ours, each in its own module: ``boundary`` (never trapped), ``loops`` (the loop escape),
``shortcuts`` (the paper's first skill), ``echoes`` (echo memory). ``checkpoint`` saves the network;
``node`` is the Zenoh adapter. docs/learner.md maps each to the paper.
"""
