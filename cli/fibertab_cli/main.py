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
    Options mean the same in every command that has them (where a command differs, its line says so):
      -o, --output FILE        the file written (export's table, render's figure, plot's PNG, view's image);
                               sweep: -o FOLDER, the folder of the tables and their manifest
      -f, --force              replace an existing output file; sweep has none: it skips the tables
                               its manifest verifies and rewrites the others
      --any-suffix             write an output whose name does not end in its format's suffix
      --force-size             go on although the work needs more memory than is available
      -q, --quiet              no progress on stderr
      -p, --param NAME=VALUE   a model parameter (see `fibertab models`); sweep: -p NAME=V1,V2,...
                               (or START:STOP:COUNT), values of any setting or model parameter
      -n, --exponent N         the specular exponent n of the models
      -H, --height H           the climbing height H in [0, √3] (hast2006)
      -r, --resolution N       samples on every angle axis of a table (export, render's tables)
      --heights N              samples of H of a table
      --theta-l, --phi-l DEG   the light direction in degrees (plot)
      --device SPEC            the OpenCL device (sweep: on every worker)
      --quantity Q             intensity or brdf: what a table holds (export) or a model shows (plot)
      --chunk CELLS            table cells per kernel launch (export; sweep: on the workers)
      --json                   machine-readable output on stdout
      -t, --table FILE         a table to shade with, repeated for several models (render, view)
      -l, --light X,Y,Z        a light direction in view space, x right, y up, z to the viewer (render, view)
      --elevation DEG          the camera's elevation above the torus' plane (render, view)
      --exposure auto|NUMBER   the scale of the shown radiance; auto: the brightest pixel just below white
      --topology MAPPING       H_math on the torus: geometric (MODEL.md §6.2) or linear (render, view)
      --map IMAGE              a greyscale topology map (render, view)
      --map-seed N             the seed of the built-in topology map (render, view)
      --fibres N               fibres around the torus' outer equator (render --closeup, view)
    Counts of an export's axes are --theta-l-samples, --phi-l-samples, --theta-v-samples and
    --phi-e-samples (theta_l_samples … in a sweep plan): theta-l alone is always an angle.
    Errors are one line. Usage errors (what the command line says: an unknown option, a bad
    value, an output name with another format's suffix) exit with 2; everything else, what the
    file system holds included (a missing file or folder, a folder where a file goes, an existing
    output), with 1.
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
from fibertab_cli import view_cmd  # noqa: E402
cli.add_command(view_cmd.command)


def main() -> None:
    cli(prog_name="fibertab")


if __name__ == "__main__":  # pragma: no cover
    main()
