"""``python -m hsitool``."""

from hsitool.cli import main

if __name__ == "__main__":
    main()
