# The empty room with a person-sized cylinder standing 1.2 m from the edge.
name: cylinder
description: empty room with a person-sized cylinder (r 0.2 m, h 1.7 m) 1.2 m away
walls:
  - {p0: [-1.5, 0.0], p1: [-1.5, 3.0], height_m: 3.0, albedo: 1.0}
  - {p0: [-1.5, 3.0], p1: [2.0, 3.0], height_m: 3.0, albedo: 1.0}
  - {p0: [2.0, 3.0], p1: [2.0, 0.0], height_m: 3.0, albedo: 1.0}
cylinders:
  - {center: [0.3, 1.2], radius_m: 0.2, height_m: 1.7, albedo: 0.8}
ceiling: {height_m: 3.0, albedo: 1.0}
