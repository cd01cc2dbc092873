# One mirror and one glass pane in one room, both 2–3 m from the scanner.
name: mirror-and-glass
description: >-
  Room 6 × 5 × 2.7 m. A 60 × 90 cm mirror hangs on the wall y = 5 (centre x 2.0, z 1.05, 1 cm
  off the wall). A frameless 1.2 × 1.8 m glass screen stands at x = 4.8 (y 1.4..2.6, z
  0.05..1.85) on two clamps, a cabinet behind it against the wall x = 6. A box in a corner.
  Scanner at (2.5, 2.2, 0.8): 2.8 m from the mirror, 2.3 m from the glass.
sensor:
  position: [2.5, 2.2, 0.8]
  yaw_deg: 0
materials:
  wall: {type: diffuse, reflectivity: 0.75}
  floor: {type: diffuse, reflectivity: 0.3}
  ceiling: {type: diffuse, reflectivity: 0.8}
  wood: {type: diffuse, reflectivity: 0.55}
  metal: {type: diffuse, reflectivity: 0.35}
  cardboard: {type: diffuse, reflectivity: 0.5}
  mirror: {type: mirror}
  glass: {type: glass}
objects:
  - {type: room, name: room, min: [0.0, 0.0, 0.0], max: [6.0, 5.0, 2.7], material: wall,
     face_materials: {floor: floor, ceiling: ceiling}}
  - {type: rectangle, name: mirror, center: [2.0, 4.99, 1.05], size: [0.6, 0.9],
     normal: [0, -1, 0], material: mirror}
  - {type: rectangle, name: glass-screen, center: [4.8, 2.0, 0.95], size: [1.2, 1.8],
     normal: [-1, 0, 0], material: glass}
  - {type: box, name: clamp1, min: [4.76, 1.45, 0.0], max: [4.84, 1.55, 0.08], material: metal, omit: [z_min]}
  - {type: box, name: clamp2, min: [4.76, 2.45, 0.0], max: [4.84, 2.55, 0.08], material: metal, omit: [z_min]}
  - {type: box, name: cabinet, min: [5.4, 1.4, 0.0], max: [5.95, 2.6, 1.1], material: wood, omit: [z_min]}
  - {type: box, name: box, min: [0.8, 3.8, 0.0], max: [1.3, 4.3, 0.45], material: cardboard, omit: [z_min]}
