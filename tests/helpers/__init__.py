"""What the tests make and share, one module each: raw OxIOD files (:mod:`.raw`), a small
lake with baseline estimates in its logs (:mod:`.lakes`), tiny training runs and the lake
they train on (:mod:`.training`), and simulated motion (:mod:`.motion`).

Tests import these from here, never from another test module; ``tests/conftest.py`` holds
only fixtures.
"""
