"""A legacy RealSense ROS1 .bag (file format version 3, what older RealSense Viewers wrote),
written with the ``rosbags`` package in librealsense's topic layout. Test helper only."""

from __future__ import annotations

import numpy as np

STREAM_INFO = "uint32 fps\nstring encoding\nbool is_recommended\n"


def write_realsense_bag(path, depth_frames, stamps_s, intr, depth_scale=0.001, fps=30):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg(STREAM_INFO, "realsense_msgs/msg/StreamInfo"))
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]

    def stamp(t_s: float):
        return Time(sec=int(t_s), nanosec=int(round((t_s - int(t_s)) * 1e9)))

    stream = "/device_0/sensor_0/Depth_0"
    # static information at 1 ns: rosbag views start at TIME_MIN = 1 ns, a message at 0 is never read
    with Writer(path) as w:
        conns = {}

        def put(topic, msgtype, msg, t_ns):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], t_ns, ts.serialize_ros1(msg, msgtype))

        KV, U32, F32, S = (T["diagnostic_msgs/msg/KeyValue"], T["std_msgs/msg/UInt32"], T["std_msgs/msg/Float32"],
                           T["std_msgs/msg/String"])
        put("/file_version", "std_msgs/msg/UInt32", U32(data=3), 1)
        for k, v in (("Name", "Intel RealSense D435"), ("Serial Number", "000000000000"), ("Firmware Version", "5.13.0.50")):
            put("/device_0/info", "diagnostic_msgs/msg/KeyValue", KV(key=k, value=v), 1)
        put("/device_0/sensor_0/info", "diagnostic_msgs/msg/KeyValue", KV(key="Name", value="Stereo Module"), 1)
        put("/device_0/sensor_0/option/Depth Units/value", "std_msgs/msg/Float32", F32(data=depth_scale), 1)
        put("/device_0/sensor_0/option/Depth Units/description", "std_msgs/msg/String", S(data="Depth units"), 1)
        put(f"{stream}/info", "realsense_msgs/msg/StreamInfo",
            T["realsense_msgs/msg/StreamInfo"](fps=fps, encoding="mono16", is_recommended=True), 1)
        k = np.array([intr.fx, 0, intr.ppx, 0, intr.fy, intr.ppy, 0, 0, 1], dtype=np.float64)
        info = T["sensor_msgs/msg/CameraInfo"](
            header=Header(seq=0, stamp=stamp(0.0), frame_id=""), height=intr.height, width=intr.width,
            distortion_model="Brown Conrady", D=np.zeros(5), K=k, R=np.eye(3).ravel(), P=np.zeros(12),
            binning_x=0, binning_y=0,
            roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
        )
        put(f"{stream}/info/camera_info", "sensor_msgs/msg/CameraInfo", info, 1)
        tf = T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        )
        put(f"{stream}/tf/0", "geometry_msgs/msg/Transform", tf, 1)
        for n, (depth, t_s) in enumerate(zip(depth_frames, stamps_s)):
            t_ns = int(round(t_s * 1e9))
            img = T["sensor_msgs/msg/Image"](
                header=Header(seq=n, stamp=stamp(t_s), frame_id=""), height=intr.height, width=intr.width,
                encoding="mono16", is_bigendian=0, step=intr.width * 2,
                data=np.frombuffer(np.ascontiguousarray(depth, dtype="<u2").tobytes(), dtype=np.uint8),
            )
            put(f"{stream}/image/data", "sensor_msgs/msg/Image", img, t_ns)
            for key, value in (("system_time", str(int(t_s * 1000))), ("timestamp_domain", "Hardware Clock")):
                put(f"{stream}/image/metadata", "diagnostic_msgs/msg/KeyValue", KV(key=key, value=value), t_ns)
