# Stereolabs zed-ros2-interfaces layout (readtheroom.recordings.typestore).
Keypoint2Df[4] corners
