"""Locating and loading the package's configuration files (``config/*.yaml``).

The files are installed to ``share/ur5e_impulse_twin/config`` (ament_python and
pip alike); in a source checkout or editable install they sit next to the
package. YAML is read with :func:`safe_yaml` only: yaml's SafeLoader (no object
construction) refusing aliases (no "billion laughs": a few hundred bytes of
``*name`` references that expand to gigabytes when the data is printed or walked).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from .errors import ModelError

PACKAGE = "ur5e_impulse_twin"
ENV_CONFIG_DIR = "UR5E_TWIN_CONFIG_DIR"


def config_dir() -> Path:
    """The directory holding the package's ``config/*.yaml`` files.

    Order: ``$UR5E_TWIN_CONFIG_DIR``; the source tree next to the package; an
    installed ``share/ur5e_impulse_twin/config`` above the package (colcon
    install or pip prefix).
    """
    override = os.environ.get(ENV_CONFIG_DIR)
    if override:
        return Path(override)
    here = Path(__file__).resolve().parent.parent  # .../ur5e_impulse_twin
    source = here.parent / "config"
    if (source / "ur5e.yaml").is_file():
        return source
    for parent in here.parents:
        candidate = parent / "share" / PACKAGE / "config"
        if (candidate / "ur5e.yaml").is_file():
            return candidate
    raise ModelError(
        f"cannot find the {PACKAGE} config directory (looked next to {here} and in share/{PACKAGE}/config "
        f"above it); set {ENV_CONFIG_DIR}"
    )


def bags_dir() -> Path:
    """The bundled bags: next to the package in a checkout, else ``share/ur5e_impulse_twin/bags``."""
    here = Path(__file__).resolve().parent.parent
    source = here.parent / "bags"
    if source.is_dir():
        return source
    for parent in here.parents:
        candidate = parent / "share" / PACKAGE / "bags"
        if candidate.is_dir():
            return candidate
    raise ModelError(f"cannot find the bundled bags (looked for {source} and share/{PACKAGE}/bags)")


class SafeNoAliasLoader(yaml.SafeLoader):
    """yaml's SafeLoader (plain data only, no Python tags) that refuses aliases (``*name``).

    Neither rosbag2 nor the package's config files use anchors and aliases; an
    alias in untrusted input is refused before it can be expanded.
    """

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        if self.check_event(yaml.AliasEvent):
            event: yaml.AliasEvent = self.peek_event()  # type: ignore[no-untyped-call]
            mark = event.start_mark if isinstance(event.start_mark, yaml.error.Mark) else None
            raise yaml.composer.ComposerError(None, None, f"aliases are not accepted (*{event.anchor})", mark)
        return super().compose_node(parent, index)


def safe_yaml(text: str) -> Any:
    """Parse one YAML document as plain data (:class:`SafeNoAliasLoader`).

    Raises yaml.YAMLError on bad YAML (a Python tag, an alias included),
    ValueError on impossible values (dates, integers beyond Python's digit
    limit) and RecursionError on nesting too deep.
    """
    loader = SafeNoAliasLoader(text)  # what yaml.load does, with this loader and no other
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def load_yaml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a YAML mapping with :func:`safe_yaml`; raise ModelError naming the file if it is not one."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ModelError(f"cannot read {p}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ModelError(f"{p} is not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    try:
        data = safe_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise ModelError(f"{p} is not valid YAML: {problem}{where}") from None
    except (ValueError, RecursionError) as exc:  # impossible dates, huge integers; nesting too deep
        raise ModelError(f"{p} is not valid YAML: {' '.join(str(exc).split())[:200]}") from None
    if not isinstance(data, dict):
        raise ModelError(f"{p} must hold a YAML mapping at top level (got {type(data).__name__})")
    return data


def load_config(name: str) -> dict[str, Any]:
    """Load ``config/<name>`` (``name`` with or without ``.yaml``) from :func:`config_dir`."""
    filename = name if name.endswith((".yaml", ".yml")) else f"{name}.yaml"
    return load_yaml(config_dir() / filename)
