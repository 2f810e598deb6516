# An empty rectangular room: walls closing the field of view from azimuth 0 to pi, and a
# ceiling.
name: empty_room
description: empty rectangular room (3.5 m x 3 m), walls and a 3 m ceiling
walls:
  - {p0: [-1.5, 0.0], p1: [-1.5, 3.0], height_m: 3.0, albedo: 1.0}
  - {p0: [-1.5, 3.0], p1: [2.0, 3.0], height_m: 3.0, albedo: 1.0}
  - {p0: [2.0, 3.0], p1: [2.0, 0.0], height_m: 3.0, albedo: 1.0}
ceiling: {height_m: 3.0, albedo: 1.0}
