# Stereolabs zed-ros2-interfaces layout (readtheroom.recordings.typestore).
Keypoint2Df[70] keypoints
