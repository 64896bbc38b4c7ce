"""``python -m smartgym``: the command line (see :mod:`smartgym.cli`)."""

from smartgym.cli import main

if __name__ == "__main__":
    main()
