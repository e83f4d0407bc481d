"""``fibertab validate FILE``: how well a table reproduces the model it names."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from fibertab.errors import FibertabError
from fibertab_cli.common import CONTEXT, Phases, fail


@click.command("validate", context_settings=CONTEXT)
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--points", type=click.IntRange(1, 10**8), default=20000, show_default=True,
              help="Random points between the samples (uniform over the axes' domains).")
@click.option("--samples", type=click.IntRange(0, 10**8), default=2000, show_default=True,
              help="Random cells of the grid checked against the model (its corners are always checked).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the random points.")
@click.option("--tolerance", type=click.FloatRange(0, 1, min_open=True, max_open=True), default=None,
              help="Largest error at the samples, as a fraction of the channel's peak "
                   "[default: 1e-4 for float tables, 2e-3 for half].")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
def command(file: Path, points: int, samples: int, seed: int, tolerance: float | None, as_json: bool,
            quiet: bool) -> None:
    """Re-evaluate the model named in FILE (the float64 reference, with the header's parameters)
    at the table's samples and at random points between them, and report for each channel the
    maximum and RMS error, absolute and relative to the channel's peak, with the worst inputs.

    Exits with 1 when the table does not match its own header at the sample points (its pixels
    are not the model's values there, within --tolerance).
    """
    from fibertab.io.exrio import read_header
    from fibertab.tabulate.validate import validate

    try:
        read_header(file)  # a missing, foreign or damaged file is refused before any progress shows
        report = Phases(quiet).run(
            f"validating {file}: {points} random points and {samples} samples against the model",
            lambda: validate(file, points=points, samples=samples, seed=seed, tolerance=tolerance))
    except FibertabError as exc:
        raise fail(exc) from None
    if as_json:
        click.echo(json.dumps(report.to_json(), indent=2, ensure_ascii=False))
    else:
        for line in report.lines():
            click.echo(line)
    if not report.matches_header:
        click.echo(f"Error: '{file}' does not match its own header at the sample points: "
                   + "; ".join(report.mismatches()), err=True)
        sys.exit(1)
