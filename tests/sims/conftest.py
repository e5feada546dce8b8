"""The NMPC tests' fixtures (tests/controller/nmpc/conftest.py: one robot model, one cup, the
home pose) for the NMPC runs on the twin here (test_twin_nmpc.py); a module's own fixture of the
same name wins."""

from tests.controller.nmpc.conftest import cup, home_q, robot  # noqa: F401
