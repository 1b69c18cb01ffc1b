"""`lvd llm serve`: the rules reasoner as an OpenAI-compatible /v1/chat/completions endpoint.

Point any OpenAI client at it (`llm=openai llm.base_url=http://127.0.0.1:8765/v1
llm.model=lvd-rules`) to run the LLM step over real HTTP without a model.
"""

from __future__ import annotations

import argparse

from lvdiffusor.config import load_params
from lvdiffusor.domains import load_domain
from lvdiffusor.errors import LvdError

NAME = "llm"
HELP = "LLM tools: serve the rules reasoner as an OpenAI-compatible endpoint"


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="llm_command", metavar="ACTION", required=True)
    serve = sub.add_parser("serve", help="serve the rules reasoner on /v1/chat/completions")
    serve.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    # Read in run(), so that a bad port is one line like every other error, not argparse's usage.
    serve.add_argument("--port", default="8765", help="port, 0 to 65535 (default 8765, clear of vLLM's 8000; 0 picks a free one)")
    serve.add_argument("--params", default=None, help="params file with the domains (default: params.yaml)")


def parse_port(text: str) -> int:
    """Returns the TCP port `text` names; LvdError in one line unless it is 0 to 65535."""
    text = str(text).strip()
    if not (text.isascii() and text.isdigit() and len(text) <= 5 and int(text) <= 65535):
        raise LvdError(f"--port must be 0 to 65535 (0 picks a free port), got {text[:20]!r}")
    return int(text)


def run(args: argparse.Namespace) -> int:
    from lvdiffusor.llm.server import MODEL, ReasonerServer

    port = parse_port(args.port)
    params = load_params(args.params)
    domains = [load_domain(params, name) for name in params.domain_names]
    try:
        server = ReasonerServer((args.host, port), domains)
    except (OSError, OverflowError, ValueError) as err:  # a host that is no address, one taken, ...
        reason = getattr(err, "strerror", None) or " ".join(str(err).split())[:200] or type(err).__name__
        raise LvdError(f"cannot listen on {args.host[:100]}:{port}: {reason}") from None
    print(f"serving the rules reasoner as model {MODEL!r} at {server.base_url} ({len(domains)} domains); Ctrl-C stops",
          flush=True)
    try:
        server.serve_forever()
    finally:
        server.server_close()
    return 0
