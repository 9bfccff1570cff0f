"""Runs one vendored MAVSDK-Python example as its own ``__main__`` on pip ``mavsdk-grpc`` and its ``mavsdk_server``.

``python grpc_example_runner.py EXAMPLE.py URL GRPC_PORT`` (a process of its own: tests/clients/grpc_examples.py).

The examples say ``from mavsdk import System``: the gRPC wrapper they were written for, published since MAVSDK 4 as
``mavsdk-grpc`` and imported as ``mavsdk_grpc`` (its README: "use ``import mavsdk_grpc as mavsdk`` - the code is
identical"), while pip ``mavsdk`` is now the in-process binding with another API (tests/clients/mavsdk_examples.py).
So ``mavsdk`` and its submodules are aliased to ``mavsdk_grpc``'s here, before the example runs; its text is
untouched except for the one substitution of the connection URL. Two more things are set from outside it:
``System()``'s default gRPC port (50051 would collide between parallel tests), and the ``mavsdk_server`` it starts
is killed when the example ends (``System.__del__`` is not reliably run at interpreter exit).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.abc
import importlib.util
import sys

MARKER = "# ---- upstream file below, byte for byte ----\n"
UPSTREAM_URL = '"udpin://0.0.0.0:14540"'


def upstream_text(path: str) -> str:
    """The example's upstream text: what follows the attribution header's marker line."""
    with open(path, encoding="utf-8", newline="") as f:
        text = f.read()
    head, sep, body = text.partition(MARKER)
    if not sep:
        raise SystemExit(f"{path}: no '{MARKER.strip()}' line")
    return body


def header_lines(path: str) -> int:
    """Lines before the upstream text (so tracebacks name the file's own line numbers)."""
    with open(path, encoding="utf-8", newline="") as f:
        return f.read().partition(MARKER)[0].count("\n") + 1


def git_blob_id(text: str) -> str:
    """The git blob id of ``text``: compare with the upstream commit's ``git rev-parse COMMIT:examples/NAME``."""
    data = text.encode()
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def header_blob_id(path: str) -> str:
    """The blob id the attribution header records (``# (git blob ID)``)."""
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.startswith("# (git blob "):
                return line.split()[3].rstrip(").")
    raise SystemExit(f"{path}: no '# (git blob ...)' line")


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """``mavsdk`` and ``mavsdk.X`` are the already imported ``mavsdk_grpc`` modules (one module object each)."""

    def find_spec(self, name, path=None, target=None):
        if name != "mavsdk" and not name.startswith("mavsdk."):
            return None
        real = importlib.import_module("mavsdk_grpc" + name[len("mavsdk"):])
        return importlib.util.spec_from_loader(name, self, is_package=hasattr(real, "__path__"))

    def create_module(self, spec):
        return importlib.import_module("mavsdk_grpc" + spec.name[len("mavsdk"):])

    def exec_module(self, module) -> None:
        pass  # already executed as mavsdk_grpc.*


def _servers_killed_at_exit(system_module) -> list:
    """Record every mavsdk_server the example's System starts, to kill them when it ends."""
    started: list = []
    original = system_module.System._start_mavsdk_server

    def start(*args, **kwargs):
        proc = original(*args, **kwargs)
        started.append(proc)
        return proc

    system_module.System._start_mavsdk_server = staticmethod(start)
    return started


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print("usage: grpc_example_runner.py EXAMPLE.py URL GRPC_PORT", file=sys.stderr)
        return 2
    path, url, grpc_port = argv[0], argv[1], int(argv[2])
    source = upstream_text(path)
    if git_blob_id(source) != header_blob_id(path):
        print(f"{path}: the text differs from the upstream blob its header names", file=sys.stderr)
        return 2
    if source.count(UPSTREAM_URL) != 1:
        print(f"{path}: expected exactly one {UPSTREAM_URL}", file=sys.stderr)
        return 2
    source = source.replace(UPSTREAM_URL, f'"{url}"')

    import mavsdk_grpc.system as system_module

    defaults = list(system_module.System.__init__.__defaults__)
    defaults[1] = grpc_port  # (mavsdk_server_address, port, sysid, compid)
    system_module.System.__init__.__defaults__ = tuple(defaults)
    servers = _servers_killed_at_exit(system_module)
    sys.meta_path.insert(0, _Alias())
    sys.argv = [path]
    try:
        code = compile("\n" * header_lines(path) + source, path, "exec")
        exec(code, {"__name__": "__main__", "__file__": path})
    finally:
        for proc in servers:
            proc.kill()
            proc.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
