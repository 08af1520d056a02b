"""A stand-in for rclpy, tf2_ros and the ROS message modules, enough to build the semnav node
and drive its callbacks (rclpy cannot be installed on the project's machines).

Messages are strict: each class is built from the message's definition (rosbags' Humble
typestore for the standard ones, the package's own msg/ and action/ files for
semnav_interfaces, the published definition for ackermann_msgs), and setting a field that
the definition lacks, or a value of the wrong type (rclpy's rules: a float field takes a
float only, an integer field an int in range, a byte field one byte), raises, as rclpy does.
"""

from __future__ import annotations

import sys
import types
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
INTERFACES = ROOT / "ros2" / "semnav_interfaces"

ACKERMANN = {
    "ackermann_msgs/msg/AckermannDrive": "float32 steering_angle\nfloat32 steering_angle_velocity\n"
                                         "float32 speed\nfloat32 acceleration\nfloat32 jerk\n",
    "ackermann_msgs/msg/AckermannDriveStamped": "std_msgs/Header header\nackermann_msgs/AckermannDrive drive\n",
}
INT_RANGES = {"int8": (-2 ** 7, 2 ** 7), "uint8": (0, 2 ** 8), "int16": (-2 ** 15, 2 ** 15), "uint16": (0, 2 ** 16),
              "int32": (-2 ** 31, 2 ** 31), "uint32": (0, 2 ** 32), "int64": (-2 ** 63, 2 ** 63),
              "uint64": (0, 2 ** 64)}


def action_parts(path: Path) -> dict[str, str]:
    """Goal, Result and Feedback definitions of a .action file."""
    parts = path.read_text().split("\n---\n")
    if len(parts) != 3:
        raise ValueError(f"{path} has {len(parts)} parts; an action has goal, result and feedback")
    return dict(zip(("Goal", "Result", "Feedback"), parts))


def typestore(distro: str = "humble"):
    """A ROS 2 distribution's standard types (rosbags' copy of them) plus semnav_interfaces
    and ackermann_msgs."""
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    store = get_typestore(Stores[f"ROS2_{distro.upper()}"])
    defs = dict(ACKERMANN)
    for msg in sorted((INTERFACES / "msg").glob("*.msg")):
        defs[f"semnav_interfaces/msg/{msg.stem}"] = msg.read_text()
    for action in sorted((INTERFACES / "action").glob("*.action")):
        for part, text in action_parts(action).items():
            defs[f"semnav_interfaces/action/{action.stem}_{part}"] = text
    for name, text in defs.items():
        store.register(get_types_from_msg(text, name))
    return store


class StrictMessages:
    """Message classes with rclpy's field and type checks over a rosbags typestore."""

    def __init__(self, store) -> None:
        self.store = store
        self.classes: dict[str, type] = {}

    def cls(self, typename: str) -> type:
        if typename not in self.classes:
            self.classes[typename] = self._make(typename)
        return self.classes[typename]

    def _default(self, desc):
        kind, arg = desc
        kind = getattr(kind, "name", kind)
        if kind == "BASE":
            t = arg[0]
            return {"string": "", "bool": False, "byte": b"\x00", "float32": 0.0, "float64": 0.0}.get(
                t, 0 if t in INT_RANGES or t == "char" else None)
        if kind == "NAME":
            return self.cls(arg)()
        return []  # ARRAY, SEQUENCE

    def _make(self, typename: str) -> type:
        consts, fieldlist = self.store.fielddefs[typename]
        spec = {name: desc for name, desc in fieldlist}
        owner = self

        class Message:
            __slots__ = tuple(spec)
            _type = typename

            def __init__(self, **kwargs) -> None:
                for name, desc in spec.items():
                    object.__setattr__(self, name, owner._default(desc))
                for k, v in kwargs.items():
                    setattr(self, k, v)

            def __setattr__(self, name, value) -> None:
                if name not in spec:
                    raise AttributeError(f"{typename} has no field {name!r}")
                owner._check(typename, name, spec[name], value)
                object.__setattr__(self, name, value)

            def __repr__(self) -> str:
                return f"{typename}({', '.join(f'{k}={getattr(self, k)!r}' for k in spec)})"

        for cname, ctype, value in consts:
            setattr(Message, cname, bytes([value]) if ctype == "byte" else value)
        Message.__name__ = typename.rsplit("/", 1)[-1]
        return Message

    def _check(self, typename: str, name: str, desc, value) -> None:
        kind, arg = desc
        kind = getattr(kind, "name", kind)
        where = f"{typename}.{name}"
        if kind == "BASE":
            t = arg[0]
            if t in ("float32", "float64"):
                if not isinstance(value, float):
                    raise AssertionError(f"{where} is {t}: needs a float, got {type(value).__name__}")
                if t == "float32" and np.isfinite(value) and abs(value) > 3.4028235e38:
                    raise AssertionError(f"{where} {value} out of float32 range")
            elif t in INT_RANGES:
                lo, hi = INT_RANGES[t]
                if not isinstance(value, int) or isinstance(value, bool) or not lo <= value < hi:
                    raise AssertionError(f"{where} is {t}: needs an int in [{lo}, {hi}), got {value!r}")
            elif t == "bool":
                if not isinstance(value, bool):
                    raise AssertionError(f"{where} is bool, got {value!r}")
            elif t == "string":
                if not isinstance(value, str):
                    raise AssertionError(f"{where} is string, got {value!r}")
            elif t == "byte":
                if not (isinstance(value, bytes) and len(value) == 1):
                    raise AssertionError(f"{where} is byte: needs one bytes value, got {value!r}")
        elif kind == "NAME":
            if getattr(value, "_type", arg) != arg and type(value).__name__ != arg.rsplit("/", 1)[-1]:
                raise AssertionError(f"{where} is {arg}, got {type(value).__name__}")
        elif not isinstance(value, (list, tuple, np.ndarray)):
            raise AssertionError(f"{where} is a sequence, got {type(value).__name__}")


class Publisher:
    def __init__(self, cls, topic, qos) -> None:
        self.cls, self.topic, self.qos, self.sent = cls, topic, qos, []

    def publish(self, msg) -> None:
        if not isinstance(msg, self.cls):
            raise AssertionError(f"{self.topic}: published {type(msg).__name__}, declared {self.cls.__name__}")
        self.sent.append(msg)


class Logger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, msg, **_):
        self.lines.append(("info", msg))

    def warning(self, msg, **_):
        self.lines.append(("warning", msg))

    def error(self, msg, **_):
        self.lines.append(("error", msg))


class TFBuffer:
    """tf2_ros.Buffer stand-in: transforms set by the test, looked up by (target, source)."""

    transforms: dict = {}

    def lookup_transform(self, target, source, when):
        if (target, source) not in self.transforms:
            raise LookupError(f"no transform {target} <- {source}")
        return self.transforms[(target, source)]


def install(monkeypatch, overrides: dict, store=None) -> StrictMessages:
    """Put the stand-ins into sys.modules (undone by monkeypatch); `overrides` are the ROS
    parameter values the node's declare_parameter returns. Returns the message factory."""
    messages = StrictMessages(store or typestore())
    m = messages.cls

    class Node:
        def __init__(self, name: str) -> None:
            self._name, self.declared, self.pubs, self.subs, self.logger = name, {}, {}, {}, Logger()

        def declare_parameter(self, name, default):
            value = overrides.get(name, default)
            if type(value) is not type(default):
                raise TypeError(f"parameter {name}: {type(value).__name__} given, declared {type(default).__name__}")
            self.declared[name] = value
            return NS(value=value)

        def get_parameter(self, name):
            return NS(value=self.declared[name])

        def create_publisher(self, cls, topic, qos):
            self.pubs[topic] = Publisher(cls, topic, qos)
            return self.pubs[topic]

        def create_subscription(self, cls, topic, callback, qos):
            self.subs[topic] = NS(cls=cls, callback=callback, qos=qos)

        def get_logger(self):
            return self.logger

        def get_name(self):
            return self._name

    class QoSProfile:
        def __init__(self, **kw) -> None:
            self.__dict__.update(kw)

    class ActionServer:
        def __init__(self, node, action_type, name, execute_callback, goal_callback=None, cancel_callback=None,
                     callback_group=None) -> None:
            node.action = self
            self.action_type, self.name, self.execute, self.goal = action_type, name, execute_callback, goal_callback

    enum = lambda *names: NS(**{n: n.lower() for n in names})  # noqa: E731
    mods = {
        "rclpy": {}, "rclpy.node": {"Node": Node},
        "rclpy.qos": {"QoSProfile": QoSProfile, "ReliabilityPolicy": enum("BEST_EFFORT", "RELIABLE"),
                      "DurabilityPolicy": enum("VOLATILE", "TRANSIENT_LOCAL"),
                      "HistoryPolicy": enum("KEEP_LAST", "KEEP_ALL")},
        "rclpy.action": {"ActionServer": ActionServer, "CancelResponse": enum("ACCEPT", "REJECT"),
                         "GoalResponse": enum("ACCEPT", "REJECT")},
        "rclpy.callback_groups": {"ReentrantCallbackGroup": lambda: None},
        "rclpy.time": {"Time": lambda: NS(nanoseconds=0)},
        "tf2_ros": {"Buffer": TFBuffer, "TransformListener": lambda buffer, node: None},
        "geometry_msgs.msg": {"TwistStamped": m("geometry_msgs/msg/TwistStamped"),
                              "AccelStamped": m("geometry_msgs/msg/AccelStamped")},
        "nav_msgs.msg": {"Odometry": m("nav_msgs/msg/Odometry")},
        "sensor_msgs.msg": {"LaserScan": m("sensor_msgs/msg/LaserScan"),
                            "PointCloud2": m("sensor_msgs/msg/PointCloud2")},
        "diagnostic_msgs.msg": {n: m(f"diagnostic_msgs/msg/{n}") for n in ("DiagnosticArray", "DiagnosticStatus",
                                                                             "KeyValue")},
        "ackermann_msgs.msg": {"AckermannDriveStamped": m("ackermann_msgs/msg/AckermannDriveStamped")},
        "semnav_interfaces.msg": {"SemanticState": m("semnav_interfaces/msg/SemanticState")},
        "semnav_interfaces.action": {"NavigatePlan": NS(Goal=m("semnav_interfaces/action/NavigatePlan_Goal"),
                                                        Result=m("semnav_interfaces/action/NavigatePlan_Result"),
                                                        Feedback=m("semnav_interfaces/action/NavigatePlan_Feedback"))},
    }
    made: dict[str, types.ModuleType] = {}
    for name, attrs in mods.items():
        made[name] = module = types.ModuleType(name)
        for k, v in attrs.items():
            setattr(module, k, v)
        parent, _, child = name.rpartition(".")
        if parent:
            made.setdefault(parent, types.ModuleType(parent))
            setattr(made[parent], child, module)
    for name, module in made.items():
        monkeypatch.setitem(sys.modules, name, module)
    monkeypatch.setattr(TFBuffer, "transforms", {})
    return messages


class GoalHandle:
    """rclpy ServerGoalHandle stand-in: records feedback and the terminal call."""

    def __init__(self, request, cancel_after: int | None = None) -> None:
        self.request, self.feedback, self.ended = request, [], None
        self.cancel_after = cancel_after

    @property
    def is_cancel_requested(self) -> bool:
        return self.cancel_after is not None and len(self.feedback) >= self.cancel_after

    def publish_feedback(self, fb) -> None:
        self.feedback.append(fb)

    def succeed(self) -> None:
        self.ended = "succeeded"

    def abort(self) -> None:
        self.ended = "aborted"

    def canceled(self) -> None:
        self.ended = "canceled"
