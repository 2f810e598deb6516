# A room with a staircase of three steps (30, 60, 90 cm) standing side by side about
# 1.1 m from the edge, as in the 2020 staircase data: the steps span azimuths ~95-145 deg
# with their fronts facing the edge; back walls 1.6-3 m away; ceiling at 3.9 m.
name: staircase
description: room with three steps (30, 60, 90 cm) about 1.1 m away, ceiling 3.9 m
walls:
  # the room: left wall (azimuth ~180-120 deg), slanted back wall, right wall (~50-0 deg)
  - {p0: [-1.6, 0.0], p1: [-1.6, 2.7], height_m: 3.9, albedo: 1.0}
  - {p0: [-1.6, 2.7], p1: [1.2, 1.4], height_m: 3.9, albedo: 1.0}
  - {p0: [1.2, 1.4], p1: [1.2, 0.0], height_m: 3.9, albedo: 1.0}
  # step fronts, on one line from azimuth 145 deg (1.08 m) to 95 deg (1.25 m)
  - {p0: [-0.885, 0.619], p1: [-0.626, 0.828], height_m: 0.3, albedo: 1.0}
  - {p0: [-0.626, 0.828], p1: [-0.368, 1.036], height_m: 0.6, albedo: 1.0}
  - {p0: [-0.368, 1.036], p1: [-0.109, 1.245], height_m: 0.9, albedo: 1.0}
  # step sides (0.35 m deep); a shared side is modelled from the floor (its lower part
  # lies inside the lower step and is hidden by the fronts)
  - {p0: [-0.885, 0.619], p1: [-1.105, 0.891], height_m: 0.3, albedo: 1.0}
  - {p0: [-0.626, 0.828], p1: [-0.846, 1.100], height_m: 0.6, albedo: 1.0}
  - {p0: [-0.368, 1.036], p1: [-0.587, 1.309], height_m: 0.9, albedo: 1.0}
  - {p0: [-0.109, 1.245], p1: [-0.329, 1.517], height_m: 0.9, albedo: 1.0}
ceiling: {height_m: 3.9, albedo: 1.0}
