"""The ``lqrfl`` command line: ``main`` and one module per subcommand."""
