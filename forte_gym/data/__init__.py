"""OGM datasets: the OGM-Turtlebot2 layout (writer, reader) and the window Dataset.

``OGMWindowDataset`` imports torch; import it from ``forte_gym.data.dataset`` or here.
"""
from forte_gym.data.layout import (
    SPLITS,
    DatasetFormatError,
    DatasetWriter,
    SplitData,
    clean_scans,
    clean_states,
    read_split,
)


def __getattr__(name: str):
    if name == "OGMWindowDataset":
        from forte_gym.data.dataset import OGMWindowDataset

        return OGMWindowDataset
    raise AttributeError(name)


__all__ = [
    "SPLITS",
    "DatasetFormatError",
    "DatasetWriter",
    "OGMWindowDataset",
    "SplitData",
    "clean_scans",
    "clean_states",
    "read_split",
]
