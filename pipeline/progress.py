"""Progress bars (tqdm) that the CLI's --quiet switches off."""

from tqdm.auto import tqdm

ENABLED = True


def progress(iterable=None, **kwargs):
    """``tqdm(iterable, **kwargs)``: off under ``--quiet`` and when stderr is not a terminal."""
    kwargs.setdefault("disable", None if ENABLED else True)  # None: off when not a terminal
    kwargs.setdefault("leave", False)
    return tqdm(iterable, **kwargs)
