"""``python -m fsf_opt`` runs the CLI."""

from fsf_opt.commands.cli import run

run()
