"""Allow ``python -m cutforce``."""

from cutforce.cli import main

if __name__ == "__main__":
    main()
