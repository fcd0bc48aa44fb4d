"""The lavlink MAVLink dialect and the one way lavlink gets at ``pymavlink``.

``lavlink.xml`` (next to this module, in ``dialects/``) includes common.xml. The first time it is
needed it is generated with pymavlink's mavgen (wire protocol 2.0) into a per-user cache directory,
keyed by a hash of the XML and the pymavlink version, and registered as
``pymavlink.dialects.v20.lavlink`` so that ``mavutil.mavlink_connection(..., dialect="lavlink")``
works. Nothing generated is committed.

:func:`mavutil` must be used instead of importing ``pymavlink.mavutil`` directly: it forces
MAVLink 2 first (without ``MAVLINK20`` pymavlink speaks MAVLink 1 and silently drops
``mission_type``, so a fence upload would arrive as a mission upload).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import io
import logging
import os
import shutil
import sys
import tempfile
from importlib import resources
from pathlib import Path
from types import ModuleType

log = logging.getLogger(__name__)

DIALECT = "lavlink"
_MODNAME = f"pymavlink.dialects.v20.{DIALECT}"
# common.xml includes these, and includes resolve relative to the including file's folder.
_INCLUDED = ("common.xml", "standard.xml", "minimal.xml")


def mavutil() -> ModuleType:
    """``pymavlink.mavutil`` with MAVLink 2 forced and the lavlink dialect registered."""
    os.environ["MAVLINK20"] = "1"
    load()
    from pymavlink import mavutil as mu

    return mu


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "lavlink" / "dialects"


def _xml_text() -> str:
    return resources.files("lavlink.mavlink.dialects").joinpath("lavlink.xml").read_text()


def _generate(xml_text: str, target: Path) -> None:
    import pymavlink.dialects.v20 as v20
    from pymavlink.generator import mavgen, mavparse

    definitions = Path(v20.__file__).parent
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        tmpdir = Path(tmp)
        (tmpdir / "lavlink.xml").write_text(xml_text)
        for name in _INCLUDED:
            shutil.copy(definitions / name, tmpdir / name)
        out = tmpdir / "lavlink.py"
        opts = mavgen.Opts(str(out), wire_protocol=mavparse.PROTOCOL_2_0, language="Python3", validate=False)
        # mavgen reports progress on stdout; keep it off ours (CLI output must stay clean).
        noise = io.StringIO()
        with contextlib.redirect_stdout(noise):
            ok = mavgen.mavgen(opts, [str(tmpdir / "lavlink.xml")])
        if not ok or not out.exists():
            raise RuntimeError(f"mavgen failed for lavlink.xml: {noise.getvalue()[-2000:]}")
        # Atomic: a concurrent process (SITL subprocess, parallel test) sees all or nothing.
        os.replace(out, target)


def load() -> ModuleType:
    """The generated lavlink dialect module (generated on first use, then cached)."""
    existing = sys.modules.get(_MODNAME)
    if existing is not None:
        return existing
    os.environ["MAVLINK20"] = "1"
    import pymavlink
    import pymavlink.dialects.v20 as v20

    xml_text = _xml_text()
    version = getattr(pymavlink, "__version__", "") or _pymavlink_version()
    digest = hashlib.sha256((version + "\0" + xml_text).encode()).hexdigest()[:16]
    path = _cache_dir() / f"lavlink_{digest}.py"
    if not path.exists():
        log.debug("generating the lavlink dialect into %s", path)
        try:
            _generate(xml_text, path)
        except OSError as exc:  # read-only home (some CI sandboxes): fall back to the temp dir
            path = Path(tempfile.gettempdir()) / f"lavlink-dialects-{os.getuid()}" / path.name
            log.debug("cache not writable (%s); generating into %s", exc, path)
            if not path.exists():
                _generate(xml_text, path)
    spec = importlib.util.spec_from_file_location(_MODNAME, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load the lavlink dialect from {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[_MODNAME] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[_MODNAME]
        raise
    setattr(v20, DIALECT, module)
    return module


def _pymavlink_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pymavlink")
    except PackageNotFoundError:
        return "unknown"
