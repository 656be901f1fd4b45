"""``python -m fsf_opt`` runs the CLI."""

import sys

from fsf_opt.commands.cli import main

sys.exit(main())
