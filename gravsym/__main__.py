"""``python -m gravsym`` is the ``gravsym`` command."""

from .cli import run

if __name__ == "__main__":
    run()
