"""``python -m amphib_rollid.cli``."""

import sys

from amphib_rollid.cli import main

sys.exit(main())
