"""``python -m cftlab``: the same command line as the ``cftlab`` script."""

from .cli import main

if __name__ == "__main__":
    main()
