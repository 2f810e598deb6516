# An L-shaped room: deep on the left (3.5 m), shallow on the right (1.5 m), with the inner
# corner at (0.5, 1.5).
name: l_room
description: L-shaped room, deep on the left and shallow on the right, ceiling 2.8 m
walls:
  - {p0: [-1.5, 0.0], p1: [-1.5, 3.5], height_m: 2.8, albedo: 1.0}
  - {p0: [-1.5, 3.5], p1: [0.5, 3.5], height_m: 2.8, albedo: 1.0}
  - {p0: [0.5, 3.5], p1: [0.5, 1.5], height_m: 2.8, albedo: 1.0}
  - {p0: [0.5, 1.5], p1: [2.5, 1.5], height_m: 2.8, albedo: 1.0}
  - {p0: [2.5, 1.5], p1: [2.5, 0.0], height_m: 2.8, albedo: 1.0}
ceiling: {height_m: 2.8, albedo: 1.0}
