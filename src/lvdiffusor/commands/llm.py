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
    serve.add_argument("--port", type=int, default=8765, help="port (default 8765, clear of vLLM's 8000; 0 picks a free one)")
    serve.add_argument("--params", default=None, help="params file with the domains (default: params.yaml)")


def run(args: argparse.Namespace) -> int:
    from lvdiffusor.llm.server import MODEL, ReasonerServer

    params = load_params(args.params)
    domains = [load_domain(params, name) for name in params.domain_names]
    try:
        server = ReasonerServer((args.host, args.port), domains)
    except OSError as err:
        raise LvdError(f"cannot listen on {args.host}:{args.port}: {err.strerror or err}") from None
    print(f"serving the rules reasoner as model {MODEL!r} at {server.base_url} ({len(domains)} domains); Ctrl-C stops", flush=True)
    try:
        server.serve_forever()
    finally:
        server.server_close()
    return 0
