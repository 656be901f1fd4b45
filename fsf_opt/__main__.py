"""``python -m fsf_opt`` runs the CLI."""

from fsf_opt._interrupt import exit_at_once

exit_at_once()  # a signal from here on: the one-line stop, no traceback

from fsf_opt.commands.cli import run  # noqa: E402

run()
