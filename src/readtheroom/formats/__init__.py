"""The documented file formats (docs/formats.md): keypoints Parquet, annotations CSV,
dataset manifest. Every producer and consumer goes through these modules."""

from readtheroom.formats.annotations import (
    ANNOTATION_COLUMNS,
    CUES,
    DECISIONS,
    PREAMBLES,
    SIGNALS,
    read_annotations,
    write_annotations,
)
from readtheroom.formats.keypoints import (
    KEYPOINT_COLUMNS,
    observations_from_table,
    read_keypoints,
    table_from_observations,
    write_keypoints,
)
from readtheroom.formats.manifest import Dataset, EpisodeEntry, PersonEntry, read_dataset

__all__ = [
    "ANNOTATION_COLUMNS",
    "CUES",
    "DECISIONS",
    "KEYPOINT_COLUMNS",
    "PREAMBLES",
    "SIGNALS",
    "Dataset",
    "EpisodeEntry",
    "PersonEntry",
    "observations_from_table",
    "read_annotations",
    "read_dataset",
    "read_keypoints",
    "table_from_observations",
    "write_annotations",
    "write_keypoints",
]
