"""ROS 1 and ROS 2 bags in and out (needs the ``ros`` extra: ``pip install 'multipred[ros]'``).

:func:`import_bags` turns a robot's recording into a :class:`~multipred.data.Dataset`, one
sample per whisk at peak protraction, using a topics file (:func:`read_topics`, every key in
:mod:`multipred.data.bags.topics`) or a preset (:func:`preset`, ``"whiskeye"``);
:func:`write_bag` writes a Dataset as a ROS 2 bag with the WhiskEye's topics. Nothing here
imports ``rosbags`` until a bag is read or written.
"""

from multipred.data.bags.errors import BagError
from multipred.data.bags.reader import format_report, import_bags
from multipred.data.bags.topics import PRESETS, WHISKEYE, Topics, parse_topics, preset, read_topics
from multipred.data.bags.writer import SIMULATOR_TOPICS, write_bag

__all__ = ["PRESETS", "SIMULATOR_TOPICS", "WHISKEYE", "BagError", "Topics", "format_report",
           "import_bags", "parse_topics", "preset", "read_topics", "write_bag"]
