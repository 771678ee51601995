"""Command ``fetch-paper-data``: place the paper's G1.mat in data_raw/ and select it.

The file is published by the paper's authors (MIT licence) and is not
redistributed here.  It is downloaded from their public repository, or copied
from ``--from PATH``, checked against its sha256, and ``data.dataset`` in
params.yaml is switched to ``g1``.
"""

import re
import shutil
import urllib.error
import urllib.request
from pathlib import Path

from pipeline import config
from pipeline.atomic import atomic_path, file_digest
from pipeline.errors import PipelineError

URL = "https://raw.githubusercontent.com/CL2-UWaterloo/GP-MPC-of-Platooning/main/GP_training/G1.mat"
PAGE = "https://github.com/CL2-UWaterloo/GP-MPC-of-Platooning (file GP_training/G1.mat)"
SHA256 = "630db2e3f957435eee62c32b7dab35e97feb4faa3eb5f36b26904814da8fae96"
TARGET = Path("data_raw/G1.mat")


def select_dataset(name, params_file=config.PARAMS_FILE):
    """Set ``data.dataset`` in params.yaml to ``name``, keeping the file's comments."""
    text = Path(params_file).read_text()
    new, n = re.subn(r"(?m)^(  dataset:\s*)(\S+)", lambda m: m.group(1) + name, text, count=1)
    if n != 1:
        raise PipelineError(f"{params_file}: could not find the data.dataset line to switch it to {name!r}")
    if new != text:
        with atomic_path(params_file) as tmp:
            tmp.write_text(new)


def main(source=None, timeout=30.0):
    """Fetch (or copy) G1.mat, verify it, select it; return the target path."""
    with atomic_path(TARGET) as tmp:
        if source:
            src = Path(source)
            if not src.is_file():
                raise PipelineError(f"{src}: file not found")
            shutil.copyfile(src, tmp)
            origin = str(src)
        else:
            try:
                with urllib.request.urlopen(URL, timeout=timeout) as resp, open(tmp, "wb") as f:
                    shutil.copyfileobj(resp, f)
            except (urllib.error.URLError, OSError, TimeoutError) as exc:
                reason = getattr(exc, "reason", exc)
                raise PipelineError(
                    f"could not download G1.mat ({reason}); download it by hand from {PAGE} and run "
                    "`python -m pipeline fetch-paper-data --from PATH`") from None
            origin = URL
        digest = file_digest(tmp, "sha256")
        if digest != SHA256:
            raise PipelineError(f"{origin}: sha256 {digest} does not match the published {SHA256}; not installed")
    select_dataset("g1")
    return TARGET, origin
