"""`python -m text2behaviour.cli` = `t2b`."""

from text2behaviour.cli import main

if __name__ == "__main__":  # pragma: no cover
    main()
