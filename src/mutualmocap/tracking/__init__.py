"""The body tracker (issue 4): segmentation, a body-part forest, joint proposals, skeletons."""

from .body_tracker import BONES, JOINT_NAMES, BodyTracker, TrackedPerson, Tracker
from .model import TrackerModel, shipped_model_path
from .one_euro import OneEuroFilter
from .segmentation import PersonSegment, PersonSegmenter

__all__ = ["BONES", "JOINT_NAMES", "BodyTracker", "OneEuroFilter", "PersonSegment", "PersonSegmenter",
           "TrackedPerson", "Tracker", "TrackerModel", "shipped_model_path"]
