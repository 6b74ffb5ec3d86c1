"""`python -m lirl_ros` is the `lirl` command."""

import sys

from lirl_ros.cli import main

sys.exit(main())
