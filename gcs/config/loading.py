"""Reading a fleet file: YAML within its limits, ``--set`` overrides, validation into
``FleetConfig`` with one ``ConfigError`` per mistake, the signing key, the region's files."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from gcs.config.base import ConfigError
from gcs.config.fleet import FleetConfig, sigma_problem
from gcs.config.limits import MAX_FLEET_FILE_BYTES, MAX_GEOJSON_TOTAL_BYTES, MAX_YAML_DEPTH, MAX_YAML_NODES
from gcs.config.mavlink import MAX_KEY_FILE_BYTES, SIGNING_ENV


def _read_yaml(path: Path) -> Any:
    source = str(path)
    if not path.exists():
        raise ConfigError(source, None, "no such file")
    if path.is_dir():
        raise ConfigError(source, None, "is a directory, not a fleet file")
    try:  # at most one byte past the limit, whatever it is (a pipe, /dev/zero)
        with path.open("rb") as stream:
            raw = stream.read(MAX_FLEET_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(source, None, f"cannot be read: {exc}") from None
    if len(raw) > MAX_FLEET_FILE_BYTES:
        raise ConfigError(source, None, f"larger than the limit of {MAX_FLEET_FILE_BYTES >> 20} MiB for a fleet file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(source, None, f"cannot be read: {exc}") from None
    data = _parse_yaml(text, source, None)
    if data is None:
        raise ConfigError(source, None, "the file is empty")
    if not isinstance(data, dict):
        raise ConfigError(source, None, f"a fleet file is a mapping of keys, got a {type(data).__name__}")
    _check_size(data, source, None, 0)
    return data


def _parse_yaml(text: str, source: str, key: str | None) -> Any:
    """yaml.safe_load, every failure a ``ConfigError``; ``key``: the override's, if it is one."""
    value = "the value is not valid YAML: " if key is not None else "not valid YAML: "
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        if key is not None:  # an override's value: one line, no position to give
            raise ConfigError(source, key, f"{value}{getattr(exc, 'problem', exc)}") from None
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(source, None, f"YAML syntax error at {where}{problem}") from None
    except RecursionError:
        raise ConfigError(source, key, f"{value}nested too deep (the limit is {MAX_YAML_DEPTH} levels)") from None
    except (ValueError, OverflowError) as exc:  # a date like 2024-13-45, an integer of 5000 digits
        raise ConfigError(source, key, f"{value}a value that cannot be converted: {str(exc).split(';')[0]}") from None


def _check_size(data: Any, source: str, key: str | None, depth: int) -> None:
    """Refuse data that would take pydantic unbounded time: counted as if every YAML alias
    were a copy (safe_load shares them, validation would not), so a "billion laughs" or a
    structure that contains itself stops here, after MAX_YAML_NODES values at most."""
    stack = [(data, depth)]
    count = 0
    while stack:
        node, level = stack.pop()
        count += 1
        if count > MAX_YAML_NODES:
            raise ConfigError(
                source, key, f"more values than the limit of {MAX_YAML_NODES:,} once its YAML aliases are expanded"
            )
        if isinstance(node, dict | list) and level >= MAX_YAML_DEPTH:
            raise ConfigError(
                source, key, f"mappings and lists nested deeper than the limit of {MAX_YAML_DEPTH} levels"
            )
        if isinstance(node, dict):
            stack.extend((v, level + 1) for v in node.values())
        elif isinstance(node, list):
            stack.extend((v, level + 1) for v in node)


def _parse_override(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError("--set", text, "expected KEY=VALUE, e.g. --set controller.k=10")
    parsed = _parse_yaml(value, "--set", key)
    _check_size(parsed, "--set", key, key.count(".") + 1)
    return key, parsed


def _list_index(part: str, items: list[Any]) -> int | None:
    """The list item a key part names (plain decimal digits, in range), or None."""
    if not (part.isascii() and part.isdigit()) or len(part) > 9 or int(part) >= len(items):
        return None
    return int(part)


def apply_override(data: dict[str, Any], key: str, value: Any, source: str) -> None:
    """Set ``data[a][b]... = value`` for the dotted key a.b..., creating mappings on the way."""
    parts = key.split(".")
    node: Any = data
    for depth, part in enumerate(parts[:-1]):
        here = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            index = _list_index(part, node)
            if index is None:
                raise ConfigError(source, key, f"{here}: no list item {part}")
            node = node[index]
        else:
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
        if not isinstance(node, dict | list):
            raise ConfigError(source, key, f"{here} is a value, not a section")
    last = parts[-1]
    if isinstance(node, list):
        index = _list_index(last, node)
        if index is None:
            raise ConfigError(source, key, f"no list item {last}")
        node[index] = value
    else:
        node[last] = value


def _dotted(loc: Sequence[Any]) -> str:
    return ".".join(str(p) for p in loc if not (isinstance(p, str) and p.startswith("function-")))


# What pydantic puts in an error's location to say which alternative of a union failed.
_UNION_TAGS = ("int", "float", "list[str]", "constrained-int", "constrained-float", "list[constrained-str]")


def _explain(error: dict[str, Any]) -> tuple[str, str]:
    loc = [p for p in error.get("loc", ()) if p not in _UNION_TAGS]
    key = _dotted(loc)
    kind = error.get("type", "")
    given = error.get("input")
    msg = str(error.get("msg", "invalid value"))
    msg = msg.removeprefix("Value error, ")
    head = msg.split(": ", 1)[0] if ": " in msg else ""
    if head and " " not in head and (not key or head.startswith(key + ".")):
        key, msg = msg.split(": ", 1)  # a check over a section names its own key first
    if kind == "extra_forbidden":
        return key, f"unknown key {str(loc[-1])!r}"
    if kind == "missing":
        return key, "required key is missing"
    if given is not None and kind not in ("value_error",) and not isinstance(given, dict | list):
        msg = f"{msg} (got {given!r})"
    return key, msg


def _blame(source: str, key: str, overrides: Sequence[str]) -> str:
    """The source, naming the ``--set`` that put the bad value at ``key`` if one did."""
    for override in overrides:
        if key == override or key.startswith(override + ".") or override.startswith(key + "."):
            return f"{source} (--set {override})"
    return source


def validate(data: dict[str, Any], source: str, overrides: Sequence[str] = ()) -> FleetConfig:
    try:
        return FleetConfig.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        # A misspelt key usually explains the missing one: report unknown keys first. Unions
        # report one error per alternative; the first alternative's message is the clearest.
        errors.sort(key=lambda err: err.get("type") != "extra_forbidden")
        key, problem = _explain(errors[0])
        raise ConfigError(_blame(source, key, overrides), key or None, problem) from None


def load_fleet(path: str | Path, overrides: Sequence[str] = ()) -> FleetConfig:
    """Read, override and validate a fleet file; every problem is a ``ConfigError``."""
    path = Path(path)
    data = _read_yaml(path)
    keys = []
    for text in overrides:
        key, value = _parse_override(text)
        apply_override(data, key, value, f"{path} (--set {key})")
        keys.append(key)
    _resolve_region_files(data, path.parent)
    config = validate(data, str(path), keys)
    signing_key(config, _blame(str(path), "mavlink.signing", keys))  # a key that cannot be read: now
    if config.safety.fence.enabled and config.safety.fence.geojson is not None:  # read and checked now
        from gcs.config.regions import build_fence

        build_fence(config, _blame(str(path), "safety.fence.geojson", keys))
    if config.region.polygon is None:  # GeoJSON outlines: read and checked now, not mid-run
        from gcs.config.regions import build_region

        source = _blame(str(path), "region.geojson" if config.region.geojson else "region.frames", keys)
        _check_region_files(config, source)
        motion = build_region(config, config.run.duration, source)
        times = [0.0] + [frame.t for frame in config.region.frames or []]
        problem = sigma_problem(config, max(motion.polygon_at(t)[0].length for t in times))
        if problem is not None:
            raise ConfigError(_blame(str(path), "density.sigma", keys), "density.sigma", problem)
    reshape = config.region.reshape
    if reshape is not None and config.region.polygon is not None:  # a flood that cannot be drawn: now
        import numpy as np  # here, not above: `gcs --version` imports this module too

        from gcs.config.regions import reshaped_polygon

        vertices = np.array(config.region.polygon, dtype=float)
        reshaped_polygon(vertices, reshape.jitter_m, reshape.seed, _blame(str(path), "region.reshape", keys))
    return config


def signing_key(config: FleetConfig, source: str = "fleet file") -> bytes | None:
    """The MAVLink 2 signing key, or None (signing off): from ``mavlink.signing.key_file``, the
    variable ``mavlink.signing.key_env`` names, or else GCS_SIGNING_KEY if set. 64 hex digits are
    the key itself; any other text is a passphrase, and its SHA-256 the key (MAVProxy's rule).
    A key that cannot be read is a ConfigError naming where it was looked for (never the key)."""
    signing = config.mavlink.signing
    if signing.key_file is not None:
        key = "mavlink.signing.key_file"
        path = Path(signing.key_file)
        try:
            if not path.is_file():
                raise ConfigError(source, key, f"{path}: no such file")
            with path.open("rb") as stream:
                raw = stream.read(MAX_KEY_FILE_BYTES + 1)
        except OSError as exc:
            raise ConfigError(source, key, f"{path}: cannot be read ({exc.strerror or exc})") from None
        if len(raw) > MAX_KEY_FILE_BYTES:
            raise ConfigError(source, key, f"{path}: larger than {MAX_KEY_FILE_BYTES} bytes: not a key file")
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ConfigError(source, key, f"{path}: not text (64 hex digits, or a passphrase)") from None
    else:
        import os

        name = signing.key_env or SIGNING_ENV
        text = os.environ.get(name, "")
        if not text:
            if signing.key_env is None:
                return None
            raise ConfigError(source, "mavlink.signing.key_env", f"the environment variable {name} is not set")
        key = "mavlink.signing.key_env"
    text = text.strip()
    if not text:
        raise ConfigError(source, key, "the signing key is empty")
    if len(text) == 64 and all(c in "0123456789abcdefABCDEF" for c in text):
        return bytes.fromhex(text)
    import hashlib

    return hashlib.sha256(text.encode("utf-8")).digest()


def _check_region_files(config: FleetConfig, source: str) -> None:
    """region.frames' files together within MAX_GEOJSON_TOTAL_BYTES (each file's own limit, and
    what is not a regular file, are for the reader: gcs.coverage.geojson)."""
    total = 0
    for frame in config.region.frames or []:
        try:
            total += Path(frame.geojson).stat().st_size  # a device's is 0: the reader refuses it
        except (OSError, ValueError):  # missing, or a NUL in the path: reported by the reader
            continue
    if total > MAX_GEOJSON_TOTAL_BYTES:
        raise ConfigError(
            source,
            "region.frames",
            f"the outlines' files are {total / 2**20:.0f} MiB together, more than the limit of"
            f" {MAX_GEOJSON_TOTAL_BYTES >> 20} MiB",
        )


def _resolve_region_files(data: dict[str, Any], base: Path) -> None:
    """GeoJSON paths in the region section and the fence's (and the signing key's file) are
    relative to the fleet file's directory."""
    signing = data.get("mavlink", {}).get("signing") if isinstance(data.get("mavlink"), dict) else None
    if isinstance(signing, dict) and isinstance(signing.get("key_file"), str):
        signing["key_file"] = str(base / Path(signing["key_file"]).expanduser())
    safety = data.get("safety")
    fence = safety.get("fence") if isinstance(safety, dict) else None
    if isinstance(fence, dict) and isinstance(fence.get("geojson"), str):
        fence["geojson"] = str(base / Path(fence["geojson"]).expanduser())
    region = data.get("region")
    if not isinstance(region, dict):
        return
    if isinstance(region.get("geojson"), str):
        region["geojson"] = str(base / Path(region["geojson"]).expanduser())
    frames = region.get("frames")
    for item in frames if isinstance(frames, list) else []:  # anything else: the schema says what is wrong
        if isinstance(item, dict) and isinstance(item.get("geojson"), str):
            item["geojson"] = str(base / Path(item["geojson"]).expanduser())


def dump_fleet(config: FleetConfig) -> str:
    """The effective configuration as YAML (what a run actually used)."""
    return yaml.safe_dump(config.model_dump(mode="json", by_alias=True), sort_keys=False)
