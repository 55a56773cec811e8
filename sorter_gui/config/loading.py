"""Loading and saving TOML configuration files: pydantic models validated on load, errors that
name the file, the key and what was expected."""

from __future__ import annotations

import re
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import tomli_w
from pydantic import AfterValidator, BaseModel, ConfigDict, ValidationError
from pydantic_core import InitErrorDetails, PydanticCustomError

from sorter_gui import plugins
from sorter_gui.fileio import atomic_write_text, read_text

M = TypeVar("M", bound=BaseModel)


class ConfigError(ValueError):
    """A configuration file that cannot be used; the message names file, key and expectation."""


class StrictModel(BaseModel):
    """Base for config sections: unknown keys are errors (a typo must not pass silently), and
    so is a number that is not finite (NaN, infinity)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


# the tags of a union a key may take in two shapes: not part of the key's name
_UNION_TAGS = ("{table}", "{name}")


def format_validation_error(source: str, error: ValidationError) -> str:
    lines = []
    for item in error.errors():
        loc = [part for part in item["loc"] if part not in _UNION_TAGS]
        key = ".".join(str(part) for part in loc) or "(top level)"
        got = item.get("input")
        shown = "" if got is None or isinstance(got, dict) else f" (got {got!r})"
        lines.append(f"{source}: key '{key}': {item['msg']}{shown}")
    return "\n".join(lines)


def parse_model(data: Any, model: type[M], source: str) -> M:
    """Validate already-parsed data against ``model``, raising :class:`ConfigError`."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(source, exc)) from None


def load_toml(path: str | Path, model: type[M]) -> M:
    """Read a TOML file and validate it against ``model``."""
    p = Path(path)
    text = read_text(p, "configuration file", ConfigError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        twice = _DECLARED_TWICE.match(str(exc))
        if twice:  # e.g. a part listed twice: name the key
            key = ".".join(re.findall(r"'((?:[^'\\]|\\.)*)'", twice.group(1)))
            raise ConfigError(
                f"{p}: key '{key}': declared twice ({twice.group(2)}); expected each table once"
            ) from None
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return parse_model(data, model, p.name)


_DECLARED_TWICE = re.compile(r"Cannot declare \((.*)\) twice \((at line \d+)")


def save_toml(path: str | Path, config: BaseModel) -> Path:
    """Write ``config`` as TOML atomically (None values are left out, as TOML has no null)."""
    data = config.model_dump(mode="json", exclude_none=True)
    return atomic_write_text(path, tomli_w.dumps(data))


def field_error(loc: tuple[str | int, ...], message: str, value: Any) -> ValidationError:
    """A validation error at ``loc`` (so the message names that key), raised from a model
    validator that checks one key against others."""
    return ValidationError.from_exception_data(
        "geometry",
        [InitErrorDetails(type=PydanticCustomError("geometry", message), loc=loc, input=value)],
    )


def _installed_in(group: plugins.Group) -> Callable[[str], str]:
    def check(name: str) -> str:
        why = plugins.not_installed(group, name)
        if why is not None:
            raise PydanticCustomError("backend", why)
        return name

    return check


# a backend's name as the config gives it, checked against the installed ones (sorter_gui.plugins)
CameraBackendName = Annotated[str, AfterValidator(_installed_in(plugins.CAMERA))]
ArmBackendName = Annotated[str, AfterValidator(_installed_in(plugins.ARM))]
DetectorKind = Annotated[str, AfterValidator(_installed_in(plugins.DETECTOR))]
