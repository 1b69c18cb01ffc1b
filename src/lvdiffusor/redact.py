"""Credentials out of URLs before they are logged or written (MLflow, logs, error lines).

`http://user:token@host/v1?api_key=sk-1#token=t` becomes `http://***@host/v1?api_key=***#token=***`:
the userinfo and the values of secret-looking query and fragment parameters are masked,
everything else stays, so a line still says which endpoint it is about. A password holding
"/", "?" or "#" ends the URL's authority early; everything up to the last "@" is masked then.
`install_log_redaction` applies the same to every log record of the process (httpx and openai
log each request's URL). `url_credentials` says what in a URL is a credential, for the checks
that refuse to store one.
"""

from __future__ import annotations

import logging
import re
from urllib.parse import unquote_plus, urlsplit, urlunsplit

MASK = "***"
# Query parameters whose value is a credential (compared lower-case, "-" and "." read as "_").
SECRET_PARAMS = ("key", "api_key", "apikey", "token", "access_token", "auth", "password", "secret",
                 "signature", "sig", "code", "client_secret", "session")
# A parameter whose name holds one of these is taken for a credential too (`pass`, `db_pwd`,
# `X-Amz-Credential`, `id_token`, `sessionid`, `Bearer`): masking a harmless value costs little.
_SECRET_WORDS = re.compile(r"pass|pwd|secret|token|key|auth|sig|session|cred|bearer|cookie|jwt|otp|private|sas")
# The scheme is bounded so that a long run of letters cannot make the search quadratic.
_URL = re.compile(r"[A-Za-z][A-Za-z0-9+.-]{0,31}://[^\s'\"<>]+")
_PAIR_SEPARATORS = re.compile(r"([&;])")


def _secret_param(name: str) -> bool:
    name = unquote_plus(name).lower().replace("-", "_").replace(".", "_")
    return name in SECRET_PARAMS or name.endswith(("_key", "_token", "_secret", "_password")) or bool(_SECRET_WORDS.search(name))


def _mask_pairs(text: str) -> str:
    """Returns `a=1&token=x` as `a=1&token=***`, every other byte as it was."""
    out = []
    for item in _PAIR_SEPARATORS.split(text):
        name, eq, _ = item.partition("=")
        out.append(f"{name}={MASK}" if eq and _secret_param(name) else item)
    return "".join(out)


def _secret_pairs(text: str) -> list[str]:
    return [unquote_plus(name) for item in _PAIR_SEPARATORS.split(text)
            for name, eq, _ in [item.partition("=")] if eq and _secret_param(name)]


def _broken_userinfo(parts) -> bool:
    """Returns whether an "@" after the authority is the end of a userinfo that a "/", "?" or "#"
    in the password cut short (`http://user:pa/ss@host`, `...pa#ss@host`, `...pa?ss@host`)."""
    try:
        parts.port
    except ValueError:  # "user:pa" taken for host and port
        return True
    return "@" in parts.fragment or any("@" in item and "=" not in item for item in _PAIR_SEPARATORS.split(parts.query))


def redact_url(url: str) -> str:
    """Returns the URL with its userinfo and the values of secret query and fragment parameters masked."""
    try:
        parts = urlsplit(url)
    except ValueError:  # e.g. an unbalanced "[" in the host: mask whatever precedes the last "@"
        return re.sub(r"(//)\S*@", rf"\g<1>{MASK}@", url)
    netloc = parts.netloc
    if "@" in netloc:
        netloc = f"{MASK}@{netloc.rpartition('@')[2]}"
    elif "//" in url and "@" in url.partition("//")[2] and _broken_userinfo(parts):
        head, _, rest = url.partition("//")
        return redact_url(f"{head}//{MASK}@{rest.rpartition('@')[2]}")
    query = _mask_pairs(parts.query) if parts.query else parts.query
    fragment = _mask_pairs(parts.fragment) if "=" in parts.fragment else parts.fragment
    if netloc == parts.netloc and query == parts.query and fragment == parts.fragment:
        return url  # nothing to hide: the URL exactly as given
    return urlunsplit((parts.scheme, netloc, parts.path, query, fragment))


def url_credentials(url: str) -> str | None:
    """Returns what in `url` is a credential ("user info", "the query parameter 'api_key'"), or
    None: for the checks that refuse to write one into a file."""
    if "@" in (url.partition("://")[2] or url):
        return "user info before an '@'"
    try:
        parts = urlsplit(url)
    except ValueError:
        return None
    for where, text in (("query", parts.query), ("fragment", parts.fragment)):
        names = _secret_pairs(text)
        if names:
            return f"the {where} parameter {names[0][:40]!r}"
    return None


def redact_text(text: str) -> str:
    """Returns the text with every URL in it redacted (see redact_url)."""
    if "://" not in text:
        return text
    return _URL.sub(lambda m: redact_url(m.group(0)), text)


def _redacting_factory(make):
    def factory(*args, **kwargs) -> logging.LogRecord:
        record = make(*args, **kwargs)
        try:
            message = record.getMessage()
        except Exception:  # a malformed log call: leave it for logging's own error report
            return record
        clean = redact_text(message)
        if clean != message:
            record.msg, record.args = clean, None
        return record

    factory.lvd_redacting = True  # type: ignore[attr-defined]
    return factory


def install_log_redaction() -> None:
    """Makes every log record of this process carry redacted URLs (idempotent).

    A record factory rather than a handler filter: it also covers the handlers that Hydra
    and the libraries configure later, whatever logger the record comes from.
    """
    make = logging.getLogRecordFactory()
    if not getattr(make, "lvd_redacting", False):
        logging.setLogRecordFactory(_redacting_factory(make))
