"""Demonstration datasets and the skill-window view over them.

``collect_dataset`` (in :mod:`reskill_bench.data.collect`) writes them; ``load_dataset`` reads them;
``windows_from_dataset`` cuts H-step (skill state, action) windows, split by episode.
"""

from reskill_bench.data.dataset import (
    Dataset, Episode, load_dataset, read_metadata, split_episodes, windows_from_dataset,
)
from reskill_bench.data.windows import Windows


def collect_dataset(*args, **kwargs):
    """See :func:`reskill_bench.data.collect.collect_dataset` (imported lazily: it pulls in the tasks)."""
    from reskill_bench.data.collect import collect_dataset as _collect

    return _collect(*args, **kwargs)


__all__ = ["Dataset", "Episode", "Windows", "collect_dataset", "load_dataset", "read_metadata", "split_episodes",
           "windows_from_dataset"]
