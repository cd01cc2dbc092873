# A furnished room without mirror or glass: every double echo here comes from an edge.
name: clutter
description: >-
  Room 6 × 5 × 2.7 m with a table, a chair, stacked cardboard boxes, a bookshelf with books
  against the wall y = 5 and a low cabinet. No mirror, no glass. Scanner at 0.75 m height in
  the middle of the room.
sensor:
  position: [3.0, 2.5, 0.75]
  yaw_deg: 0
materials:
  wall: {type: diffuse, reflectivity: 0.75}
  floor: {type: diffuse, reflectivity: 0.3}
  ceiling: {type: diffuse, reflectivity: 0.8}
  wood: {type: diffuse, reflectivity: 0.55}
  metal: {type: diffuse, reflectivity: 0.35}
  cardboard: {type: diffuse, reflectivity: 0.5}
  books: {type: diffuse, reflectivity: 0.3}
objects:
  - {type: room, name: room, min: [0.0, 0.0, 0.0], max: [6.0, 5.0, 2.7], material: wall,
     face_materials: {floor: floor, ceiling: ceiling}}
  # Table 1.2 × 0.8 m, top at 0.74 m, on four 5 cm legs.
  - {type: box, name: table-top, min: [3.8, 1.0, 0.70], max: [5.0, 1.8, 0.74], material: wood}
  - {type: box, name: table-leg1, min: [3.85, 1.05, 0.0], max: [3.9, 1.1, 0.70], material: metal, omit: [z_min, z_max]}
  - {type: box, name: table-leg2, min: [4.9, 1.05, 0.0], max: [4.95, 1.1, 0.70], material: metal, omit: [z_min, z_max]}
  - {type: box, name: table-leg3, min: [3.85, 1.7, 0.0], max: [3.9, 1.75, 0.70], material: metal, omit: [z_min, z_max]}
  - {type: box, name: table-leg4, min: [4.9, 1.7, 0.0], max: [4.95, 1.75, 0.70], material: metal, omit: [z_min, z_max]}
  # Chair: 45 cm seat, backrest to 0.9 m.
  - {type: box, name: chair-seat, min: [4.2, 2.0, 0.43], max: [4.65, 2.45, 0.47], material: wood}
  - {type: box, name: chair-back, min: [4.6, 2.0, 0.47], max: [4.65, 2.45, 0.9], material: wood}
  - {type: box, name: chair-leg1, min: [4.22, 2.02, 0.0], max: [4.25, 2.05, 0.43], material: metal, omit: [z_min, z_max]}
  - {type: box, name: chair-leg2, min: [4.6, 2.02, 0.0], max: [4.63, 2.05, 0.43], material: metal, omit: [z_min, z_max]}
  - {type: box, name: chair-leg3, min: [4.22, 2.4, 0.0], max: [4.25, 2.43, 0.43], material: metal, omit: [z_min, z_max]}
  - {type: box, name: chair-leg4, min: [4.6, 2.4, 0.0], max: [4.63, 2.43, 0.43], material: metal, omit: [z_min, z_max]}
  # Cardboard boxes: a stack of two and one on its own.
  - {type: box, name: box1, min: [1.0, 0.5, 0.0], max: [1.6, 0.9, 0.5], material: cardboard, omit: [z_min]}
  - {type: box, name: box2, min: [1.1, 0.55, 0.5], max: [1.5, 0.85, 0.8], material: cardboard, omit: [z_min]}
  - {type: box, name: box3, min: [2.2, 3.6, 0.0], max: [2.6, 4.0, 0.4], material: cardboard, omit: [z_min]}
  # Bookshelf 1 × 0.33 × 1.8 m against the wall y = 5: two sides, five boards, books.
  - {type: box, name: shelf-side1, min: [1.0, 4.65, 0.0], max: [1.02, 4.98, 1.8], material: wood, omit: [z_min]}
  - {type: box, name: shelf-side2, min: [1.98, 4.65, 0.0], max: [2.0, 4.98, 1.8], material: wood, omit: [z_min]}
  - {type: box, name: shelf-board1, min: [1.02, 4.65, 0.0], max: [1.98, 4.98, 0.04], material: wood, omit: [z_min]}
  - {type: box, name: shelf-board2, min: [1.02, 4.65, 0.45], max: [1.98, 4.98, 0.47], material: wood}
  - {type: box, name: shelf-board3, min: [1.02, 4.65, 0.9], max: [1.98, 4.98, 0.92], material: wood}
  - {type: box, name: shelf-board4, min: [1.02, 4.65, 1.35], max: [1.98, 4.98, 1.37], material: wood}
  - {type: box, name: shelf-board5, min: [1.02, 4.65, 1.78], max: [1.98, 4.98, 1.8], material: wood}
  - {type: box, name: books1, min: [1.05, 4.72, 0.04], max: [1.6, 4.97, 0.32], material: books, omit: [z_min]}
  - {type: box, name: books2, min: [1.3, 4.75, 0.47], max: [1.95, 4.97, 0.72], material: books, omit: [z_min]}
  - {type: box, name: books3, min: [1.02, 4.7, 0.92], max: [1.45, 4.97, 1.2], material: books, omit: [z_min]}
  # Low cabinet against the wall x = 6.
  - {type: box, name: cabinet, min: [5.4, 2.8, 0.0], max: [5.95, 4.0, 0.9], material: wood, omit: [z_min]}
