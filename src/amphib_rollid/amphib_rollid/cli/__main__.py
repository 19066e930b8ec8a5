"""``python -m amphib_rollid.cli`` (same as the installed ``rollid``)."""

import sys

from amphib_rollid.cli import main

if __name__ == '__main__':
    sys.exit(main())
