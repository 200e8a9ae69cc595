"""``python -m gaitsim``: same as the ``gaitsim`` console script."""

from gaitsim.app.cli import main_entry

main_entry()
