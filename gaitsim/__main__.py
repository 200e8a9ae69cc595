"""``python -m gaitsim``: same as the ``gaitsim`` console script."""

import sys

from gaitsim.app.cli import main

sys.exit(main())
