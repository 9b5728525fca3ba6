"""Download the public data sets the tests, benchmarks and evaluation read (``semgraph data fetch``).

Every file of the data folder (``SEMGRAPH_DATA``, layout of ``semgraph.config``) is listed in a manifest shipped
with the package, ``semgraph/data/datasets_manifest.json``: per data set the public repositories and commits it
comes from, and per file its destination path (relative to the data folder), its source (repository, commit,
path in the repository), its size in bytes and its sha256.  :func:`fetch` downloads each file from
``{base}/{repo}/{commit}/{path}`` (default base: ``https://raw.githubusercontent.com``; any ``file://`` or
``http(s)://`` mirror with the same layout works), resumes a partial download (``<file>.part``: HTTP ``Range``,
or a seek for ``file://``), verifies size and sha256 before moving the file into place, skips files already
present with the right checksum, and shows a progress bar (tqdm) over the bytes.

:func:`build_manifest` makes the manifest from a complete local data folder and the source rules of
:data:`SOURCES` (which follow the data folder's README).
"""

from __future__ import annotations

import hashlib
import json
import os
import urllib.parse
import urllib.request
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = ["DEFAULT_BASE_URL", "FetchError", "FetchReport", "MANIFEST_PATH", "SOURCES", "build_manifest", "fetch",
           "load_manifest"]

DEFAULT_BASE_URL = "https://raw.githubusercontent.com"
MANIFEST_PATH = Path(__file__).resolve().parent.parent / "data" / "datasets_manifest.json"
CHUNK = 1 << 16


class FetchError(RuntimeError):
    """A download failed or a file does not match its manifest entry (the message names the file)."""


@dataclass(frozen=True)
class Rule:
    """Files whose destination path starts with ``dest`` come from ``repo`` at ``commit``, path ``src`` +
    the rest of the destination path (``dest`` ending without ``/`` matches one file exactly)."""

    dest: str
    repo: str
    commit: str
    src: str
    licence: str = ""


_UAI = ("mroavi/uai", "22005844423f5bca62798548df808cc418fc0d7d")
_LIBDAI = ("dbtsai/libDAI", "6df66a8ce7eb6f669bae933ab6ec35bbba56182f")
_ROCS = ("pronobis/rocs", "6ff133db0d897884dac34ac8c5d009991ee813bf")
_COLD = ("zkytony/graphspn", "e6e32d51dce70e11e8d0c6ea86ce59b9f9956c5c")
_PLANS = ("goldleaf3i/generativeCMLgraphs", "143b7809ee9cf39a508bdbf5c91ed963b810b403")
_IPA = ("ipa320/ipa_coverage_planning", "f8a1dae4a09693f36a84fd92b6f9772d4c6faff1")
_GSLAM = ("JeffLIrion/python-graphslam", "68a0d2419028d598f823c2b35f53b38eacfd0ca1")
_SUBMAP = ("israni/Submapping--Graph-SLAM", "56190e919bfffef2c20059b3c7bfd350d2f68c40")
_PLE = ("acschaefer/ple", "cfcb5a7f12a793b616357381a688cfcc26eed347")
_COGX = "marc-hanheide/cogx"
_COGX_CFG = "code/subarchitectures/default.sa/trunk/config/"
_COGX_ONTO = "code/subarchitectures/coma.sa/trunk/ontologies/"
_IPA_SEG = "ipa_room_segmentation/common/files/"

#: Source rules per data set (first matching rule wins), from the data folder's README.
SOURCES: dict[str, list[Rule]] = {
    "uai2014": [Rule("uai2014/", *_UAI, "uai2014/MAR/", "none stated (UAI 2014 competition benchmarks)")],
    "libdai": [Rule("libdai/LICENSE", *_LIBDAI, "LICENSE", "BSD-2-Clause"),
               Rule("libdai/", *_LIBDAI, "tests/", "BSD-2-Clause")],
    "cogx": [
        Rule("cogx/default_knowledge-semmap.xml", _COGX, "885e142483095466cbeed981af265f378a4ce112",
             _COGX_CFG + "default_knowledge-semmap.xml", "none stated"),
        Rule("cogx/default_knowledge.xml", _COGX, "444a94102f88b4439cfe73931eca662af820668f",
             _COGX_CFG + "default_knowledge.xml", "none stated"),
        Rule("cogx/objloc-defaults-subset1.nt", _COGX, "3201e397b0910557d6d4ae9698cda0038ccdb0ee",
             _COGX_ONTO + "defaultsa/objloc-defaults-subset1.nt", "none stated"),
        Rule("cogx/dora_omics_thingloc.nt", _COGX, "998b10cbb254cccb811db12a4f78b8c1fa386040",
             _COGX_ONTO + "dora_omics_thingloc.nt", "none stated"),
        Rule("cogx/omics-locations-coocmatrix-subset1.nt", _COGX, "8bae89839b2208df6cd53f27313f15118176bf55",
             _COGX_ONTO + "omics-locations-coocmatrix-subset1.nt", "none stated"),
        Rule("cogx/rocs/LICENSE.md", *_ROCS, "LICENSE.md", "LGPL-3.0-or-later"),
        Rule("cogx/rocs/", *_ROCS, "data/samples/", "LGPL-3.0-or-later"),
    ],
    "cold": [Rule("cold/", *_COLD, "graphspn/experiments/dataset/", "none stated (derived from COLD)")],
    "floorplans": [Rule("floorplans/LICENSE", *_PLANS, "LICENSE", "MIT"),
                   Rule("floorplans/", *_PLANS, "python/blocked_sampling/dataset/", "MIT")],
    "ipa": [Rule("ipa/training/", *_IPA, _IPA_SEG + "training_maps/voronoi_random_field_training/", "LGPL (academic)"),
            Rule("ipa/", *_IPA, _IPA_SEG + "test_maps/", "LGPL (academic)")],
    "posegraphs": [
        Rule("posegraphs/python-graphslam/LICENSE", *_GSLAM, "LICENSE", "MIT"),
        Rule("posegraphs/python-graphslam/input_INTEL_optimized.g2o", *_GSLAM, "tests/input_INTEL_optimized.g2o", "MIT"),
        Rule("posegraphs/python-graphslam/parking-garage_optimized.g2o", *_GSLAM, "tests/parking-garage_optimized.g2o", "MIT"),
        Rule("posegraphs/python-graphslam/", *_GSLAM, "data/", "MIT"),
        Rule("posegraphs/submapping/", *_SUBMAP, "Datasets/", "none stated"),
    ],
    "carmen": [Rule("carmen/LICENSE", *_PLE, "LICENSE", "GPL-3.0"), Rule("carmen/", *_PLE, "data/carmen/", "GPL-3.0")],
}

#: Files copied into the reference data folder through a text index rather than from git: the source's raw
#: bytes may differ (line endings, final newline), so a checksum mismatch on them is reported as a warning.
TEXT_INDEX_COPIES = frozenset({r.dest for r in SOURCES["cogx"] if r.repo == _COGX})


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(CHUNK), b""):
            h.update(block)
    return h.hexdigest()


def _match(rel: str, rules: Sequence[Rule]) -> Rule | None:
    for r in rules:
        if (r.dest.endswith("/") and rel.startswith(r.dest)) or rel == r.dest:
            return r
    return None


def build_manifest(data_dir: str | Path, out: str | Path | None = None) -> dict:
    """Manifest of every file under ``data_dir`` that a rule of :data:`SOURCES` covers (sha256 + size).

    Writes it to ``out`` as JSON when given.  Raises :class:`FetchError` for a file of a known data set
    that no rule covers (so the manifest never silently misses a file)."""
    root = Path(data_dir)
    datasets = {}
    for name, rules in SOURCES.items():
        folder = root / name
        if not folder.is_dir():
            raise FetchError(f"{folder}: missing; build the manifest from a complete data folder")
        files = []
        for f in sorted(p for p in folder.rglob("*") if p.is_file()):
            rel = f.relative_to(root).as_posix()
            rule = _match(rel, rules)
            if rule is None:
                raise FetchError(f"{rel}: no source rule in semgraph.datasets.fetch.SOURCES[{name!r}]")
            src = rule.src + rel[len(rule.dest):] if rule.dest.endswith("/") else rule.src
            files.append({"path": rel, "repo": rule.repo, "commit": rule.commit, "src": src,
                          "size": f.stat().st_size, "sha256": _sha256(f)})
        datasets[name] = {
            "sources": sorted({f"{r.repo}@{r.commit}" for r in rules}),
            "licences": sorted({r.licence for r in rules if r.licence}),
            "files": files,
        }
    manifest = {"format": "semgraph-data-manifest", "version": 1, "datasets": datasets}
    if out is not None:
        Path(out).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return manifest


def load_manifest(path: str | Path | None = None) -> dict:
    """The shipped manifest (or the one at ``path``), checked for its format tag."""
    p = Path(path) if path is not None else MANIFEST_PATH
    data = json.loads(p.read_text(encoding="utf-8"))
    if data.get("format") != "semgraph-data-manifest" or data.get("version") != 1:
        raise FetchError(f"{p}: not a semgraph data manifest (format 'semgraph-data-manifest' version 1)")
    return data


@dataclass
class FetchReport:
    """What :func:`fetch` did: files ``downloaded``, ``present`` (already there and verified), ``resumed``
    (continued from a ``.part`` file), ``warnings`` (text-index copies whose bytes differ), total ``bytes``."""

    dest: Path
    downloaded: list[str]
    present: list[str]
    resumed: list[str]
    warnings: list[str]
    bytes: int = 0


def _url(base: str, entry: dict) -> str:
    return f"{base.rstrip('/')}/{entry['repo']}/{entry['commit']}/{urllib.parse.quote(entry['src'])}"


def _download(url: str, part: Path, timeout: float, progress) -> bool:
    """Append the missing bytes of ``url`` to ``part``; returns True when it resumed a partial file."""
    have = part.stat().st_size if part.exists() else 0
    parsed = urllib.parse.urlparse(url)
    if parsed.scheme == "file":
        src = Path(urllib.request.url2pathname(parsed.path))
        if not src.is_file():
            raise FetchError(f"{url}: not found in the mirror")
        with src.open("rb") as fh, part.open("ab") as out:
            fh.seek(have)
            for block in iter(lambda: fh.read(CHUNK), b""):
                out.write(block)
                progress(len(block))
        return have > 0
    req = urllib.request.Request(url, headers={"User-Agent": "semgraph-data-fetch"})
    if have:
        req.add_header("Range", f"bytes={have}-")
    try:
        resp = urllib.request.urlopen(req, timeout=timeout)  # noqa: S310 - http(s) / file only
    except urllib.error.HTTPError as exc:
        if exc.code == 416 and have:  # nothing left to fetch
            return True
        raise FetchError(f"{url}: HTTP {exc.code} {exc.reason}") from None
    except urllib.error.URLError as exc:
        raise FetchError(f"{url}: {exc.reason}") from None
    with resp:
        resumed = have > 0 and resp.status == 206
        mode = "ab" if resumed else "wb"
        if have and not resumed:  # the server ignored Range: start again
            progress(-have)
        with part.open(mode) as out:
            for block in iter(lambda: resp.read(CHUNK), b""):
                out.write(block)
                progress(len(block))
    return resumed


def fetch(
    dest: str | Path,
    only: Iterable[str] | None = None,
    *,
    base_url: str = DEFAULT_BASE_URL,
    manifest: dict | str | Path | None = None,
    progress: bool = True,
    timeout: float = 60.0,
) -> FetchReport:
    """Download the data sets ``only`` (default: all of the manifest) into ``dest`` and verify them.

    A file already present with the manifest's sha256 is kept; otherwise it is (re)downloaded through
    ``<file>.part`` (resumed when that exists), checked (size, sha256) and renamed into place.  A mismatch
    raises :class:`FetchError` naming the file (the ``.part`` file is removed so the next run starts
    clean), except for :data:`TEXT_INDEX_COPIES`, which are kept with a warning.
    """
    man = manifest if isinstance(manifest, dict) else load_manifest(manifest)
    datasets = man["datasets"]
    names = list(datasets) if only is None else list(only)
    unknown = [n for n in names if n not in datasets]
    if unknown:
        raise FetchError(f"unknown data set {unknown[0]!r} (available: {', '.join(datasets)})")
    dest = Path(dest).expanduser()
    dest.mkdir(parents=True, exist_ok=True)
    entries = [e for n in names for e in datasets[n]["files"]]
    report = FetchReport(dest, [], [], [], [])
    todo = []
    for e in entries:
        target = dest / e["path"]
        if target.is_file() and target.stat().st_size == e["size"] and _sha256(target) == e["sha256"]:
            report.present.append(e["path"])
        else:
            todo.append(e)
    total = sum(e["size"] for e in todo)
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="B", unit_scale=True, unit_divisor=1024, desc="semgraph data fetch")

    def advance(n: int, counted: bool = True) -> None:
        if counted:
            report.bytes += n
        if bar is not None:
            bar.update(n)

    try:
        for e in todo:
            target = dest / e["path"]
            target.parent.mkdir(parents=True, exist_ok=True)
            part = target.with_name(target.name + ".part")
            if part.exists() and part.stat().st_size > e["size"]:
                part.unlink()
            if part.exists():
                advance(part.stat().st_size, counted=False)  # already on disk: the bar starts there
            if _download(_url(base_url, e), part, timeout, advance):
                report.resumed.append(e["path"])
            size, digest = part.stat().st_size, _sha256(part)
            if size != e["size"] or digest != e["sha256"]:
                msg = (f"{e['path']}: downloaded {size} bytes with sha256 {digest[:12]}..., expected {e['size']} bytes "
                       f"with sha256 {e['sha256'][:12]}... (from {_url(base_url, e)})")
                if e["path"] not in TEXT_INDEX_COPIES:
                    part.unlink()
                    raise FetchError(msg)
                report.warnings.append(msg + "; kept: the reference copy of this file came through a text index")
            os.replace(part, target)
            report.downloaded.append(e["path"])
    finally:
        if bar is not None:
            bar.close()
    return report
