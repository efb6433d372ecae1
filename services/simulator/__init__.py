"""The simulator service: a Nomad-200-like body in pybullet, and the worlds it runs in.

``core`` (:class:`Body`: steer-then-translate steps, dead reckoning, the sensors and their noise),
``scene`` (pybullet: the rangers' rays), ``geometry`` (the exact 2-D contact model), ``beacon`` (the
goal beacon), ``readings`` (the body's readings as messages), ``config`` (every constant), ``world``
(the world file format), ``worldgen`` and ``suites`` (generated and bundled worlds), ``oracle`` (the
shortest collision-free path on the known map), ``contract`` (what any body, simulated or hardware,
must publish), ``listing`` (what ``teseo worlds`` and ``teseo oracle`` print); ``node`` is the Zenoh
adapter.
"""
