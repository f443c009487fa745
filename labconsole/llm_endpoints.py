"""The model endpoints a run may name, the bundled ones it serves, and its cassette.

An endpoint config names one OpenAI-compatible model: its base URL, the model name, and the
environment variable that holds its key (never the key itself). ``reproduce --models NAME,...``
and the docs' recipe for the paper's backbone table read them from a small TOML file
(``--models-file``, else ``$LABCONSOLE_MODELS``, else ``~/.config/labconsole/models.toml``)::

    [models.deepseek]
    base_url = "https://api.deepseek.com/v1"
    model = "deepseek-chat"
    api_key_env = "DEEPSEEK_API_KEY"

    [models.claude]
    base_url = "https://openrouter.ai/api/v1"
    model = "anthropic/claude-sonnet-4"
    api_key_env = "OPENROUTER_API_KEY"
    context_tokens = 16000          # optional: mode, response_format, context_tokens,
    timeout_s = 120                 # max_tokens, timeout_s (the LLM policy's settings)

``smollm2`` and ``gemma3`` are built in: the bundled local models, served on 127.0.0.1 for the
run by the same code as ``labconsole llm serve`` (``agents.policies.local_model``), asked in JSON
mode with the reply constrained to the action schemas (llama.cpp enforces it). A file may
redefine them.
"""

from __future__ import annotations

import os
import re
import tomllib
from contextlib import ExitStack, contextmanager
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Iterator

ENV_MODELS_FILE = "LABCONSOLE_MODELS"
#: The settings an endpoint may give, beside ``base_url``, ``model``, ``api_key_env``, ``local``.
POLICY_SETTINGS = ("mode", "response_format", "context_tokens", "max_tokens", "timeout_s")
_ENV_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class EndpointError(ValueError):
    """An endpoint config that cannot be used; the message names the file, the entry and the fix."""


@dataclass(frozen=True)
class Endpoint:
    """One model: where it is served, what it is called there, where its key is.

    ``local`` names a bundled model (``smollm2``, ``gemma3``) that the run serves itself; its
    ``base_url`` is None until then.
    """

    name: str
    model: str
    base_url: str | None = None
    api_key_env: str = ""
    local: str | None = None
    mode: str = "auto"
    response_format: str = "json_object"
    context_tokens: int = 4096
    max_tokens: int = 200
    timeout_s: float = 60.0

    def policy_options(self) -> dict[str, Any]:
        """The LLM policy's settings (``RunSpec.llm``), the key read from ``api_key_env`` now."""
        if self.base_url is None:
            raise EndpointError(f"model {self.name!r} is a local model that is not being served; serve it first (served())")
        return {"base_url": self.base_url, "model": self.model, "api_key": os.environ.get(self.api_key_env, "") if self.api_key_env else "",
                "timeout_s": float(self.timeout_s), "mode": self.mode, "response_format": self.response_format,
                "context_tokens": int(self.context_tokens), "max_tokens": int(self.max_tokens)}

    def to_dict(self) -> dict[str, Any]:
        """What a report says about the endpoint (no key: only the variable's name)."""
        return asdict(self)


#: The bundled models: an action constrained to the schemas is 40-60 tokens (96 leaves room for
#: the intent); on two loaded cores they generate ~1 token/s, so a request may take minutes.
BUILTIN: dict[str, Endpoint] = {
    name: Endpoint(name, name, local=name, mode="json", response_format="json_schema", context_tokens=4096, max_tokens=96, timeout_s=600.0)
    for name in ("smollm2", "gemma3")
}


def default_file() -> Path:
    """``$LABCONSOLE_MODELS``, else ``$XDG_CONFIG_HOME/labconsole/models.toml`` (``~/.config``)."""
    if os.environ.get(ENV_MODELS_FILE):
        return Path(os.environ[ENV_MODELS_FILE])
    return Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config") / "labconsole" / "models.toml"


def load_endpoints(path: str | Path | None = None) -> dict[str, Endpoint]:
    """The built-in endpoints and those of the TOML file (``default_file()`` when None; a
    missing default file is no error, a missing named one is).

    Raises:
        EndpointError: unreadable TOML, or an entry with an unknown key, a wrong type, a base
            URL that is not http(s), or a key where its variable's name belongs.
    """
    p = Path(path) if path is not None else default_file()
    out = dict(BUILTIN)
    if not p.exists():
        if path is not None:
            raise EndpointError(f"the models file {p} does not exist (docs/agents.md shows one)")
        return out
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise EndpointError(f"{p} is not a readable TOML file: {exc}") from None
    models = doc.get("models", {})
    if not isinstance(models, dict) or set(doc) - {"models"}:
        raise EndpointError(f"{p}: put each model in a [models.NAME] table (found {', '.join(sorted(set(doc) - {'models'})) or 'models = ...'})")
    for name, entry in models.items():
        out[name] = _endpoint(p, name, entry, out.get(name))
    return out


def _endpoint(path: Path, name: str, entry: Any, base: Endpoint | None) -> Endpoint:
    where = f"{path}: [models.{name}]"
    if not isinstance(entry, dict):
        raise EndpointError(f"{where} must be a table of settings")
    known = {"base_url", "model", "api_key_env", "local", *POLICY_SETTINGS}
    unknown = sorted(set(entry) - known)
    if unknown:
        raise EndpointError(f"{where}: unknown setting(s) {', '.join(unknown)}; use {', '.join(sorted(known))}")
    for key in ("base_url", "model", "api_key_env", "local", "mode", "response_format"):
        if key in entry and not isinstance(entry[key], str):
            raise EndpointError(f"{where}: {key} must be a string")
    for key in ("context_tokens", "max_tokens", "timeout_s"):
        if key in entry and (isinstance(entry[key], bool) or not isinstance(entry[key], (int, float)) or entry[key] <= 0):
            raise EndpointError(f"{where}: {key} must be a positive number")
    env = entry.get("api_key_env", "")
    if env and not _ENV_NAME.match(env):
        raise EndpointError(f"{where}: api_key_env names the environment variable that holds the key (e.g. OPENAI_API_KEY), never the key itself")
    # A base URL makes it a remote endpoint, even under a built-in's name.
    local = entry.get("local", None if "base_url" in entry or base is None else base.local)
    if local is not None:
        from agents.policies.local_model import MODELS

        if local not in MODELS:
            raise EndpointError(f"{where}: local must be one of {', '.join(MODELS)} (a bundled model this run serves)")
    url = entry.get("base_url")
    if url is None and local is None:
        raise EndpointError(f"{where} needs base_url (e.g. https://api.openai.com/v1) and model")
    if url is not None and not re.match(r"^https?://[^\s/]+", url):
        raise EndpointError(f"{where}: base_url must be an http:// or https:// URL, not {url!r}")
    if "model" not in entry and base is None:
        raise EndpointError(f"{where} needs model: the name the endpoint serves it under")
    start = base if base is not None else Endpoint(name, str(entry["model"]))
    return replace(start, **{**entry, "local": local})


def pick(names: list[str], path: str | Path | None = None) -> list[Endpoint]:
    """The endpoints called ``names``, in that order (``EndpointError`` naming what is known)."""
    known = load_endpoints(path)
    missing = [n for n in names if n not in known]
    if missing:
        where = path or default_file()
        raise EndpointError(f"unknown model(s) {', '.join(missing)}; known: {', '.join(sorted(known))} "
                            f"(built in: smollm2, gemma3; others from [models.NAME] tables in {where})")
    if len(set(names)) != len(names):
        raise EndpointError(f"a model is named twice in {','.join(names)}")
    return [known[n] for n in names]


@contextmanager
def served(endpoints: list[Endpoint], threads: int = 2) -> Iterator[list[Endpoint]]:
    """The endpoints with every local one served on 127.0.0.1 while the block runs."""
    from agents.policies.local_model import local_model_server

    with ExitStack() as stack:
        out = []
        for e in endpoints:
            if e.local is not None and e.base_url is None:
                e = replace(e, base_url=stack.enter_context(local_model_server(e.local, threads=threads, n_ctx=e.context_tokens)))
            out.append(e)
        yield out
