"""``python -m granclog.cli``: the same as ``granclog`` (:func:`granclog.cli.main`)."""

from granclog.cli import main

if __name__ == "__main__":  # pragma: no cover
    main()
