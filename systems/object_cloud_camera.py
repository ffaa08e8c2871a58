"""The camera system: one depth frame in, the segmented object cloud T0 out.

Input ``camera.point_cloud`` (a Drake PointCloud in the world frame, from the sim or the hardware
station alike); output ``object_cloud`` (abstract: an
:class:`~hardprobe.perception.ObjectCloud`, or None until the capture). Rendering a frame costs
~0.3 s (docs/design.md §5), so the system pulls its input once: a periodic unrestricted update at or
after ``capture_time`` segments the frame with :func:`hardprobe.perception.segment_object` and
stores T0 in the Context. Nothing evaluates the camera during probing (the sim session then
removes the render engine: :func:`hardprobe.station.sim_station.stop_rendering`). Not an
initialization update: the hardware station's camera system captures its frame in one, and
initialization updates all read the Context as it was before any of them.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.perception import PointCloud
from pydrake.systems.framework import LeafSystem

from hardprobe.perception import SegmentationConfig, segment_object


class _Captured:
    """The abstract state: T0 or None. Shared, not copied: it is replaced, never changed, so
    Drake's two clones per periodic update are free (a deep copy of T0 took ~60 us, x200 per
    robot second; issue 13)."""

    def __init__(self, cloud=None, logged=None) -> None:
        self.cloud = cloud
        #: The cloud the capture takes instead of the camera's frame (a logged T0), or None.
        self.logged = logged

    def __deepcopy__(self, memo) -> _Captured:
        return self


class ObjectCloudCamera(LeafSystem):
    """Segments the raw object cloud T0 (W, m) from the station's camera, once."""

    def __init__(
        self,
        config: SegmentationConfig | None = None,
        capture_time: float = 0.0,
        period: float = 0.01,
    ) -> None:
        super().__init__()
        self._config = config or SegmentationConfig()
        self._capture_time = capture_time
        self._cloud_in = self.DeclareAbstractInputPort(
            "camera.point_cloud", AbstractValue.Make(PointCloud())
        )
        self._state = self.DeclareAbstractState(AbstractValue.Make(_Captured()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._capture)
        self.DeclareAbstractOutputPort(
            "object_cloud", lambda: AbstractValue.Make(None), self._output
        )

    def set_cloud(self, context, cloud, captured: bool = True) -> None:
        """Gives ``context`` a resumed session's logged T0 ``cloud``; the camera's frame is then
        never read. ``captured``: T0 is there from the start (a run restarted after a probe);
        else the capture takes it when it would have read the frame, so a system reading T0
        sees it on the step it did in the uninterrupted run (a run restarted from time 0)."""
        value = _Captured(cloud) if captured else _Captured(logged=cloud)
        context.get_mutable_abstract_state(self._state).set_value(value)

    def _capture(self, context, state) -> None:
        captured = context.get_abstract_state(self._state).get_value()
        if captured.cloud is not None:
            return
        if context.get_time() < self._capture_time:
            return
        if captured.logged is not None:
            cloud = captured.logged
        else:
            points = np.asarray(self._cloud_in.Eval(context).xyzs()).T
            # Pixels with no return are +-inf in a Drake cloud: normal for a camera, not bad input.
            points = points[np.all(np.isfinite(points), axis=1)]
            cloud = segment_object(points, self._config)
        state.get_mutable_abstract_state(self._state).set_value(_Captured(cloud))

    def _output(self, context, output) -> None:
        output.set_value(context.get_abstract_state(self._state).get_value().cloud)
