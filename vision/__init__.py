"""Vision: the iCub camera model, the virtual bird's-eye camera from the kinematics
(paper 1 eqs. 1-3), the G correction from ArUco table markers (eq. 4), the table
calibration file, and RGB dirt segmentation for the metrics.
"""

from tableclean.vision.calibration_figure import calibration_figure, save_png
from tableclean.vision.dirt_segmentation import DirtSegmentation, DirtSegmenter, SegmentationConfig
from tableclean.vision.g_correction import GCorrection, GCorrectionConfig, fit_g_correction
from tableclean.vision.homography import (
    HomographyFit,
    apply_homography,
    dlt_homography,
    fit_homography,
    normalized,
)
from tableclean.vision.marker_detection import DetectedMarker, DetectorConfig, MarkerDetector
from tableclean.vision.pinhole_camera import LEFT_SECTION, RIGHT_SECTION, PinholeCamera
from tableclean.vision.table_calibration import (
    SCHEMA_VERSION,
    MarkerObservations,
    MarkerView,
    TableCalibration,
    calibrate_table,
    marker_errors,
    observe_markers,
)
from tableclean.vision.table_markers import (
    ARUCO_DICTIONARY,
    TableMarkers,
    aruco_dictionary,
    check_marker_positions,
)
from tableclean.vision.virtual_camera import (
    VIRTUAL_FRAME,
    HomographyInputs,
    RemapMaps,
    VirtualCamera,
    VirtualImageFrame,
)

__all__ = [
    "ARUCO_DICTIONARY",
    "LEFT_SECTION",
    "RIGHT_SECTION",
    "SCHEMA_VERSION",
    "VIRTUAL_FRAME",
    "DetectedMarker",
    "DetectorConfig",
    "DirtSegmentation",
    "DirtSegmenter",
    "GCorrection",
    "GCorrectionConfig",
    "HomographyFit",
    "HomographyInputs",
    "MarkerDetector",
    "MarkerObservations",
    "MarkerView",
    "PinholeCamera",
    "RemapMaps",
    "SegmentationConfig",
    "TableCalibration",
    "TableMarkers",
    "VirtualCamera",
    "VirtualImageFrame",
    "apply_homography",
    "aruco_dictionary",
    "calibrate_table",
    "calibration_figure",
    "check_marker_positions",
    "dlt_homography",
    "fit_g_correction",
    "fit_homography",
    "marker_errors",
    "normalized",
    "observe_markers",
    "save_png",
]
