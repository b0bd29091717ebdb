"""The four nodes of the suite; each module has a ``main`` for ``ros2 run``."""
