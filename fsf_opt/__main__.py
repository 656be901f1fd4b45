"""``python -m fsf_opt`` and the ``fsf-opt`` console script run the CLI.

The stop handlers go in before the CLI's imports, so a signal from the first instruction of
this module on gives the one-line stop (exit 130 or 143), not a traceback.
"""


def main() -> None:
    """The console entry point: install the stop handlers, then import and run the CLI."""
    from fsf_opt._interrupt import exit_at_once

    exit_at_once()  # a signal from here on: the one-line stop, no traceback
    from fsf_opt.commands.cli import run

    run()


if __name__ == "__main__":
    main()
