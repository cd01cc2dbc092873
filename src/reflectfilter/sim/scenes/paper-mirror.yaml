# Experiment 1 of the paper: an empty room with an unframed 60 × 40 cm mirror standing on the
# floor, leaning on a wall at a small angle; the scanner (on a robot) about 2 m away.
name: paper-mirror
description: >-
  Empty room 5 × 4 × 2.6 m with a door. A 40 cm wide, 60 cm tall unframed mirror stands on the
  floor against the wall x = 5, leaning back 5° (top edge 5 mm off the wall). Scanner at
  0.75 m height, 2.07 m in front of the mirror, facing it.
sensor:
  position: [2.9, 2.0, 0.75]
  yaw_deg: 0
materials:
  wall: {type: diffuse, reflectivity: 0.75}     # white emulsion paint at 905 nm
  floor: {type: diffuse, reflectivity: 0.3}     # grey linoleum
  ceiling: {type: diffuse, reflectivity: 0.8}
  door: {type: diffuse, reflectivity: 0.5}      # wooden door leaf
  mirror: {type: mirror}                        # defaults: R 0.9, dust 0.05
objects:
  - type: room
    name: room
    min: [0.0, 0.0, 0.0]
    max: [5.0, 4.0, 2.6]
    material: wall
    face_materials: {floor: floor, ceiling: ceiling}
  - type: rectangle
    name: door
    center: [1.04, 0.01, 0.99]
    size: [0.88, 1.98]
    normal: [0.0, 1.0, 0.0]
    material: door
  # Bottom edge on the floor at x = 4.9427, top edge at x = 4.995, z = 0.5977 (0.6 m at 5°).
  # Corners counter-clockwise seen from the room: the mirror faces -x and 5° up.
  - type: rectangle
    name: mirror
    corners:
      - [4.9427, 2.2, 0.0]
      - [4.9427, 1.8, 0.0]
      - [4.995, 1.8, 0.5977]
      - [4.995, 2.2, 0.5977]
    material: mirror
