"""capslight.models: ResUNet backbone, differentiable matching layer, coarse-to-fine CAPSNet."""

from capslight.models.backbone import COARSE_STRIDE, FINE_STRIDE, ResUNet, covered_hw
from capslight.models.caps_net import CAPSNet
from capslight.models.matching_layer import Matcher, MatchResult, match_full, match_window

__all__ = ["CAPSNet", "ResUNet", "Matcher", "MatchResult", "match_full", "match_window", "COARSE_STRIDE",
           "FINE_STRIDE", "covered_hw"]
