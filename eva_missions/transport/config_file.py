"""Zenoh settings from a file (``--zenoh-config FILE``, default ``$EVA_ZENOH_CONFIG``).

A deployment across machines needs what Eva's loopback defaults leave out: TLS
certificates, a user and password (or a user dictionary, on a router) and access control.
The file holds zenoh's own settings (JSON5, as zenoh's ``DEFAULT_CONFIG.json5``), merged
over Eva's defaults (``session.session_config``); ``docs/deployment.md`` shows one for each
role. What the file may not say: the endpoints (``listen``/``connect`` come from the
command line, so that a file never opens a listener nobody asked for).

Paths in the file (certificates, keys, the user dictionary) are relative to the file's
folder. Every error is one line (``ZenohConfigError``) that names the file and the
setting, and never shows a password or a key.
"""

from __future__ import annotations

import argparse
import copy
import os
import re
from pathlib import Path
from typing import Any

from eva_missions.transport import json5

ENV_VAR = "EVA_ZENOH_CONFIG"
MAX_FILE_BYTES = 1_000_000
# Settings that name files zenoh reads (resolved against the config file's folder).
FILE_SETTINGS = (
    ("transport", "link", "tls", "root_ca_certificate"),
    ("transport", "link", "tls", "listen_private_key"),
    ("transport", "link", "tls", "listen_certificate"),
    ("transport", "link", "tls", "connect_private_key"),
    ("transport", "link", "tls", "connect_certificate"),
    ("transport", "auth", "usrpwd", "dictionary_file"),
)
# Settings whose values are secrets: never printed, and wiped from zenoh's error texts.
_SECRET_NAME = re.compile(r"password|private_key_base64|secret", re.IGNORECASE)
_STRING_SETTINGS = (
    ("mode",),
    ("transport", "auth", "usrpwd", "user"),
    ("transport", "auth", "usrpwd", "password"),
)


class ZenohConfigError(ValueError):
    """A zenoh settings file that cannot be used; the message is one line."""


class ZenohSettings:
    """The settings of one file, checked; ``values`` is the nested dictionary."""

    def __init__(self, path: str, values: dict[str, Any]) -> None:
        self.path = path
        self.values = values
        self.secrets = sorted(_secret_values(values), key=len, reverse=True)

    def get(self, *keys: str) -> Any:
        """The value at ``keys`` (``get("transport", "auth", "usrpwd", "user")``), or None."""
        return _lookup(self.values, keys)

    @property
    def mode(self) -> str | None:
        mode = self.get("mode")
        return mode if isinstance(mode, str) else None

    @property
    def authenticates(self) -> bool:
        """Whether links to a listener of this session must authenticate (a user
        dictionary, or TLS with client certificates)."""
        return bool(self.get("transport", "auth", "usrpwd", "dictionary_file")) or bool(
            self.get("transport", "link", "tls", "enable_mtls")
        )

    def redact(self, text: str) -> str:
        """``text`` with every secret of the file replaced by ``***``."""
        for secret in self.secrets:
            text = text.replace(secret, "***")
        return text


def add_zenoh_config_argument(parser: argparse.ArgumentParser) -> None:
    """``--zenoh-config FILE`` on a command that opens zenoh sessions."""
    parser.add_argument(
        "--zenoh-config",
        default=None,
        metavar="FILE",
        help="zenoh settings (JSON5) over Eva's defaults: TLS, user and password, access "
        f"control, client mode (docs/deployment.md); default ${ENV_VAR}",
    )


def resolve_path(option: str | None) -> str | None:
    """``--zenoh-config``, else ``$EVA_ZENOH_CONFIG``, else None (Eva's defaults)."""
    return option or os.environ.get(ENV_VAR) or None


def load(path: str) -> ZenohSettings:
    """Read and check a settings file; raise ZenohConfigError (one line) if unusable."""
    where = f"--zenoh-config {path}"
    file = Path(path)
    try:
        with file.open("rb") as stream:
            data = stream.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ZenohConfigError(f"{where}: no such file") from None
    except IsADirectoryError:
        raise ZenohConfigError(f"{where}: is a folder, not a file") from None
    except OSError as exc:
        raise ZenohConfigError(f"{where}: cannot read it ({exc.strerror})") from None
    if len(data) > MAX_FILE_BYTES:
        raise ZenohConfigError(f"{where}: larger than {MAX_FILE_BYTES} bytes")
    try:
        values = json5.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise ZenohConfigError(f"{where}: not UTF-8 text") from None
    except json5.JSON5Error as exc:
        raise ZenohConfigError(f"{where}: {exc}") from None
    if not isinstance(values, dict):
        raise ZenohConfigError(f"{where}: expected an object {{...}} of zenoh settings")
    for section in ("listen", "connect"):
        if isinstance(values.get(section), dict) and "endpoints" in values[section]:
            raise ZenohConfigError(
                f"{where}: {section}/endpoints: give endpoints on the command line "
                f"(--{section}), not in the file"
            )
    for keys in _STRING_SETTINGS:
        value = _lookup(values, keys)
        if value is not None and not isinstance(value, str):
            raise ZenohConfigError(f"{where}: {'/'.join(keys)} must be a string")
    folder = file.resolve().parent
    for keys in FILE_SETTINGS:
        value = _lookup(values, keys)
        if value is None:
            continue
        if not isinstance(value, str) or not value:
            raise ZenohConfigError(f"{where}: {'/'.join(keys)} must be a file name")
        target = (folder / Path(value).expanduser()).resolve()
        try:
            with target.open("rb"):
                pass
        except OSError as exc:
            reason = "no such file" if isinstance(exc, FileNotFoundError) else exc.strerror
            raise ZenohConfigError(
                f"{where}: {'/'.join(keys)}: cannot read {target} ({reason})"
            ) from None
        _store(values, keys, str(target))
    return ZenohSettings(str(path), values)


def merge(base: dict[str, Any], overlay: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``overlay`` over it: objects merge key by key, anything else replaces."""
    result = copy.deepcopy(base)
    for key, value in overlay.items():
        if isinstance(value, dict) and isinstance(result.get(key), dict):
            result[key] = merge(result[key], value)
        else:
            result[key] = copy.deepcopy(value)
    return result


def _lookup(values: dict[str, Any], keys: tuple[str, ...]) -> Any:
    node: Any = values
    for key in keys:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return node


def _store(values: dict[str, Any], keys: tuple[str, ...], value: Any) -> None:
    node = values
    for key in keys[:-1]:
        node = node[key]
    node[keys[-1]] = value


def _secret_values(node: Any, secret: bool = False) -> set[str]:
    """The text of every value under a key that names a secret (password, private key)."""
    found: set[str] = set()
    if isinstance(node, dict):
        for key, value in node.items():
            found |= _secret_values(value, secret or bool(_SECRET_NAME.search(str(key))))
    elif isinstance(node, list):
        for value in node:
            found |= _secret_values(value, secret)
    elif secret and node is not None and str(node):
        found.add(str(node))
    return found
