"""Progress bars (tqdm) that the CLI's --quiet switches off."""

from tqdm.auto import tqdm

ENABLED = True


def progress(iterable=None, **kwargs):
    """``tqdm(iterable, **kwargs)``, disabled under ``--quiet``."""
    kwargs.setdefault("disable", not ENABLED)
    kwargs.setdefault("leave", False)
    return tqdm(iterable, **kwargs)
