"""Command-line options for the live view in the browser (``--view``, ``--view-port``, ``--view-host``).

``teleop`` adds them with :func:`add_view_options`, opens the view with :func:`open_view` and plugs it into
its loop: :func:`with_view` adds it to the command sink, :func:`chain` puts its ``on_frame`` / ``on_result``
beside the recorder's, and :func:`close_view` stops its server when the run is over.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from collections.abc import Callable
from typing import Any

from respilot.errors import ConfigError, RespilotError

__all__ = ["add_view_options", "chain", "close_view", "open_view", "with_view"]


def add_view_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--view",
        action="store_true",
        help="serve a live view in the browser (the operator's keypoints, the commanded robot hand, R_c, stage "
        "timings); needs respilot[view]",
    )
    parser.add_argument(
        "--view-port", type=int, default=8080, help="with --view: the page's port (default 8080; the next free one if taken)"
    )
    parser.add_argument(
        "--view-host",
        default="0.0.0.0",
        help="with --view: the address to serve on (default 0.0.0.0, every interface; 127.0.0.1 for this machine only)",
    )


def open_view(args: argparse.Namespace, hand: Any) -> Any:
    """A :class:`~respilot.view.LiveView` of ``hand`` when ``--view`` was given, else None."""
    if not getattr(args, "view", False):
        return None
    if not 1 <= args.view_port <= 65535:
        raise ConfigError(f"--view-port must be 1-65535, got {args.view_port}")
    if importlib.util.find_spec("viser") is None:
        raise RespilotError("--view needs viser: pip install 'respilot[view]' (or run `make demo` / `make test`)")
    from respilot.view import LiveView

    view = LiveView(hand, port=args.view_port, host=args.view_host)
    if view.port != args.view_port:
        print(f"warning: --view-port {args.view_port} is taken; the view uses {view.port}", file=sys.stderr)
    print(f"live view: {view.url} (robot shapes from {view.geometry.source})", file=sys.stderr, flush=True)
    return view


def with_view(sink: Any, view: Any) -> Any:
    """``sink`` and the view together (the view draws each command's q), or ``sink`` alone without a view."""
    if view is None:
        return sink
    from respilot.pipeline import FanOutSink

    return FanOutSink(sink, view)


def chain(*callbacks: Callable[[Any], None] | None) -> Callable[[Any], None] | None:
    """One ``LoopRunner`` callback that calls each given one in turn (None when none is given)."""
    given = [c for c in callbacks if c is not None]
    if not given:
        return None
    if len(given) == 1:
        return given[0]

    def call_each(value: Any) -> None:
        for callback in given:
            callback(value)

    return call_each


def close_view(view: Any) -> None:
    """Stop the view's server (None: nothing to do)."""
    if view is not None:
        view.stop()
