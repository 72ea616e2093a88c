"""Discovery of a campaign: its experiment files, their configurations and repetitions.

A campaign is a folder of experiment files, one per repetition, whose ``name`` gives the
configuration and the repetition (``Sh1W1r2.5-rep3``: Shields level 1, width level 1, size ratio
2.5, repetition 3; thesis Table IV.1). ``*.toml`` in the folder and ``*/*.toml`` one level below are
found; alternatively a ``campaign.csv`` table (columns ``experiment`` and optionally
``configuration``, ``repetition``; paths relative to the table) lists them explicitly.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from flume.config import load_experiment

__all__ = ["CampaignEntry", "discover", "parse_configuration", "parse_name"]

_NAME_RE = re.compile(
    r"^(?P<configuration>.+?)[-_ .]*rep(?:etition)?[-_ ]?(?P<repetition>\d+)$", re.IGNORECASE
)
_CONFIG_RE = re.compile(r"Sh(?P<sh>\d+)\s*W(?P<w>\d+)\s*r(?P<r>\d+(?:\.\d+)?)", re.IGNORECASE)


def parse_name(name: str) -> tuple[str, int]:
    """Configuration and repetition from an experiment name such as ``Sh1W1r2.5-rep3``.

    Raises
    ------
    ValueError
        If the name does not end with ``rep<N>`` (also ``-rep3``, ``_rep3``, ``repetition3``).
    """
    m = _NAME_RE.match(name.strip())
    if not m or not m.group("configuration"):
        raise ValueError(
            f"experiment name {name!r} does not give configuration and repetition; expected e.g. "
            "'Sh1W1r2.5-rep3' (or list the files in a campaign.csv with columns experiment, "
            "configuration, repetition)"
        )
    return m.group("configuration"), int(m.group("repetition"))


def parse_configuration(configuration: str) -> dict[str, Any]:
    """``Sh<i>W<j>r<ratio>`` -> ``{"shields_group": "Sh<i>", "width_group": "W<j>", "r_nominal": r}``.

    Unknown patterns give None values (the configuration is still used as a label).
    """
    m = _CONFIG_RE.search(configuration)
    if not m:
        return {"shields_group": None, "width_group": None, "r_nominal": None}
    return {
        "shields_group": f"Sh{m.group('sh')}",
        "width_group": f"W{m.group('w')}",
        "r_nominal": float(m.group("r")),
    }


@dataclass(frozen=True)
class CampaignEntry:
    """One repetition of the campaign (``error`` set when its experiment file is unusable)."""

    path: Path
    name: str
    configuration: str | None = None
    repetition: int | None = None
    error: str | None = None


def _entry_from_file(
    path: Path, configuration: str | None = None, repetition: int | None = None
) -> CampaignEntry:
    fallback = path.parent.name if path.stem in ("experiment", "exp") else path.stem
    try:
        exp = load_experiment(path)
    except (ValueError, OSError) as exc:  # an unusable file is reported by name, not fatal
        return CampaignEntry(
            path, fallback, configuration, repetition, f"{type(exc).__name__}: {exc}"
        )
    name = exp.name
    try:
        if configuration is None or repetition is None:
            c, r = parse_name(name)
            configuration = configuration if configuration is not None else c
            repetition = repetition if repetition is not None else r
    except ValueError as exc:
        return CampaignEntry(path, name, configuration, repetition, str(exc))
    return CampaignEntry(path, name, configuration, int(repetition))


def _read_table(table: Path) -> list[CampaignEntry]:
    df = pd.read_csv(table)
    if "experiment" not in df.columns:
        raise ValueError(
            f"{table}: a campaign table needs a column 'experiment' (got {list(df.columns)})"
        )
    out = []
    for _, row in df.iterrows():
        p = Path(str(row["experiment"])).expanduser()
        p = p if p.is_absolute() else table.parent / p
        conf = row.get("configuration")
        rep = row.get("repetition")
        out.append(
            _entry_from_file(
                p.resolve(),
                None
                if conf is None or (isinstance(conf, float) and math.isnan(conf))
                else str(conf),
                None if rep is None or (isinstance(rep, float) and math.isnan(rep)) else int(rep),
            )
        )
    return out


def discover(directory: str | Path) -> list[CampaignEntry]:
    """The repetitions of a campaign folder (or of an explicit ``campaign.csv`` table).

    Parameters
    ----------
    directory : path
        A folder holding ``*.toml`` (or ``*/*.toml``) experiment files or a ``campaign.csv``; or the
        path of such a CSV table.

    Returns
    -------
    list of CampaignEntry
        Sorted by configuration and repetition; unusable files are entries with ``error`` set.
        Duplicate names are errors on every entry but the first.

    Raises
    ------
    FileNotFoundError
        If the folder does not exist or holds no experiment file.
    """
    d = Path(directory).expanduser().resolve()
    if d.is_file() and d.suffix.lower() == ".csv":
        entries = _read_table(d)
    elif d.is_dir() and (d / "campaign.csv").is_file():
        entries = _read_table(d / "campaign.csv")
    elif d.is_dir():
        files = sorted(set(d.glob("*.toml")) | set(d.glob("*/*.toml")))
        entries = [_entry_from_file(p) for p in files]
    else:
        raise FileNotFoundError(f"campaign folder {d} does not exist")
    if not entries:
        raise FileNotFoundError(
            f"{d}: no experiment file found (expected *.toml or */*.toml, or a campaign.csv table)"
        )
    seen: dict[str, Path] = {}
    checked = []
    for e in entries:
        if e.error is None and e.name in seen:
            e = CampaignEntry(
                e.path,
                e.name,
                e.configuration,
                e.repetition,
                f"duplicate experiment name {e.name!r} (also in {seen[e.name]})",
            )
        elif e.error is None:
            seen[e.name] = e.path
        checked.append(e)
    return sorted(checked, key=lambda e: (e.configuration or "~", e.repetition or 0, e.name))
