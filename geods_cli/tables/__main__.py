"""``python -m geods_cli.tables <reproduce|lasa> [key=value ...]``: the table commands without the
``geods`` entry point (same configs, same exit codes: 2 bad input, 1 jobs failed, 130 interrupted)."""

from __future__ import annotations

import os
import sys


def main(argv: list[str]) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    from geods_cli.cli import SWEEP_HINT, compose
    from geods_cli.config import typed
    from geods_cli.errors import ConfigError, GeodsError, RunError
    from geods_cli.tables import COMMANDS

    if not argv or argv[0] not in COMMANDS:
        print(f"usage: python -m geods_cli.tables {{{'|'.join(COMMANDS)}}} [key=value ...]", file=sys.stderr)
        return 2
    command, overrides = argv[0], argv[1:]
    schema, task = COMMANDS[command]
    try:
        run_dir = task(typed(schema, compose(command, overrides)))
    except RunError as err:
        print(f"geods {command}: error: {err}", file=sys.stderr)
        return 1
    except (ConfigError, GeodsError) as err:
        print(f"geods {command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"geods {command}: interrupted{SWEEP_HINT}", file=sys.stderr)
        return 130
    print(run_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
