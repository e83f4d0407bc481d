"""Shared fixtures: one OpenCL runtime for the session, and small tables."""

from __future__ import annotations

import numpy as np
import pytest

from fibertab.tabulate.opencl import Runtime


@pytest.fixture(scope="session")
def runtime() -> Runtime:
    """The default (PoCL) OpenCL device, opened once."""
    return Runtime()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20061234)


@pytest.fixture(scope="session")
def small_spec():
    """A small 5-D hast2006 table spec (12^4 x 5 cells)."""
    from fibertab.tabulate import make_spec

    return make_spec("hast2006", theta_l=12, phi_l=12, theta_v=12, phi_e=12, heights=5)


@pytest.fixture(scope="session")
def small_tab(small_spec, runtime):
    from fibertab.tabulate import tabulate

    return tabulate(small_spec, runtime)


@pytest.fixture(scope="session")
def small_table_path(small_tab, tmp_path_factory):
    """The small table written to an EXR file."""
    from fibertab.io.exrio import write_table

    return write_table(tmp_path_factory.mktemp("tables") / "small.exr", small_tab)


@pytest.fixture
def run():
    """Invoke the ``fibertab`` command line in-process: ``run("export", "-o", path, ...)``."""
    from click.testing import CliRunner

    from fibertab_cli.main import cli

    runner = CliRunner()

    def invoke(*args):
        return runner.invoke(cli, [str(a) for a in args], catch_exceptions=False)

    return invoke
