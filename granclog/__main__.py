"""``python -m granclog``: the ``granclog`` command line (:func:`granclog.cli.main`).

The stop signals' early handlers come first, before click, numba, h5py or
matplotlib is imported (:func:`granclog.runner.stop.hold`): a Ctrl-C, or a
``kill -INT`` to a run a script started in the background (which inherits SIGINT
as ignored), while they load is not lost; it stops the command with status
128 + signal.
"""


def main() -> None:
    """Hold the stop signals, then run :func:`granclog.cli.main`."""
    from granclog.runner import stop

    stop.hold()
    from granclog.cli import main as cli_main

    cli_main()


if __name__ == "__main__":
    main()
