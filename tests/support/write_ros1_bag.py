#!/usr/bin/python3
"""Writes a ROS 1 bag with Debian's rosbag module from a manifest the C++ tests wrote.

usage: write_ros1_bag.py MANIFEST.json OUT.bag
Exit 77 when the rosbag / sensor_msgs modules are missing (the test then skips).
"""
import json
import sys

try:
    import rosbag
    import rospy
    from sensor_msgs.msg import CameraInfo, CompressedImage, Image
except ImportError as e:  # pragma: no cover
    print(f"write_ros1_bag.py: {e}", file=sys.stderr)
    sys.exit(77)


def read(path):
    with open(path, "rb") as f:
        return f.read()


def main():
    manifest, out = sys.argv[1], sys.argv[2]
    with open(manifest) as f:
        messages = json.load(f)
    with rosbag.Bag(out, "w") as bag:
        for m in messages:
            kind = m["kind"]
            if kind == "Image":
                msg = Image()
                msg.height, msg.width, msg.step = m["height"], m["width"], m["step"]
                msg.encoding, msg.is_bigendian = m["encoding"], m["is_bigendian"]
                msg.data = read(m["data_file"])
            elif kind == "CompressedImage":
                msg = CompressedImage()
                msg.format = m["format"]
                msg.data = read(m["data_file"])
            else:
                msg = CameraInfo()
                msg.height, msg.width = m["height"], m["width"]
                msg.distortion_model = m["distortion_model"]
                msg.D, msg.K, msg.R, msg.P = m["d"], m["k"], m["r"], m["p"]
            msg.header.stamp = rospy.Time(m["sec"], m["nanosec"])
            msg.header.frame_id = m["frame_id"]
            bag.write(m["topic"], msg, rospy.Time(m["log_ns"] // 1000000000, m["log_ns"] % 1000000000))


if __name__ == "__main__":
    main()
