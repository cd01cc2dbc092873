# Experiment 2 of the paper: a stairway with two glass doors, the scanner about 2 m away.
name: paper-glass
description: >-
  Hall (x -3..2, y -2.5..2.5, 3 m high) ending in a wall at x = 2 with a double glass door:
  two clear panes 88 × 198 cm (y -0.89..-0.01 and 0.01..0.89, z 0.03..2.01) in a 3 cm
  aluminium frame. Behind it a 4.5 m high stairwell (x 2..8) with a flight of ten 17 × 30 cm
  steps, 2 m wide, starting 2 m behind the doors. Scanner at 0.75 m height, 2 m in front of
  the left door.
sensor:
  position: [0.0, -0.4, 0.75]
  yaw_deg: 0
materials:
  wall: {type: diffuse, reflectivity: 0.7}
  floor: {type: diffuse, reflectivity: 0.3}
  ceiling: {type: diffuse, reflectivity: 0.8}
  frame: {type: diffuse, reflectivity: 0.5}     # anodised aluminium
  stone: {type: diffuse, reflectivity: 0.4}
  glass: {type: glass}                          # n = 1.5: R_pane 0.077 at normal incidence
objects:
  - {type: room, name: hall, min: [-3.0, -2.5, 0.0], max: [2.0, 2.5, 3.0], material: wall,
     face_materials: {floor: floor, ceiling: ceiling}, omit: [x_max]}
  - {type: room, name: stairwell, min: [2.0, -2.5, 0.0], max: [8.0, 2.5, 4.5], material: wall,
     face_materials: {floor: stone, ceiling: ceiling}, omit: [x_min]}
  # The wall between them, around the door opening (y -0.92..0.92, z 0..2.05).
  - {type: rectangle, name: wall-left, center: [2.0, -1.71, 2.25], size: [1.58, 4.5],
     normal: [-1, 0, 0], material: wall}
  - {type: rectangle, name: wall-right, center: [2.0, 1.71, 2.25], size: [1.58, 4.5],
     normal: [-1, 0, 0], material: wall}
  - {type: rectangle, name: wall-lintel, center: [2.0, 0.0, 3.275], size: [1.84, 2.45],
     normal: [-1, 0, 0], material: wall}
  # Door frame: jambs, mullion and header, 4 cm deep.
  - {type: box, name: jamb-left, min: [1.98, -0.92, 0.0], max: [2.02, -0.89, 2.05],
     material: frame, omit: [z_min]}
  - {type: box, name: jamb-right, min: [1.98, 0.89, 0.0], max: [2.02, 0.92, 2.05],
     material: frame, omit: [z_min]}
  - {type: box, name: mullion, min: [1.98, -0.01, 0.0], max: [2.02, 0.01, 2.01],
     material: frame, omit: [z_min]}
  - {type: box, name: header, min: [1.98, -0.89, 2.01], max: [2.02, 0.89, 2.05],
     material: frame}
  - {type: rectangle, name: door-left, center: [2.0, -0.45, 1.02], size: [0.88, 1.98],
     normal: [-1, 0, 0], material: glass}
  - {type: rectangle, name: door-right, center: [2.0, 0.45, 1.02], size: [0.88, 1.98],
     normal: [-1, 0, 0], material: glass}
  # Stairs rising along +x: step k is a block from x = 4 + 0.3 k to the back wall, 0.17 (k+1) high.
  - {type: box, name: step1, min: [4.0, -1.0, 0.0], max: [8.0, 1.0, 0.17], material: stone, omit: [z_min, x_max]}
  - {type: box, name: step2, min: [4.3, -1.0, 0.0], max: [8.0, 1.0, 0.34], material: stone, omit: [z_min, x_max]}
  - {type: box, name: step3, min: [4.6, -1.0, 0.0], max: [8.0, 1.0, 0.51], material: stone, omit: [z_min, x_max]}
  - {type: box, name: step4, min: [4.9, -1.0, 0.0], max: [8.0, 1.0, 0.68], material: stone, omit: [z_min, x_max]}
  - {type: box, name: step5, min: [5.2, -1.0, 0.0], max: [8.0, 1.0, 0.85], material: stone, omit: [z_min, x_max]}
  - {type: box, name: step6, min: [5.5, -1.0, 0.0], max: [8.0, 1.0, 1.02], material: stone, omit: [z_min, x_max]}
  - {type: box, name: step7, min: [5.8, -1.0, 0.0], max: [8.0, 1.0, 1.19], material: stone, omit: [z_min, x_max]}
  - {type: box, name: step8, min: [6.1, -1.0, 0.0], max: [8.0, 1.0, 1.36], material: stone, omit: [z_min, x_max]}
  - {type: box, name: step9, min: [6.4, -1.0, 0.0], max: [8.0, 1.0, 1.53], material: stone, omit: [z_min, x_max]}
  - {type: box, name: step10, min: [6.7, -1.0, 0.0], max: [8.0, 1.0, 1.70], material: stone, omit: [z_min, x_max]}
