"""Driver/runtime tests: the shared fixtures (``fs``, ``make_sim``, ``arm3``, ``mixed2``, the bus-leak
check) live in ``tests/conftest.py``; the small rigs in ``rigs/`` here."""
