"""Run every embedded scene at two commits and say whether their outputs are byte-identical.

    python scripts/compare_outputs.py BASE [HEAD] [--scenes coins,circle] [--keep DIR]

Each commit is checked out into a temporary git worktree and run from there with this interpreter
(``python -m sawyer_trace.cli run SCENE --out DIR --quiet``); then, scene by scene, it compares

- ``summary.json`` with the wall-clock keys (``*wall_s``, ``*real_time_factor``) left out,
- ``plan.npz``, ``video.mp4``, ``ink.png`` and ``plots/*.png`` byte for byte,
- ``run.mcap`` message by message (channel topic, schema, log and publish time, data) and attachment by
  attachment (name, media type, data), read back with the ``mcap`` package's own reader; its metadata
  records with the wall-clock keys left out and the checkout's folder (in the resolved scenario's file
  names) written as ``<ROOT>``.

``HEAD`` may be ``WORKTREE`` (the default): the checkout as it stands, uncommitted changes included.
Prints one line a scene and exits 0 when every scene is identical, 1 otherwise.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from mcap.reader import make_reader

ROOT = Path(__file__).resolve().parents[1]
SCENES = ("coins", "membrane", "circle", "svg-logo", "text", "draw-circle", "draw-coins", "draw-membrane")
WALL_CLOCK_SUFFIXES = ("wall_s", "real_time_factor")
BYTE_FILES = ("plan.npz", "video.mp4", "ink.png")


def _strip_wall(obj):
    if isinstance(obj, dict):
        return {k: _strip_wall(v) for k, v in obj.items() if not str(k).endswith(WALL_CLOCK_SUFFIXES)}
    if isinstance(obj, list):
        return [_strip_wall(v) for v in obj]
    return obj


def _mcap_digest(path: Path, root: str) -> dict[str, str]:
    """One digest for the messages, one for the attachments, one for the metadata (wall clock aside; the
    checkout's folder ``root``, which the resolved scenario's file names hold, written as ``<ROOT>``)."""
    messages, attachments, metadata = hashlib.sha256(), hashlib.sha256(), hashlib.sha256()
    count = 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            count += 1
            for part in (channel.topic, schema.name if schema else "", str(message.log_time),
                         str(message.publish_time), str(message.sequence)):
                messages.update(part.encode() + b"\0")
            messages.update(message.data)
        for att in reader.iter_attachments():
            attachments.update(att.name.encode() + b"\0" + att.media_type.encode() + b"\0")
            attachments.update(att.data)
        for meta in reader.iter_metadata():
            clean = {k: v for k, v in meta.metadata.items() if not k.endswith(WALL_CLOCK_SUFFIXES)}
            if meta.name == "summary":
                clean = {k: v for k, v in clean.items() if "wall" not in k}
            metadata.update(json.dumps([meta.name, clean], sort_keys=True).replace(root, "<ROOT>").encode())
    return {"messages": f"{count}:{messages.hexdigest()}", "attachments": attachments.hexdigest(),
            "metadata": metadata.hexdigest()}


def digest_run(folder: Path, root: str) -> dict[str, object]:
    out: dict[str, object] = {}
    summary = folder / "summary.json"
    if summary.exists():
        out["summary.json"] = _strip_wall(json.loads(summary.read_text()))
    for name in BYTE_FILES:
        p = folder / name
        if p.exists():
            out[name] = hashlib.sha256(p.read_bytes()).hexdigest()
    for p in sorted((folder / "plots").glob("*.png")) if (folder / "plots").is_dir() else []:
        out[f"plots/{p.name}"] = hashlib.sha256(p.read_bytes()).hexdigest()
    if (folder / "run.mcap").exists():
        out["run.mcap"] = _mcap_digest(folder / "run.mcap", root)
    return out


def run_commit(rev: str, scenes: list[str], dest: Path) -> dict[str, dict[str, object]]:
    """Run ``scenes`` from a worktree of ``rev`` (or the checkout itself for WORKTREE) into ``dest``."""
    with tempfile.TemporaryDirectory(prefix="st-compare-") as tmp:
        if rev == "WORKTREE":
            src = ROOT
        else:
            src = Path(tmp) / "tree"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(src), rev],
                           check=True, capture_output=True)
        try:
            env = dict(os.environ, PYTHONPATH=str(src), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
            results = {}
            for scene in scenes:
                out = dest / scene
                proc = subprocess.run([sys.executable, "-m", "sawyer_trace.cli", "run", scene, "--out", str(out),
                                       "--quiet"], cwd=src, env=env, capture_output=True, text=True)
                if proc.returncode != 0:
                    print(f"{rev} {scene}: exit {proc.returncode}: {proc.stderr.strip()[-400:]}", file=sys.stderr)
                results[scene] = digest_run(out, str(src))
            return results
        finally:
            if rev != "WORKTREE":
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(src)],
                               capture_output=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("base", help="the commit to compare against")
    ap.add_argument("head", nargs="?", default="WORKTREE", help="the other commit (default: the checkout as is)")
    ap.add_argument("--scenes", default=",".join(SCENES), help="comma-separated scenes (default: all eight)")
    ap.add_argument("--keep", type=Path, help="keep the run folders under this folder")
    ap.add_argument("--cache", type=Path, help="keep each commit's digests in DIR/<sha>.json and reuse them")
    args = ap.parse_args(argv)
    scenes = [s for s in args.scenes.split(",") if s]
    digests = []
    with tempfile.TemporaryDirectory(prefix="st-runs-") as tmp:
        top = args.keep or Path(tmp)
        for rev in (args.base, args.head):
            cached = None
            if args.cache and rev != "WORKTREE":
                sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", rev], check=True, capture_output=True,
                                     text=True).stdout.strip()
                cached = args.cache / f"{sha}.json"
                if cached.exists():
                    old = json.loads(cached.read_text())
                    if all(s in old for s in scenes):
                        digests.append(old)
                        continue
            result = run_commit(rev, scenes, top / rev.replace("/", "_"))
            if cached is not None:  # added to what the cache holds of this commit already
                cached.parent.mkdir(parents=True, exist_ok=True)
                held = json.loads(cached.read_text()) if cached.exists() else {}
                tmp = cached.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(json.dumps({**held, **result}, indent=1, sort_keys=True))
                os.replace(tmp, cached)
            digests.append(result)
    same = True
    for scene in scenes:
        a, b = digests[0][scene], digests[1][scene]
        diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        if not a:
            diff = ["(no outputs)"]
        same &= not diff
        print(f"{scene:14s} {'identical' if not diff else 'DIFFERS: ' + ', '.join(diff)}"
              f"  ({len(a)} files compared)")
    print(f"{args.base} vs {args.head}: {'all identical' if same else 'outputs differ'}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
