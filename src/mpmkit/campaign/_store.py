"""A campaign's file: its signature, its parts (one small Parquet file per finished case,
in ``FILE.parquet.parts/``) and the merged ``FILE.parquet``."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from mpmkit.campaign._settings import CampaignSettings
from mpmkit.errors import DataError, SettingsError
from mpmkit.files import write_atomic, write_text_atomic
from mpmkit.models import ProcessModel, model_to_dict

__all__ = ["RULES", "campaign_summary", "model_digest", "read_campaign", "signature"]

#: Version of the verdict rules a campaign's rows are judged by (bumped when a rule
#: changes what a case's rows say: partial correlation against a closed-loop null).
RULES = "2026-12-15"
#: Parquet metadata key of a merged campaign file's signature.
_SIGNATURE_KEY = b"mpmkit-campaign"


def signature(settings: CampaignSettings) -> dict:
    """What makes the cases of a campaign what they are (its cache key beyond the case).

    For a campaign over a model file, the model itself (a digest of every number in it,
    its tuning included) and the spread of the drawn changes; ``n_cases`` is not in it.

    Returns
    -------
    dict
        JSON-ready: seed, hours, noise, null share, draw, rules (and model, plant,
        excitation where they are not the mill's defaults).

    Examples
    --------
    >>> sig = signature(CampaignSettings(10, seed=3, hours=(12,)))
    >>> sig["seed"], sig["hours"], sig["draw"]
    (3, [12.0], 'craig-macleod-v1')
    """
    seed, hours, noise, null_share = (
        settings.seed, settings.hours, settings.noise, settings.null_share
    )  # fmt: skip
    plant, excitation, model = settings.plant, settings.excitation, settings.model
    sig = {
        "seed": int(seed),
        "hours": [float(h) for h in hours],
        "noise": {k: float(v) for k, v in sorted((noise or {}).items())},
        "null_share": float(null_share),
        "draw": "craig-macleod-v1" if plant is None else "physical-v1",
        # the verdict rules the rows were judged by: a rule change is another campaign
        "rules": RULES,
    }
    if model is not None:
        sig["draw"] = "generic-v1"
        sig["model"] = model.name
        sig["model_digest"] = model_digest(model)
        sig["spread"] = float(settings.spread)
    if plant is not None:
        sig["plant"] = plant
    if excitation != "dither":
        sig["excitation"] = excitation
    return sig


def model_digest(model: ProcessModel) -> str:
    """SHA-256 of the model's every number and name (its experiments' tuning included).

    Returns
    -------
    str
        64 hexadecimal digits: another number anywhere in the model, another digest.

    Examples
    --------
    >>> from mpmkit.models import mill
    >>> len(model_digest(mill())), model_digest(mill()) == model_digest(mill())
    (64, True)
    """
    d = model_to_dict(model)
    if model.experiment is not None:
        d["experiment"] = dataclasses.asdict(model.experiment)
    text = json.dumps(d, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def _signature_text(sig: dict) -> str:
    noise = ",".join(f"{k}={v!r}" for k, v in sig["noise"].items()) or "none"
    hours = ",".join(repr(h) for h in sig["hours"])
    text = f"seed {sig['seed']}, hours {hours}, noise {noise}, null share {sig['null_share']!r}"
    text += f", plant {sig['plant']}" if sig.get("plant") else ""
    if sig.get("model"):
        text += f", model {sig['model']} ({sig['model_digest'][:12]}), spread {sig['spread']!r}"
    text += f", excitation {sig.get('excitation', 'dither')}"
    return text + f", rules of {sig.get('rules', 'before 2026-12-15')}"


def _stored_signature(out: Path) -> dict | None:
    meta_file = _parts_dir(out) / "campaign.json"
    if meta_file.exists():
        try:
            sig = json.loads(meta_file.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError, UnicodeDecodeError):
            raise DataError(f"{meta_file}: unreadable campaign signature") from None
        if not isinstance(sig, dict) or not {"seed", "hours", "noise", "null_share"} <= set(sig):
            raise DataError(f"{meta_file}: not a campaign signature")
        return sig
    if out.exists():
        try:
            raw = (pq.read_schema(out).metadata or {}).get(_SIGNATURE_KEY)
        except (pa.ArrowInvalid, OSError) as exc:
            raise DataError(f"{out}: not a campaign file ({exc})") from None
        if raw is None:
            return None
        try:
            sig = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise DataError(f"{out}: its campaign signature is not valid JSON") from None
        if not isinstance(sig, dict) or not {"seed", "hours", "noise", "null_share"} <= set(sig):
            raise DataError(f"{out}: its campaign signature is not a campaign's")
        return sig
    return None


def _claim(out: Path, sig: dict, force: bool) -> None:
    """Refuse to mix two campaigns in ``out``; record ``sig`` as its signature."""
    stored = _stored_signature(out)
    if stored is not None and stored != sig and not force:
        raise SettingsError(
            f"{out} holds another campaign ({_signature_text(stored)}); this run asks "
            f"{_signature_text(sig)}. Use another --out, or --force to start it afresh",
            parameter="out",
        )
    if out.exists() and stored is None:
        try:
            cols = set(pq.read_schema(out).names)
        except (pa.ArrowInvalid, OSError) as exc:
            raise DataError(f"{out}: not a campaign file ({exc})") from None
        if not {"key", "method"} <= cols:
            raise SettingsError(
                f"{out} exists and is not a campaign file; use another --out (--force "
                "overwrites campaign files only)",
                parameter="out",
            )
    if force and stored != sig:
        out.unlink(missing_ok=True)
        shutil.rmtree(_parts_dir(out), ignore_errors=True)
    parts = _parts_dir(out)
    parts.mkdir(parents=True, exist_ok=True)
    write_text_atomic(parts / "campaign.json", json.dumps(sig))


def _parts_dir(out: Path) -> Path:
    return out.with_name(out.name + ".parts")


def read_campaign(out: str | Path) -> pd.DataFrame:
    """All rows written so far: the merged file plus parts of an unfinished run.

    Returns
    -------
    pandas.DataFrame
        One row per case × method (the last written of each); empty when nothing is.

    Examples
    --------
    >>> read_campaign("no-such-campaign.parquet").empty
    True
    """
    out = Path(out)
    frames = []
    if out.exists():
        try:
            frames.append(pd.read_parquet(out))
        except Exception as exc:
            raise DataError(f"{out}: not a campaign file: {exc}") from None
    parts = _parts_dir(out)
    if parts.exists():
        frames += [pd.read_parquet(p) for p in sorted(parts.glob("*.parquet"))]
    if not frames:
        return pd.DataFrame()
    df = pd.concat(frames, ignore_index=True)
    if not {"key", "method"} <= set(df.columns):
        raise DataError(
            f"{out}: not a campaign file (no 'key' and 'method' columns); campaign files "
            "are written by mpmkit campaign --out"
        )
    return df.drop_duplicates(subset=["key", "method"], keep="last").reset_index(drop=True)


def _write_part(out: Path, rows: list[dict]) -> None:
    parts = _parts_dir(out)
    parts.mkdir(parents=True, exist_ok=True)
    name = rows[0]["key"].replace("|", "_").replace("=", "-").replace(",", "+").replace("/", "-")
    write_atomic(parts / f"{name}.parquet", pd.DataFrame(rows).to_parquet)


def _merge(out: Path, sig: dict | None = None) -> pd.DataFrame:
    df = read_campaign(out)
    if df.empty:
        return df
    df = df.sort_values(["case", "hours", "noise", "method"]).reset_index(drop=True)
    table = pa.Table.from_pandas(df, preserve_index=False)
    if sig is not None:
        meta = {**(table.schema.metadata or {}), _SIGNATURE_KEY: json.dumps(sig).encode()}
        table = table.replace_schema_metadata(meta)
    write_atomic(out, lambda tmp: pq.write_table(table, tmp))
    parts = _parts_dir(out)
    if parts.exists():
        for p in parts.glob("*.parquet"):
            p.unlink()
        (parts / "campaign.json").unlink(missing_ok=True)
        try:
            parts.rmdir()
        except OSError:
            pass
    return df


def _has_rows(out: Path) -> bool:
    return out.exists() or any(_parts_dir(out).glob("*.parquet"))


def campaign_summary(df: pd.DataFrame) -> str:
    """What a campaign table holds: cases, cases with errors, and the first error.

    Returns
    -------
    str
        ``N cases (M with errors)``, then the first error's case, method and text.

    Examples
    --------
    >>> import pandas as pd
    >>> rows = pd.DataFrame({"key": ["a", "a", "b"], "case": [0, 0, 1],
    ...                      "method": ["pmr", "pcc", "pmr"], "error": [None, None, "boom"]})
    >>> print(campaign_summary(rows))
    2 cases (1 with errors)
    first error: case 1 pmr: boom
    """
    if df.empty:
        return "0 cases"
    failed = df.loc[df["error"].notna()]
    errors = int(failed["key"].nunique())
    text = f"{df['key'].nunique()} cases ({errors} with errors)"
    if errors:
        first = failed[["case", "method", "error"]].iloc[0]
        text += f"\nfirst error: case {first['case']} {first['method']}: {first['error']}"
    return text
