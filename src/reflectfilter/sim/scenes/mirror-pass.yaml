# Issue 7: a wall mirror in a furnished room, for a trajectory that passes it at an angle (see
# reflectfilter.sim.trajectory, "mirror-pass").
name: mirror-pass
description: >-
  Room 8 × 5 × 2.7 m. A 60 × 90 cm unframed mirror hangs on the wall y = 5 (centre x 4.0,
  z 1.1, 1 cm off the wall). A table, a cabinet, boxes and a shelf give its image structure.
  Default scanner pose: 2.5 m in front of the mirror, 1.5 m to its side, at 0.75 m height.
sensor:
  position: [2.5, 2.5, 0.75]
  yaw_deg: 0
materials:
  wall: {type: diffuse, reflectivity: 0.75}
  floor: {type: diffuse, reflectivity: 0.3}
  ceiling: {type: diffuse, reflectivity: 0.8}
  wood: {type: diffuse, reflectivity: 0.55}
  metal: {type: diffuse, reflectivity: 0.35}
  cardboard: {type: diffuse, reflectivity: 0.5}
  mirror: {type: mirror}
objects:
  - {type: room, name: room, min: [0.0, 0.0, 0.0], max: [8.0, 5.0, 2.7], material: wall,
     face_materials: {floor: floor, ceiling: ceiling}}
  - {type: rectangle, name: mirror, center: [4.0, 4.99, 1.1], size: [0.6, 0.9],
     normal: [0, -1, 0], material: mirror}
  - {type: box, name: table-top, min: [5.5, 1.0, 0.70], max: [6.7, 1.8, 0.74], material: wood}
  - {type: box, name: table-leg1, min: [5.55, 1.05, 0.0], max: [5.6, 1.1, 0.70], material: metal, omit: [z_min, z_max]}
  - {type: box, name: table-leg2, min: [6.6, 1.05, 0.0], max: [6.65, 1.1, 0.70], material: metal, omit: [z_min, z_max]}
  - {type: box, name: table-leg3, min: [5.55, 1.7, 0.0], max: [5.6, 1.75, 0.70], material: metal, omit: [z_min, z_max]}
  - {type: box, name: table-leg4, min: [6.6, 1.7, 0.0], max: [6.65, 1.75, 0.70], material: metal, omit: [z_min, z_max]}
  - {type: box, name: cabinet, min: [0.05, 2.0, 0.0], max: [0.6, 3.2, 0.9], material: wood, omit: [z_min]}
  - {type: box, name: box1, min: [1.0, 0.4, 0.0], max: [1.6, 0.8, 0.5], material: cardboard, omit: [z_min]}
  - {type: box, name: box2, min: [7.0, 3.8, 0.0], max: [7.5, 4.3, 0.45], material: cardboard, omit: [z_min]}
  - {type: box, name: shelf, min: [1.5, 4.6, 0.0], max: [2.5, 4.95, 1.8], material: wood, omit: [z_min]}
