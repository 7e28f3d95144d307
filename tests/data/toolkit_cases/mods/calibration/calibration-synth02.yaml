%YAML 1.2
---
M1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 200.54678868586007, 0., 129.42130074807079, 0.,
       200.54678868586007, 96.153275970741575, 0., 0., 1. ]
D1: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
imageSize: !!opencv-matrix
   rows: 1
   cols: 2
   dt: i
   data: [ 256, 192 ]
