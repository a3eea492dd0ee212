"""The command that writes a pile's frames for other tools: ``export``."""

from __future__ import annotations

import click

from granclog.export import FORMATS

from .common import State, cli, common_options, echo, granclog_module, nonempty


@cli.command("export")
@click.argument("path", type=click.Path(dir_okay=False))
@click.option("-o", "--out", required=True, type=click.Path(dir_okay=False), callback=nonempty,
              help="The file to write (replaced only if an earlier export wrote it).")
@click.option("--format", "fmt", required=True, type=click.Choice(FORMATS),
              help="Extended XYZ (OVITO), GSD (HOOMD, freud, OVITO) or a LAMMPS text dump.")
@click.option("--frames", default="all", show_default=True, metavar="all|last|S|S0:S1",
              help="The frames: all, the last, the one at step S, or steps S0 to S1 (both included); "
                   "steps are avalanches in a run file, time steps in a replay file.")
@click.option("--avalanche", type=int, default=None, metavar="K",
              help="Replay files: only the frames of replayed avalanche K.")
@common_options
def export_cmd(path, out, fmt, frames, avalanche):
    """Write the snapshots of the run file PATH, or the frames of the replay file PATH
    (`granclog replay`), as extended XYZ, GSD or a LAMMPS dump.

    Per grain: radius, index, displacement since the frame before (dr), moved since
    the measurement began (moved: 1, 0, or -1 where the file cannot tell), left and
    re-deposited since the frame before (redeposited).  The box is Lx by Ly,
    periodic in x only; the floor and the hole are properties of each frame.
    """
    done = granclog_module("export").export(path, out, fmt, frames=frames, avalanche=avalanche,
                                    quiet=State.quiet)
    steps = done.steps
    echo(f"granclog export: {len(steps)} frame{'s' if len(steps) != 1 else ''} "
          f"(steps {steps[0]} .. {steps[-1]}) as {fmt}")
    click.echo(str(done.path))
