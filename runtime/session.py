"""Zenoh session configuration from the bundled profiles (``runtime/deploy/*.json5``; ``deploy/`` links them).

A profile is a Zenoh configuration file. ``load_config`` reads one by name
(``local`` -> ``local.json5`` among the package data, found with :mod:`importlib.resources`, so an
installed wheel finds them as a checkout does) or by path and lets the caller replace
the mode and the endpoints, e.g. to use a free port chosen with :func:`free_port`.
Multicast scouting is always forced off: endpoints are explicit.

A profile may name environment variables as ``${NAME}`` (or ``${NAME:-default}``), e.g. the
folder of the TLS certificates, ``${TESEO_CERTS}/ca.pem`` (docs/deploy.md); an unset
variable without a default is an error that names it.
"""

from __future__ import annotations

import json
import os
import re
import socket
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

import zenoh

#: The bundled profiles (package data of ``runtime``): a real folder for a checkout, a wheel or an
#: editable install alike, since setuptools installs package data as files (never zipped).
DEPLOY_DIR = Path(str(resources.files("runtime") / "deploy"))


def profile_names() -> list[str]:
    """The bundled profiles' names (``local``, ``onboard``, ...)."""
    return sorted(p.name.removesuffix(".json5") for p in DEPLOY_DIR.iterdir() if p.name.endswith(".json5"))


def profile_path(profile: str | Path) -> Path:
    """``local`` -> the bundled ``local.json5``; an existing path is returned as is."""
    path = Path(profile)
    if path.suffix == ".json5" or path.exists():
        if not path.exists():
            raise FileNotFoundError(f"Zenoh profile {path} does not exist")
        return path
    candidate = DEPLOY_DIR / f"{profile}.json5"
    if not candidate.is_file():
        raise FileNotFoundError(f"no Zenoh profile named {profile!r}; known: {', '.join(profile_names())}")
    return candidate


_ENV_REF = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)(?::-([^}]*))?\}")


def expand_env(text: str, source: str = "profile", env: dict[str, str] | None = None) -> str:
    """Replace every ``${NAME}`` / ``${NAME:-default}`` in ``text``; KeyError names an unset variable."""
    environ: Mapping[str, str] = os.environ if env is None else env

    def value(match: re.Match) -> str:
        name, default = match.group(1), match.group(2)
        if name in environ and environ[name] != "":
            return environ[name]
        if default is not None:
            return default
        raise KeyError(f"{source} needs the environment variable {name} (see docs/deploy.md)")

    return _ENV_REF.sub(value, text)


def load_config(profile: str | Path = "local", *, mode: str | None = None,
                listen: list[str] | None = None, connect: list[str] | None = None) -> zenoh.Config:
    path = profile_path(profile)
    text = path.read_text()
    if "${" in text:
        try:
            config = zenoh.Config.from_json5(expand_env(text, f"Zenoh profile {path}"))
        except KeyError as exc:
            raise FileNotFoundError(exc.args[0]) from None  # callers report a bad profile this way
    else:
        config = zenoh.Config.from_file(str(path))
    if mode is not None:
        config.insert_json5("mode", json.dumps(mode))
    if listen is not None:
        config.insert_json5("listen/endpoints", json.dumps(listen))
    if connect is not None:
        config.insert_json5("connect/endpoints", json.dumps(connect))
    config.insert_json5("scouting/multicast/enabled", "false")
    return config


def loopback_endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def isolated_config() -> zenoh.Config:
    """A peer session that neither listens nor connects: for everything-in-one-process runs and tests."""
    return zenoh.Config.from_json5(json.dumps({
        "mode": "peer",
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }))
