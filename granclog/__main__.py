"""``python -m granclog``: the ``granclog`` command line (:func:`granclog.cli.main`)."""

from granclog.cli import main

if __name__ == "__main__":
    main()
