"""``fibertab``: export fibre BRDF tables, inspect them, list models and OpenCL devices.

Library errors become ``Error: ...`` with exit code 1; invalid options and values are usage
errors with exit code 2; an interrupted export exits with 130 (Ctrl-C) or 143 (SIGTERM) and
leaves nothing under the output name.
"""

from __future__ import annotations


import click

import fibertab

from fibertab_cli.common import CONTEXT, OneLineErrors


@click.group(cls=OneLineErrors, context_settings=CONTEXT)
@click.version_option(fibertab.__version__, "-V", "--version", prog_name="fibertab")
def cli() -> None:
    """Tabulate fibre shading models (Banks, Poulin–Fournier, Hast varying topology) with OpenCL
    into self-describing OpenEXR tables.

    \b
    fibertab export -o silk.exr            # the varying-topology table, on PoCL
    fibertab info silk.exr                 # what the table holds
    fibertab models                        # the models and their parameters
    fibertab devices                       # the OpenCL devices

    \b
    Options mean the same in every command:
      -o, --output FILE        the file written (export: the table; render: the figure; plot: the PNG)
      -f, --force              replace an existing output file (and write a name with an unusual suffix)
      --force-size             go on although the work needs more memory than is available
      -q, --quiet              no progress on stderr
      -p, --param NAME=VALUE   a model parameter (see `fibertab models`)
      -n, --exponent N         the specular exponent n of the models
      -H, --height H           the climbing height H in [0, √3] (hast2006)
      -r, --resolution N       samples on every angle axis of a table (export, render's tables)
      --heights N              samples of H of a table
      --theta-l, --phi-l DEG   the light direction in degrees (plot)
      --device SPEC            the OpenCL device
    Counts of an export's axes are --theta-l-samples, --phi-l-samples, --theta-v-samples and
    --phi-e-samples. Errors are one line; usage errors exit with 2, other failures with 1.
    """


# Commands that live in modules of their own (their heavy imports stay inside the commands).
# Add one line per module here: cli.add_command(module.command).
from fibertab_cli import export_cmd  # noqa: E402
cli.add_command(export_cmd.command)
from fibertab_cli import info_cmd  # noqa: E402
cli.add_command(info_cmd.info)
cli.add_command(info_cmd.models)
cli.add_command(info_cmd.devices)
from fibertab_cli import render_cmd  # noqa: E402
cli.add_command(render_cmd.command)
from fibertab_cli import validate_cmd  # noqa: E402
cli.add_command(validate_cmd.command)
from fibertab_cli import plot_cmd  # noqa: E402
cli.add_command(plot_cmd.command)
from fibertab_cli import sweep_cmd  # noqa: E402
cli.add_command(sweep_cmd.command)


def main() -> None:
    cli(prog_name="fibertab")


if __name__ == "__main__":  # pragma: no cover
    main()
