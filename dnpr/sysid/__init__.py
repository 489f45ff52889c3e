"""System identification: robot PD gains from tracking logs, box friction (and mass) from
observed slides.

    import dnpr.sysid as sysid
    sysid.excitation(10.0).to_servoj_csv("excite.csv")      # run it on the robot, log it
    fit = sysid.identify_gains("log.csv", out="gains.yaml")  # -> env: {kp, kd}
    cfg = sysid.apply_fragment(dnpr.config.load_config("configs/gpu.yaml"), "gains.yaml")
"""

from dnpr.sysid.arm import ArmModel, get_arm, synthesize_log
from dnpr.sysid.motions import Excitation, Motion, excitation, motion_from_qdd, slide_motion
from dnpr.sysid.fragment import apply_fragment, fragment_overrides, read_fragment, write_fragment
from dnpr.sysid.gains import GainsFit, identify_gains
from dnpr.sysid.logs import LogError, TrackingLog, read_log, write_log
from dnpr.sysid.friction import ObjectFit, identify_object
from dnpr.sysid.box_fit import synthesize_observation
from dnpr.sysid.observe import (BoxObservation, ObservationError, load_motion,
                                load_observation, save_motion, save_observation)

__all__ = [
    "ArmModel", "get_arm", "synthesize_log", "Excitation", "Motion", "excitation",
    "motion_from_qdd", "slide_motion", "apply_fragment", "fragment_overrides",
    "read_fragment", "write_fragment", "GainsFit", "identify_gains", "LogError",
    "TrackingLog", "read_log", "write_log", "ObjectFit", "identify_object",
    "synthesize_observation", "BoxObservation", "ObservationError", "load_observation",
    "save_observation", "load_motion", "save_motion",
]
