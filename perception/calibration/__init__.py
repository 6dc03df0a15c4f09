"""Offline calibration of the cell's cameras with a ChArUco board held by the arms.

`charuco`: the board (its geometry, its printable image, its detection in an infrared
image). `hand_eye`: camera poses in the left arm's base frame, the right arm's base
relative to the left, and the board's mount on each flange, from board views and the
arms' flange poses (OpenCV's robot-world hand-eye solve, then one joint least-squares
refinement of all reprojection errors). `depth_bias`: each camera's depth scale and
offset error, measured on the board whose pose the solve knows.

OpenCV (`cv2`) is imported only by these modules.
"""
