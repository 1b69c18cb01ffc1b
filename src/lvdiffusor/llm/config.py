"""The validated `llm` block of params.yaml (conf/llm/*.yaml): one model per backend, every key
required, so the YAML is the one home of the defaults and a misspelt key is an error."""

from __future__ import annotations

import re
from typing import Any, Literal
from urllib.parse import urlsplit

from pydantic import Field, ValidationInfo, field_validator
from pydantic_core import PydanticCustomError

from lvdiffusor.config import StrictBlock, validate_choice
from lvdiffusor.llm.backend import LlmConfigError
from lvdiffusor.redact import url_credentials

CacheMode = Literal["call", "replay", "replay_or_call"]


class RulesConfig(StrictBlock):
    name: Literal["rules"]
    # The spread of the text-only arrangement's sampled choices (0: the deterministic template).
    temperature: float = Field(ge=0, le=2)
    seed: int
    max_reasks: int = Field(ge=0)
    cache: CacheMode
    examples: str
    # The processes a stage's scenes are answered in (0: one per core): each request's answer is
    # seeded by the request alone, so the same answers with any number of them.
    workers: int = Field(ge=0)


# The name of an environment variable (what a shell can export).
_ENV_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _refuse(kind: str, message: str) -> PydanticCustomError:
    # No context: the message is not a template, so a "{" in it is kept as it is.
    return PydanticCustomError(kind, message.replace("{", "(").replace("}", ")"))


class OpenAIConfig(StrictBlock):
    name: Literal["openai"]
    # The NAME of the variable holding the key; before base_url, whose check names it.
    api_key_env: str | None
    base_url: str = Field(min_length=1)
    model: str = Field(min_length=1)
    timeout: float = Field(gt=0)
    max_retries: int = Field(ge=0)
    temperature: float = Field(ge=0, le=2)
    seed: int
    json_schema: bool
    max_reasks: int = Field(ge=0)
    cache: CacheMode
    examples: str

    @field_validator("api_key_env")
    @classmethod
    def _a_variable_name(cls, value: str | None) -> str | None:
        if value and not _ENV_NAME.fullmatch(value):
            raise _refuse("env_name", "must be the name of an environment variable (letters, digits and _), "
                                      "never the key itself: params.yaml and dvc.lock are kept in git")
        return value

    @field_validator("base_url")
    @classmethod
    def _usable_without_credentials(cls, value: str, info: ValidationInfo) -> str:
        """Credentials come from the environment only: params.yaml, dvc.lock and `dvc params diff`
        would carry a URL's. A URL that the SDK cannot parse is refused here too, in one line."""
        found = url_credentials(value)
        if found is not None:
            env = info.data.get("api_key_env")
            where = (f"the environment variable {env} (llm.api_key_env)" if env
                     else "an environment variable and name it in llm.api_key_env")
            raise _refuse("url_credentials", f"holds credentials ({found}), which params.yaml and dvc.lock would keep "
                                             f"in git: leave them out and put the API key in {where}")
        if any(c.isspace() or not c.isprintable() for c in value):
            raise _refuse("url", "must not hold spaces or control characters")
        try:
            parts = urlsplit(value)
            parts.port  # noqa: B018 - raises on a port that is no number from 0 to 65535
        except ValueError:
            raise _refuse("url", "is not a usable URL: a malformed host or a port that is no number from 0 to 65535") from None
        if parts.scheme not in ("http", "https"):
            raise _refuse("url", "must start with http:// or https://")
        if not parts.hostname:
            raise _refuse("url", "names no host")
        return value


CONFIGS = {"rules": RulesConfig, "openai": OpenAIConfig}


def load_llm_config(block: Any) -> RulesConfig | OpenAIConfig:
    """Returns the validated model of an `llm` block (a dict, a DictConfig or a model already);
    a bad value raises LlmConfigError naming the key ("params.yaml llm.max_reasks: ...")."""
    return validate_choice(CONFIGS, block, "llm", LlmConfigError)
