"""The recorder's sidecar: the JSON-lines file beside a tlog, read back by record kind.

:mod:`companion.flightlog.recorder` writes one line per record (``{"k":"tx"|"step"|"event"|...``);
the link budget, replay and identification read it here.  A line cut by a ``kill -9`` is
counted, never fatal.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True, slots=True)
class Sidecar:
    """The JSON-lines file :mod:`companion.flightlog.recorder` writes beside a tlog, by record kind.

    ``tx`` maps tlog_index -> (cause, msgid); ``bad_lines`` counts lines that are not JSON
    (a ``kill -9`` may cut the last one).
    """

    path: Path
    tx: dict[int, tuple[str, int]]
    steps: tuple[dict[str, object], ...]
    others: tuple[dict[str, object], ...]  # events, inputs and any kind this reader does not know
    bad_lines: int


def sidecar_path_for(tlog_path: str | Path) -> Path | None:
    """``FLIGHT.jsonl`` next to ``FLIGHT.tlog`` when it exists (the recorder's default)."""
    cand = Path(tlog_path).with_suffix(".jsonl")
    return cand if cand.is_file() else None


def read_sidecar(path: str | Path, kinds: frozenset[str] | None = None,
                 event_kinds: frozenset[str] | None = None) -> Sidecar:
    """Parse a sidecar; raise ValueError (one line) if the file cannot be read.

    ``kinds`` (e.g. ``{"tx"}`` for the link budget) keeps only those record kinds and skips
    the JSON parse of the other lines the recorder wrote (``{"k":"<kind>",...`` prefix), and
    ``event_kinds`` likewise keeps only those ``event`` records: an hour's sidecar is
    millions of step and input lines.
    """
    import json

    prefixes = tuple(f'{{"k":"{k}"' for k in kinds) if kinds is not None else None
    event_needles = tuple(f'"kind":"{k}"' for k in event_kinds) if event_kinds else ()

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ValueError(f"cannot read sidecar {p}: {exc.strerror or exc}") from None
    tx: dict[int, tuple[str, int]] = {}
    steps: list[dict[str, object]] = []
    others: list[dict[str, object]] = []
    bad = 0
    for line in text.splitlines():
        if not line.strip():
            continue
        if prefixes is not None and line.startswith('{"k":"') and not line.startswith(prefixes):
            continue
        if event_needles and line.startswith('{"k":"event"') and not any(e in line for e in event_needles):
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            bad += 1
            continue
        if not isinstance(rec, dict):
            bad += 1
            continue
        kind = rec.get("k")
        if kinds is not None and kind not in kinds:
            continue
        if event_kinds and kind == "event" and rec.get("kind") not in event_kinds:
            continue
        if kind == "tx" and isinstance(rec.get("tlog_index"), int):
            cause = rec.get("cause")
            msgid = rec.get("msgid")
            tx[rec["tlog_index"]] = (str(cause) if cause else "unknown",
                                     int(msgid) if isinstance(msgid, int) else -1)
        elif kind == "step":
            steps.append(rec)
        else:
            others.append(rec)
    return Sidecar(p, tx, tuple(steps), tuple(others), bad)
