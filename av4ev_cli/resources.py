"""Find track and vehicle files by name or path, and open them.

A name like ``purdue-gp`` or ``av4ev-gokart`` is looked up, in order, in
``./tracks`` (or ``./calibrations``), then the user's config folder, then the
set shipped with the package. Anything that exists as a file is used as a path.
The search folders are passed in (:class:`SearchPath`), so tests and the CLI's
environment decide where to look; this module never touches the terminal.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from av4ev_cli.errors import InputError

Kind = Literal["tracks", "calibrations"]
SUFFIXES = (".yaml", ".yml")


def shipped_dir(kind: Kind) -> Path:
    """Folder of the files shipped with the package (wheel) or the source checkout."""
    pkg = Path(__file__).resolve().parent
    inside = pkg / "_shipped" / kind
    if inside.is_dir():
        return inside
    return pkg.parent / kind  # source checkout / editable install


@dataclass(frozen=True)
class SearchPath:
    """Where names are looked up: (label, folder) pairs in priority order."""

    dirs: tuple[tuple[str, Path], ...]

    @classmethod
    def default(cls, kind: Kind, cwd: Path, config_dir: Path) -> SearchPath:
        return cls(
            (
                ("local", cwd / kind),
                ("user", config_dir / kind),
                ("shipped", shipped_dir(kind)),
            )
        )

    def resolve(self, ref: str | Path, what: str = "file") -> Path:
        """Path for a name or path; InputError listing where it looked if not found."""
        text = str(ref)
        if not text.strip():
            raise InputError(f"empty {what} name")
        p = Path(text).expanduser()
        if p.is_file():
            return p
        if p.exists():
            raise InputError(f"is not a file, expected a {what}", text)
        looks_like_name = "/" not in text and "\\" not in text and p.suffix.lower() in ("",) + SUFFIXES
        if looks_like_name:
            stem = p.stem if p.suffix.lower() in SUFFIXES else p.name
            for _, folder in self.dirs:
                for suffix in SUFFIXES:
                    cand = folder / f"{stem}{suffix}"
                    if cand.is_file():
                        return cand
            places = ", ".join(str(d) for _, d in self.dirs)
            raise InputError(f"no {what} of that name (looked in {places})", text)
        raise InputError("file not found", text)

    def listing(self) -> list[tuple[str, str, Path, bool]]:
        """(label, name, path, shadowed) for every file found; shadowed = hidden by an earlier folder."""
        seen: set[str] = set()
        out = []
        for label, folder in self.dirs:
            if not folder.is_dir():
                continue
            for f in sorted(folder.iterdir()):
                if f.suffix.lower() in SUFFIXES and f.is_file():
                    out.append((label, f.stem, f, f.stem in seen))
                    seen.add(f.stem)
        return out


def open_track(ref: str | Path, search: SearchPath):
    """Load a track by name, YAML path, or TUM racetrack-database CSV path."""
    from av4ev_cli.track import load_track

    text = str(ref)
    if text.lower().endswith((".csv", ".txt")):
        from av4ev_cli.track_import import import_tum_csv  # scipy: only for CSV input

        p = Path(text).expanduser()
        if not p.is_file():
            raise InputError("file not found", text)
        return import_tum_csv(p)
    return load_track(search.resolve(ref, "track"))


def open_vehicle(ref: str | Path, search: SearchPath):
    """Load a vehicle file by name or path."""
    from av4ev_cli.vehicle import load_vehicle

    return load_vehicle(search.resolve(ref, "vehicle file"))
