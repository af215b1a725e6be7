# Stereolabs zed-ros2-interfaces layout (readtheroom.recordings.typestore).
Keypoint3D[8] corners
