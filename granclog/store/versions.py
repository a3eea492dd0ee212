"""What made a run file: the software that wrote it (``/granclog/provenance``) and its model version."""

from __future__ import annotations

from granclog import MODEL_VERSION, __version__

from .data import RunData
from .layout import read_attrs

#: the packages whose versions /granclog/provenance records (beside granclog and python)
PROVENANCE_PACKAGES = ("numpy", "numba", "h5py", "scipy")


def provenance() -> dict[str, str]:
    """The versions of the software that writes run files in this process.

    Returns
    -------
    dict of str to str
        ``granclog``, ``python`` and each of :data:`PROVENANCE_PACKAGES`
        (from the installed distributions' metadata, without importing them;
        ``"not installed"`` for a missing one).
    """
    import platform
    from importlib import metadata

    out = {"granclog": __version__, "python": platform.python_version()}
    for dist in PROVENANCE_PACKAGES:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def provenance_changes(data: RunData) -> str:
    """How the installed versions differ from those that last wrote ``data``.

    Parameters
    ----------
    data : RunData
        A loaded run file.

    Returns
    -------
    str
        E.g. ``"numpy 2.4.6 -> 2.5.0, python 3.11.7 -> 3.12.1"``; empty when
        nothing differs or the file records no versions (schema 1).
    """
    if not data.provenance:
        return ""
    now = provenance()
    return ", ".join(f"{k} {data.provenance.get(k, 'unrecorded')} -> {v}" for k, v in now.items()
                     if str(data.provenance.get(k)) != v)


def write_provenance(gg, since_avalanche: int) -> None:
    """This process's :func:`provenance` in ``gg/provenance``; other versions found
    there move to the next numbered subgroup (``since_avalanche``: the
    avalanches the file's engine had run when this writer took over)."""
    now = provenance()
    pv = gg.require_group("provenance")
    before = read_attrs(pv)
    if {k: v for k, v in before.items() if k != "since_avalanche"} == now:
        return
    if before:
        earlier = pv.create_group(str(len(pv)))
        for k, v in before.items():
            earlier.attrs[k] = v
    for k in list(pv.attrs):
        del pv.attrs[k]
    for k, v in now.items():
        pv.attrs[k] = v
    pv.attrs["since_avalanche"] = int(since_avalanche)


def require_model_version(data: RunData, action: str) -> None:
    """Refuse to ``action`` a run file made by another model version.

    Parameters
    ----------
    data : RunData
        The loaded run file.
    action : str
        What was to be done, for the message (``"resume or extend"``).

    Raises
    ------
    ModelVersionError
        ``data.model_version`` is not this granclog's ``MODEL_VERSION``.
    """
    if data.model_version != MODEL_VERSION:
        from granclog.errors import ModelVersionError

        raise ModelVersionError(
            f"{data.path}: made by model version {data.model_version}, this granclog runs model "
            f"version {MODEL_VERSION}; cannot {action} it (start a new run file with -o)"
        )


def describe_versions(versions: dict) -> str:
    """Model versions and their file counts, as text for a message.

    Parameters
    ----------
    versions : dict of int to int
        ``{model version: file count}``, not empty.

    Returns
    -------
    str
        E.g. ``"1 (3 files) and 2 (5 files)"``, versions in increasing order.
    """
    parts = [f"{v} ({n} file{'s' if n != 1 else ''})" for v, n in sorted(versions.items())]
    return ", ".join(parts[:-1]) + " and " + parts[-1] if len(parts) > 1 else parts[0]
