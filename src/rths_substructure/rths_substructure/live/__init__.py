"""A live view of a running test: the recorder's topics over the Foxglove WebSocket protocol.

The recorder hands every message it records to the view (:mod:`.view`, ``LiveView.offer``)
as well, serialized, as it received it. ``offer`` only appends to a bounded queue
(:mod:`.queue`): when the queue is full the message is dropped *for the viewer* and counted,
so a slow or disconnected viewer never holds up the thread that received the message, and
never costs the bag a step (the bag has a queue of its own,
:class:`~rths_substructure.recording.bag.BagWriterThread`). A thread of its own drains the
queue, logs each message unchanged (CDR, with the ``ros2msg`` schema a bag stores) to a
channel of the same topic on a ``foxglove-sdk`` WebSocket server, and derives two channels a
bag does not hold (their settings and schemas in :mod:`.config`):

* ``/rths/live/delay``: the delay of Eq. 17 (:func:`rths_compensator.metrics.mean_delay` over
  the run's band, on an H1 estimate of desired to measured) and the relative RMS error of
  Eq. 18, over a moving window of the last few seconds (:mod:`.delay`);
* ``/rths/live/status``: the run state, whether an interlock tripped, and how many messages
  the viewer missed (published on each change and every second).

A topic costs the thread a check only while no viewer subscribes to it, and the delay is
derived only while one watches it. The status topics (``/rths/run_info``, ``/rths/run_state``,
``/rths/interlock``, ...) are latched in ROS; a viewer that connects mid-run is sent their
last messages when it subscribes. The foxglove server itself buffers a bounded number of
messages per client and drops the oldest for a client that reads slowly.

Because the loop topics keep their names and types, the same Foxglove layout
(``config/foxglove/rths_layout.json``) shows a live run and a recorded MCAP bag.

This module is pure Python (no ``rclpy``); ``foxglove`` and the metrics are imported when a
view starts, so a recorder without ``live`` does not load them.
"""
