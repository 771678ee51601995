"""Command ``import-pairs``: a folder of car-following pairs (e.g. NGSIM I-80) as a dataset of the study.

Every pair the folder's manifest lists is read and validated exactly as ingest will read it
(:mod:`pipeline.data.pairs`, then the quality checks of ingest); a bad file is refused with one line and
nothing written.  The manifest, the pair files and the folder's ``published/`` results (when it has them) are
copied to the folder the dataset's source names in params.yaml (``data.datasets.ngsim``:
``data_raw/ngsim_i80``), and ``data.dataset`` is switched to it.  ``--pairs N`` keeps the first ``N`` pairs
of the manifest, train and test in the manifest's proportion, for a quick run.
"""

import shutil
from pathlib import Path

from pipeline.commands.fetch import select_dataset
from pipeline.common import config
from pipeline.common.atomic import atomic_dir
from pipeline.common.errors import PipelineError
from pipeline.data.pairs import MANIFEST, read_manifest, read_pairs
from pipeline.data.tidy import process_run

PUBLISHED = "published"


def subset(man, pairs):
    """The first ``pairs`` rows of the manifest, its splits in proportion (at least one test pair)."""
    if pairs is None or pairs >= len(man):
        return man
    if pairs < 2:
        raise PipelineError(f"--pairs {pairs}: keep at least 2 pairs (one train, one test)")
    share = float((man["split"] == "test").mean())
    n_test = min(max(1, round(pairs * share)), pairs - 1)
    keep = list(man.index[man["split"] == "train"][:pairs - n_test]) + list(man.index[man["split"] == "test"][:n_test])
    return man.loc[sorted(keep)]


def target_of(params, name):
    sets = config.section(params, "data", "datasets")
    if name not in sets:
        raise PipelineError(f"{config.PARAMS_FILE}: data.datasets has no {name!r}; add an entry whose source is the "
                            "folder to import into (see data.datasets.ngsim)")
    folders = [s for s in sets[name].get("sources", []) if s.get("format") == "pairs"]
    if len(folders) != 1:
        raise PipelineError(f"{config.PARAMS_FILE}: data.datasets.{name} needs one source with format: pairs")
    return Path(folders[0]["path"])


def main(params, source, name="ngsim", pairs=None):
    """Validate, copy and select; return ``(target, train pairs, test pairs)``."""
    src = Path(source)
    man = subset(read_manifest(src), pairs)
    ing = config.section(params, "ingest")
    for raw in read_pairs(src, manifest=man):   # as ingest will read them
        process_run(raw, params["sample_time"], ing["max_gap"], ing["quality"])
    target = target_of(params, name)
    with atomic_dir(target) as tmp:
        man.to_csv(tmp / MANIFEST, index=False)
        for rel in man["path"]:
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src / rel, tmp / rel)
        if (src / PUBLISHED).is_dir():
            shutil.copytree(src / PUBLISHED, tmp / PUBLISHED)
    select_dataset(name)
    return target, int((man["split"] == "train").sum()), int((man["split"] == "test").sum())
