# Stereolabs zed-ros2-interfaces layout (readtheroom.recordings.typestore).
Keypoint2Di[4] corners
