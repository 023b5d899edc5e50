"""StereoPerception: the Drake LeafSystem around perception/pipeline.py (the only Drake import here).

    left_eye.color_image  (ImageRgba8U) --> +-------------------+
                                            | StereoPerception  | --> observed_objects
    right_eye.color_image (ImageRgba8U) --> +-------------------+     (list[ObservedObject])
                                                                  --> perception_result
                                                                      (PerceptionResult)

The robot knows the object ids and colours (given at construction) and its own eyes (intrinsics and
head pose, a StereoRig), never the objects' positions. The output is recomputed only when an image
changes (Drake caches it on the input ports), so a snapshot costs one perception run.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from perception.camera import StereoRig
from perception.pipeline import PerceptionResult, StereoPerceiver


class StereoPerception(LeafSystem):
    """Observed objects (relaff_drake.observation.ObservedObject) from the two eyes' colour images."""

    def __init__(self, rig: StereoRig, colours: dict[str, tuple[float, float, float]]):
        """
        Args:
            rig: the two eyes (perception.camera.StereoRig; diagrams.cameras.stereo_rig builds it
                from the robot's head kinematics).
            colours: object id -> RGB in [0, 1] (the scene's colours).
        """
        super().__init__()
        self.set_name("stereo_perception")
        self._perceiver = StereoPerceiver(rig, colours)
        self._left = self.DeclareAbstractInputPort("left_eye.color_image", AbstractValue.Make(ImageRgba8U()))
        self._right = self.DeclareAbstractInputPort("right_eye.color_image", AbstractValue.Make(ImageRgba8U()))
        # The full result (regions, disparity, timings) for displays and tests; the objects port
        # reads it, so both are computed once per pair of images.
        self._result = self.DeclareAbstractOutputPort(
            "perception_result", lambda: AbstractValue.Make(None), self._calc_result,
            prerequisites_of_calc={self.input_port_ticket(self._left.get_index()),
                                   self.input_port_ticket(self._right.get_index())})
        self._objects = self.DeclareAbstractOutputPort(
            "observed_objects", lambda: AbstractValue.Make([]), self._calc_objects,
            prerequisites_of_calc={self._result.cache_entry().ticket()})

    def left_image_input_port(self):
        return self._left

    def right_image_input_port(self):
        return self._right

    def observed_objects_output_port(self):
        return self._objects

    def perception_result_output_port(self):
        return self._result

    def result(self, context) -> PerceptionResult:
        """The full perception result (regions, disparity, timings) for the images in ``context``."""
        return self._result.Eval(context)

    def _calc_result(self, context, value):
        left = self._left.Eval(context)
        right = self._right.Eval(context)
        if left.width() == 0 or right.width() == 0:
            raise RuntimeError("StereoPerception: both eye images must be connected and non-empty")
        value.set_value(self._perceiver.perceive(_rgb(left), _rgb(right)))

    def _calc_objects(self, context, value):
        value.set_value(list(self._result.Eval(context).objects))


def _rgb(image: ImageRgba8U) -> np.ndarray:
    return np.ascontiguousarray(image.data[:, :, :3])
