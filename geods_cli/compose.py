"""A command's configuration: ``conf/<command>.yaml`` composed with Hydra overrides.

:func:`compose` gives the resolved DictConfig and reports every Hydra/OmegaConf problem as one
:class:`~geods_cli.errors.ConfigError` line; :func:`compose_typed` validates it into a typed
config (:func:`geods_cli.config.typed`). Hydra is imported on first use.
"""

from __future__ import annotations

from pathlib import Path

from geods_cli.config import typed
from geods_cli.errors import ConfigError

__all__ = ["CONF_DIR", "compose", "compose_typed"]

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
"""The Hydra config folder: ``conf/<command>.yaml`` per command."""


def _one_line(err: Exception) -> str:
    lines = [ln.strip() for ln in str(err).strip().splitlines() if ln.strip()]
    return "; ".join(lines[:2]) if lines else type(err).__name__


def _quoting_hint(overrides: list[str]) -> str:
    """How to quote the first override Hydra's grammar cannot read ('' when each reads alone).

    A value holding a space the shell split off (``dataset=my`` ``demos/x``) is joined back; a
    value with characters the grammar reserves (``~ ( ) [ ] { } , ' " \\`` and others) needs quotes
    inside the argument: ``'dataset="my demos/x"'``."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    parser = OverridesParser.create()
    for i, override in enumerate(overrides):
        try:
            parser.parse_override(override)
        except HydraException:
            pass
        else:
            continue
        if "=" not in override:  # the shell split a value at a space: join it back to its key's
            start = next((j for j in range(i - 1, -1, -1) if "=" in overrides[j]), None)
            if start is None:
                return ""
            end = next((j for j in range(i, len(overrides)) if "=" in overrides[j]), len(overrides))
            override = " ".join(overrides[start:end])
        key, value = override.split("=", 1)
        if '"' in value:
            return ""
        return f"quote a value with spaces or characters such as ~ ( ) , inside the argument: '{key}=\"{value}\"'"
    return ""


def compose(command: str, overrides: list[str]):
    """The resolved config of ``command`` with ``overrides`` (a DictConfig)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name=command):
            return hydra_compose(config_name=command, overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as err:
        msg = _one_line(err)
        if "not in struct" in msg or "Could not override" in msg:
            key = msg.split("'")[1] if "'" in msg else msg
            raise ConfigError(
                f"unknown config key '{key}' for geods {command}; see conf/{command}.yaml "
                "(add keys with +key=value only if you know why)"
            ) from None
        hint = _quoting_hint(list(overrides))
        raise ConfigError(f"bad arguments for geods {command}: {msg}" + (f"; {hint}" if hint else "")) from None


def compose_typed(schema: type, command: str, overrides: list[str]):
    """``conf/<command>.yaml`` with ``overrides``, validated into ``schema`` (a config dataclass)."""
    return typed(schema, compose(command, overrides))
