# Issue 7: the paper's double glass door (Experiment 2) in the side wall of a corridor, for a
# trajectory that passes it (see reflectfilter.sim.trajectory, "corridor-glass-doors").
name: corridor-glass-doors
description: >-
  Corridor 8 m long (x -4..4), 3 m wide (y -1.5..1.5), 2.8 m high. In its wall y = 1.5 a
  double glass door: two clear panes 88 × 198 cm (x -0.89..-0.01 and 0.01..0.89, z
  0.03..2.01) in a 3 cm aluminium frame 4 cm deep, as in `paper-glass`. Behind it a room
  (x -2.5..2.5, y 1.5..6.5, 3.5 m high) with a flight of steps and a cabinet. Default
  scanner pose: 1.5 m in front of the left door at 0.75 m height.
sensor:
  position: [-0.45, 0.0, 0.75]
  yaw_deg: 0
materials:
  wall: {type: diffuse, reflectivity: 0.7}
  floor: {type: diffuse, reflectivity: 0.3}
  ceiling: {type: diffuse, reflectivity: 0.8}
  frame: {type: diffuse, reflectivity: 0.5}     # anodised aluminium
  stone: {type: diffuse, reflectivity: 0.4}
  wood: {type: diffuse, reflectivity: 0.55}
  glass: {type: glass}                          # n = 1.5: R_pane 0.077 at normal incidence
objects:
  - {type: room, name: corridor, min: [-4.0, -1.5, 0.0], max: [4.0, 1.5, 2.8], material: wall,
     face_materials: {floor: floor, ceiling: ceiling}, omit: [y_max]}
  - {type: room, name: room, min: [-2.5, 1.5, 0.0], max: [2.5, 6.5, 3.5], material: wall,
     face_materials: {floor: stone, ceiling: ceiling}, omit: [y_min]}
  # The corridor wall y = 1.5 around the door opening (x -0.92..0.92, z 0..2.05), facing -y.
  - {type: rectangle, name: wall-left, center: [-2.46, 1.5, 1.4], size: [3.08, 2.8],
     normal: [0, -1, 0], material: wall}
  - {type: rectangle, name: wall-right, center: [2.46, 1.5, 1.4], size: [3.08, 2.8],
     normal: [0, -1, 0], material: wall}
  - {type: rectangle, name: wall-lintel, center: [0.0, 1.5, 2.425], size: [1.84, 0.75],
     normal: [0, -1, 0], material: wall}
  # The same wall seen from the room behind (facing +y), so the room is closed.
  - {type: rectangle, name: wall-left-back, center: [-1.71, 1.5, 1.75], size: [1.58, 3.5],
     normal: [0, 1, 0], material: wall}
  - {type: rectangle, name: wall-right-back, center: [1.71, 1.5, 1.75], size: [1.58, 3.5],
     normal: [0, 1, 0], material: wall}
  - {type: rectangle, name: wall-lintel-back, center: [0.0, 1.5, 2.775], size: [1.84, 1.45],
     normal: [0, 1, 0], material: wall}
  # Door frame: jambs, mullion and header, 4 cm deep.
  - {type: box, name: jamb-left, min: [-0.92, 1.48, 0.0], max: [-0.89, 1.52, 2.05],
     material: frame, omit: [z_min]}
  - {type: box, name: jamb-right, min: [0.89, 1.48, 0.0], max: [0.92, 1.52, 2.05],
     material: frame, omit: [z_min]}
  - {type: box, name: mullion, min: [-0.01, 1.48, 0.0], max: [0.01, 1.52, 2.01],
     material: frame, omit: [z_min]}
  - {type: box, name: header, min: [-0.89, 1.48, 2.01], max: [0.89, 1.52, 2.05],
     material: frame}
  - {type: rectangle, name: door-left, center: [-0.45, 1.5, 1.02], size: [0.88, 1.98],
     normal: [0, -1, 0], material: glass}
  - {type: rectangle, name: door-right, center: [0.45, 1.5, 1.02], size: [0.88, 1.98],
     normal: [0, -1, 0], material: glass}
  # Steps rising along +y from 2 m behind the doors, and a cabinet at the side.
  - {type: box, name: step1, min: [-1.0, 3.5, 0.0], max: [1.0, 6.5, 0.17], material: stone, omit: [z_min, y_max]}
  - {type: box, name: step2, min: [-1.0, 3.8, 0.0], max: [1.0, 6.5, 0.34], material: stone, omit: [z_min, y_max]}
  - {type: box, name: step3, min: [-1.0, 4.1, 0.0], max: [1.0, 6.5, 0.51], material: stone, omit: [z_min, y_max]}
  - {type: box, name: step4, min: [-1.0, 4.4, 0.0], max: [1.0, 6.5, 0.68], material: stone, omit: [z_min, y_max]}
  - {type: box, name: step5, min: [-1.0, 4.7, 0.0], max: [1.0, 6.5, 0.85], material: stone, omit: [z_min, y_max]}
  - {type: box, name: step6, min: [-1.0, 5.0, 0.0], max: [1.0, 6.5, 1.02], material: stone, omit: [z_min, y_max]}
  - {type: box, name: cabinet, min: [1.6, 2.5, 0.0], max: [2.45, 3.4, 1.1], material: wood, omit: [z_min]}
